"""Commands in: the loop's queue, its coalescing, command authority and the registry's dispatch (a part composed
into ControlLoop, `loop.commands`).

`submit(command)` (any thread) queues a command and returns a Future; at the start of each tick the loop calls
`run(answers)`, which applies the queued batch on the loop thread and appends (future, value, error) to `answers`:
the loop resolves them once the tick's snapshot is published, so a caller that reads the state after an answer
sees the command's effect.

Authority: exactly one station is in command. `TakeCommand` makes its sender the one; any other command from a
station while nobody is in command takes command implicitly; from another station it is refused (409). The
commands of `OPEN_TO_ANY_STATION` (console/loop/dispatch.py: the e-stop first) skip the check.

Coalescing: of the `SetGoal`s one station queued between two other commands only the newest is planned, the older
ones are answered `Refused(409, SUPERSEDED)`; `SetTug`s for the same tug and `SetGains` with the same fields set (a
drag or a slider stream) are applied once, the newest, and every one of them is answered with its result.
"""

from __future__ import annotations

import queue
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from .commands import Command, Refused, SetGains, SetGoal, SetTug, TakeCommand
from .dispatch import OPEN_TO_ANY_STATION

__all__ = ["SUPERSEDED", "CommandDesk"]

SUPERSEDED = "superseded by a newer goal"


class CommandDesk:
    """The queue and the station in command. `handlers` ({command type: handler}, console/loop/dispatch.py) is
    set by the loop once its parts exist; `event(kind, message, level)` is the loop's event log and `now()` its
    mission time (for `since_t`)."""

    def __init__(self, *, event: Callable[[str, str, int], None], now: Callable[[], float]) -> None:
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._event = event
        self._now = now
        self.handlers: dict[type[Command], Callable[[Any], Any]] = {}
        self.station: str | None = None    # in command (kept across sim resets)
        self.previous: str | None = None
        self.since_t: float | None = None

    def submit(self, cmd: Command) -> Future:
        fut: Future = Future()
        self._q.put((cmd, fut))
        return fut

    def qsize(self) -> int:
        return self._q.qsize()

    def as_dict(self) -> dict:
        return {"station": self.station, "previous": self.previous, "since_t": self.since_t}

    def take(self, station: str, how: str) -> None:
        prev = self.station
        self.previous, self.station, self.since_t = prev, station, self._now()
        if prev is None:
            self._event("command", f"command taken by {station} ({how}; nobody was in command)", 3)
        else:
            self._event("command", f"command taken by {station} from {prev}: {prev} is no longer in command", 3)

    def take_command(self, c: TakeCommand) -> dict:
        station = str(c.station or "api")
        if self.station != station:
            self.take(station, "take command")
        return self.as_dict()

    def apply(self, cmd: Command, superseded: bool = False) -> Any:
        """One command through authority to its handler (loop thread). Raises Refused."""
        h = self.handlers.get(type(cmd))    # the explicit registry: never a lookup by name
        if h is None:
            raise Refused(400, f"unknown command {type(cmd).__name__}")
        if type(cmd) in OPEN_TO_ANY_STATION:  # e-stop, the loop's own results, acknowledging, taking command
            return h(cmd)
        station = str(getattr(cmd, "station", "api") or "api")
        holder = self.station
        if holder is not None and holder != station:
            raise Refused(409, f"station {holder} is in command: take command first (POST /api/command/take)")
        if superseded:
            raise Refused(409, SUPERSEDED)
        res = h(cmd)
        if holder is None:                    # the first accepted command takes command implicitly
            self.take(station, f"first command, {type(cmd).__name__}")
        return res

    def _batch(self) -> list:
        batch = []
        while True:
            try:
                batch.append(self._q.get_nowait())
            except queue.Empty:
                return batch

    @staticmethod
    def _coalesce_key(cmd: Command) -> tuple | None:
        st = getattr(cmd, "station", None)
        if type(cmd) is SetGoal:
            return ("goal", st)
        if type(cmd) is SetTug:
            return ("tug", st, cmd.id, cmd.force, cmd.snap_normal,
                    tuple(getattr(cmd, f) is None for f in ("theta", "x", "y", "alpha", "u_max", "enabled")))
        if type(cmd) is SetGains:
            return ("gains", st, tuple(getattr(cmd, f) is None for f in ("kp", "kr", "gamma")))
        return None

    def run(self, answers: list) -> None:
        """Apply the queued commands, coalesced (see the module docstring): between two other commands, only the
        newest SetGoal per station is planned and only the newest SetTug (per tug, same fields) / SetGains (same
        fields) is applied; the older SetTug / SetGains get the newest one's answer."""
        batch = self._batch()
        if not batch:
            return
        newest: dict = {}     # key -> index of the newest command with that key in the current segment
        follow: dict = {}     # index -> the index whose answer it shares (SetTug / SetGains)
        seg_start = 0
        for i, (cmd, _) in enumerate(batch):
            key = self._coalesce_key(cmd)
            if key is None:
                newest.clear()
                seg_start = i
                continue
            j = newest.get(key)
            if j is not None and j >= seg_start:
                follow[j] = i
            newest[key] = i
        results: dict = {}    # index -> futures waiting for that command's outcome
        for i, (cmd, fut) in enumerate(batch):
            wanted = fut.set_running_or_notify_cancel()
            j = follow.get(i)
            if j is not None and type(cmd) is not SetGoal:
                waiting = results.setdefault(j, [])   # answered with the newest one's outcome
                if wanted:
                    waiting.append(fut)
                waiting.extend(results.pop(i, ()))
                continue
            waiting = results.pop(i, [])
            if not wanted and not waiting:
                continue
            try:
                value, exc = self.apply(cmd, superseded=j is not None), None
            except Refused as e:
                value, exc = None, e
            except Exception as e:  # a bug must not kill the loop
                value, exc = None, Refused(500, f"internal error: {type(e).__name__}: {e}")
            if wanted:
                answers.append((fut, value, exc))
            for f in waiting:
                answers.append((f, value, exc))
