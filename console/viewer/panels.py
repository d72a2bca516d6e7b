"""Two of a viewer client's panels, each composed into its `ClientView`: the Recordings folder (replay a recording
of the console's folder in this client's view) and "Undo layout" (this viewer's own layout changes, newest
first). Both only enqueue commands through the client view; neither waits on the loop."""

from __future__ import annotations

import asyncio
import math
from collections import deque
from concurrent.futures import Future

from console.loop.commands import Refused, SetTug

__all__ = ["UNDO_DEPTH", "LayoutUndo", "build_recordings_panel"]

#: Layout changes a viewer client remembers for "Undo layout" (newest undone first).
UNDO_DEPTH = 10


def _tug_pose(t) -> tuple[float, float, float, bool]:
    """What a layout change of one tug sets: contact x, y (m, body), push direction (deg), enabled."""
    return (float(t.x), float(t.y), float(t.alpha_deg), bool(t.enabled))


def _same_tug_pose(a, b) -> bool:
    return (math.hypot(a[0] - b[0], a[1] - b[1]) < 1e-6 and abs(math.remainder(a[2] - b[2], 360.0)) < 1e-4
            and a[3] == b[3])


class LayoutUndo:
    """The "Undo layout" button of one client view (`cv`) and the layout changes made through it."""

    def __init__(self, cv) -> None:
        self.cv = cv
        self.entries: deque = deque(maxlen=UNDO_DEPTH)  # (tug id, before, after, what), newest last
        self._shown: str | None = None
        self.button = cv.client.gui.add_button("Undo layout", disabled=True,
                                               hint="Put back the tug of the last layout change made in this viewer")

        async def on_undo(ev):
            self.undo()

        self.button.on_click(on_undo)

    def submit(self, tug_id: int, cmd, what: str) -> Future:
        """Submit a change of one tug made in this viewer; once the loop accepts it, remember the tug as it was
        before and after."""
        cv = self.cv
        before = next((t for t in cv.loop.snapshot.tugs if t.id == tug_id), None)
        fut = cv._submit(cmd, "tug", f"tug:{tug_id}", what)

        def done(f: Future) -> None:  # on the loop thread: a deque append only
            if before is not None and not f.cancelled() and f.exception() is None and f.result() is not None:
                self.entries.append((tug_id, _tug_pose(before), _tug_pose(f.result()), what))

        fut.add_done_callback(done)
        return fut

    def undo(self) -> Future:
        """Put the tug of the last layout change made in this viewer back as it was (contact, push direction,
        enabled). A command like the change itself: it carries this station, so the loop refuses it (409) unless
        this station is in command, and a replaying client is refused; refused too when nothing is left to undo
        or the tug was changed since by anyone (an undo never overwrites a newer change). A refused undo stays
        on the list."""
        cv = self.cv
        try:
            entry = self.entries.pop()
        except IndexError:
            return cv._resolved(None, "Undo layout",
                                Refused(409, "nothing to undo: no layout change was made in this viewer"))
        tug_id, before, after, what = entry
        key = f"tug:{tug_id}"
        t = next((t for t in cv.loop.snapshot.tugs if t.id == tug_id), None)
        if t is None:
            return cv._resolved(key, "Undo layout", Refused(404, f"tug {tug_id} is gone: nothing to undo"))
        if not _same_tug_pose(_tug_pose(t), after):
            return cv._resolved(key, "Undo layout",
                                Refused(409, f"tug {tug_id} was changed after '{what}': not undone"))
        x, y, alpha_deg, enabled = before
        fut = cv._submit(cv._cmd(SetTug, id=tug_id, x=x, y=y, alpha=math.radians(alpha_deg), enabled=enabled),
                         "tug", key, f"Undo {what}")

        def done(f: Future) -> None:
            if f.cancelled() or f.exception() is not None:
                self.entries.append(entry)

        fut.add_done_callback(done)
        return fut

    def sync(self) -> None:
        """The button names the change it would undo (disabled when there is none)."""
        last = self.entries[-1][3] if self.entries else None
        if last != self._shown:
            self._shown = last
            self.button.disabled = last is None
            self.button.label = "Undo layout" if last is None else f"Undo layout: {last}"


def build_recordings_panel(cv, store):
    """The Recordings folder of client view `cv`: pick a recording of `store` and replay it in this view.
    Returns the dropdown."""
    gui = cv.client.gui
    with gui.add_folder("Recordings", order=35, expand_by_default=False):
        dd = gui.add_dropdown("recording", ["(none yet)"], initial_value="(none yet)")
        refresh = gui.add_button("Refresh list")
        play = gui.add_button("Replay here")

    def names():
        return [i.name for i in store.list() if not i.damaged or i.message_count > 0] or ["(none yet)"]

    async def on_refresh(ev):
        opts = await asyncio.to_thread(names)
        dd.options = opts
        if dd.value not in opts:
            dd.value = opts[-1]

    async def on_play(ev):
        name = dd.value
        try:
            path = store.resolve(name)
            await asyncio.to_thread(cv.replay, str(path))
        except Exception as e:  # a bad or vanished file: tell the operator, keep the live view
            cv.notify("Replay refused", f"{name}: {e}")

    refresh.on_click(on_refresh)
    play.on_click(on_play)
    try:
        dd.options = names()
        dd.value = dd.options[-1]
    except OSError:
        pass
    return dd
