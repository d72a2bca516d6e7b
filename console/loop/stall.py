"""A frozen console is an alarm (issue 18, item 9): the gap between two ticks on the wall clock.

`StallWatch.tick(now)` is called once per tick by the loop's schedule (ControlLoop._run, just before the tick)
with a monotonic wall-clock reading (it keeps counting while the process is stopped: SIGSTOP, a debugger, a VM
paused), so a loop or process pause shows as the gap to the previous call. A gap longer than STALL_PERIODS
periods (and at least STALL_FLOOR_S: a shared 2-core machine pauses a thread for a few hundred ms with nothing
wrong, the watchdog's floor too) is a stall; the tick that follows takes it (`take()`).

`StallAlarm` (the loop's part `loop.stall`, loop thread only but its `tick`) turns a taken stall into a latched alarm, "console
stalled 3.0 s at 12:01:03" (source "console"), with one event; in live mode the links that went LOST while the
console was frozen (and for STALL_LINK_WINDOW_S after it, while the link's thread catches up) are told once, as
one group, instead of one LOST story per tug (console/loop/supervision.py asks `loop.stall.grouping()`), and leave
the allocation until the operator accepts the fleet back. `AcceptFleet` (POST /api/fleet/accept, the station in
command) does that in one action: it clears the stall alarm and accepts every tug whose link is back (re-arming
those that came back disarmed while armed was asked); tugs still LOST stay out, named in the answer.
"""

from __future__ import annotations

import time
from concurrent.futures import Future
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .commands import AcceptFleet, Refused

if TYPE_CHECKING:
    from .control import ControlLoop

__all__ = ["STALL_FLOOR_S", "STALL_LINK_WINDOW_S", "STALL_PERIODS", "Stall", "StallAlarm", "StallWatch"]

STALL_PERIODS = 3.0
STALL_FLOOR_S = 0.5
STALL_LINK_WINDOW_S = 1.0   # after a stall, LOST links are the stall's story (the link's thread catching up)


@dataclass(frozen=True)
class Stall:
    seconds: float     # the pause: the gap between the two ticks less one period
    wall: float        # POSIX time the pause began

    def text(self) -> str:
        return f"console stalled {self.seconds:.1f} s at {time.strftime('%H:%M:%S', time.localtime(self.wall))}"


class StallWatch:
    def __init__(self, period_s: float, periods: float = STALL_PERIODS, floor_s: float = STALL_FLOOR_S) -> None:
        self.period_s = float(period_s)
        self.limit_s = max(float(periods) * self.period_s, float(floor_s))
        self._last: float | None = None
        self._pending: Stall | None = None
        self.stalls = 0

    def tick(self, now: float, wall: float | None = None) -> Stall | None:
        """Once per tick, from the schedule: `now` a monotonic wall clock (s). A Stall if the gap since the last
        call is beyond the limit (kept for `take()`), else None."""
        last, self._last = self._last, float(now)
        if last is None or now - last <= self.limit_s:
            return None
        pause = now - last - self.period_s
        w = time.time() if wall is None else float(wall)
        s = Stall(pause, w - pause)
        self._pending = s
        self.stalls += 1
        return s

    def take(self) -> Stall | None:
        s, self._pending = self._pending, None
        return s


class StallAlarm:
    """The loop's stall part (`loop.stall`, loop thread only but `tick`): the latched stall alarm, the links
    lost in its window, and AcceptFleet. `tick(now)` from the schedule's thread (the watch's), `check()` once a
    tick before the live update."""

    def __init__(self, loop: ControlLoop, period_s: float) -> None:
        self._loop = loop
        self.watch = StallWatch(period_s)
        self.latched: Stall | None = None   # the longest stall since the last acceptance
        self._until = -1.0                  # monotonic: LOST links until then are the stall's story
        self.tugs: set[int] = set()         # indices of the tugs it took out of the allocation

    def tick(self, now: float, wall: float | None = None) -> Stall | None:
        return self.watch.tick(now, wall)

    def check(self) -> None:
        s = self.watch.take()
        if s is None:
            return
        was = self.latched
        if was is None or s.seconds >= was.seconds:
            self.latched = s
        self._until = time.monotonic() + STALL_LINK_WINDOW_S
        lp = self._loop
        lp._alarm["stall"] = self.text()
        lp.event("stall", f"{s.text()}: the control loop (or the whole process) was paused; "
                          f"accept the fleet back (POST /api/fleet/accept) once its links are OK", 4)

    def text(self) -> str:
        assert self.latched is not None
        n = len(self.tugs)
        return self.latched.text() + (f": {n} tug(s) wait for acceptance (POST /api/fleet/accept)" if n else "")

    def grouping(self) -> bool:
        """Live: is a LOST link now part of the stall's story (told once, with the group)?"""
        return time.monotonic() < self._until

    def quiet(self) -> set[int]:
        """Indices of the tugs whose story the latched stall alarm tells (none once accepted)."""
        return self.tugs if self.latched is not None else set()

    def group(self, idx: list[int]) -> None:
        """Live: these tugs' links went LOST in the stall's window: one event for all, the alarm names them."""
        lp = self._loop
        self.tugs.update(idx)
        ids = ", ".join(f"{lp._tugs[i].id} ({lp._tugs[i].name})" for i in idx)
        lp.event("link", f"links LOST while the console was stalled: tug(s) {ids}; out of the allocation "
                         f"until the fleet is accepted back (POST /api/fleet/accept)", 4)
        if self.latched is not None:
            lp._alarm["stall"] = self.text()

    def accept_fleet(self, c: AcceptFleet) -> Any:
        """AcceptFleet: clear the stall alarm, accept back every tug whose link is back (re-arming those that came
        back disarmed while armed was asked); tugs still LOST stay out, named in the answer."""
        lp = self._loop
        st = lp.supervision.status
        was = self.latched
        if st is None and was is None:
            raise Refused(409, "nothing to accept: no stall and no live fleet")
        accepted: list[int] = []
        lost: list[int] = []
        rearm: list[int] = []
        if st is not None:
            for i, s in enumerate(st):
                if lp.supervision.accepted[i]:
                    continue
                if s.link == "LOST":
                    lost.append(lp._tugs[i].id)
                    continue
                lp.supervision.accepted[i] = True
                accepted.append(lp._tugs[i].id)
                if not s.armed and s.want_armed:
                    rearm.append(i)
            lp.supervision.readmit()
        self.latched = None
        self.tugs = {i for i in self.tugs if not lp.supervision.accepted[i]} if st is not None else set()
        lp._alarm.pop("stall", None)
        what = [] if was is None else [f"the stall alarm ({was.text()}) cleared"]
        if accepted:
            what.append(f"tug(s) {', '.join(map(str, accepted))} accepted back")
        if lost:
            what.append(f"tug(s) {', '.join(map(str, lost))} still LOST")
        lp.event("accept", f"fleet accepted by {c.source}: " + ("; ".join(what) or "nothing was waiting"), 2)
        res = {"stall": None if was is None else was.text(), "accepted": accepted, "still_lost": lost}
        if not rearm:
            return res
        inner = lp.supervision.arm(True, c.source, indices=rearm)   # they came back disarmed: arm them again
        out: Future = Future()
        inner.add_done_callback(lambda f: out.set_result(res | {"arm": f.result()["tugs"]}))
        return out
