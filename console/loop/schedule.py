"""The loop's schedule, a part composed into ControlLoop (`loop.schedule`): the thread that ticks on the clock's
schedule (console/loop/clock.py), its late and missed ticks, and the tick times' median and 99th percentile.

A tick that starts late is counted as late; a loop that falls a whole period behind re-anchors its schedule and
counts every period it missed (an event once it is ten periods, or ten times `--speed` periods, behind). On the
wall clock a pause between two ticks is also handed to the stall watch (console/loop/stall.py). The thread never
exits on an exception, only on `stop()`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from .clock import Clock

__all__ = ["TickSchedule"]


class TickSchedule:
    """`step()` once a period on `clock`. `event(kind, message, level)` is the loop's log; `fault(where, e)` its
    contained-fault alarm; `stall_tick(now)` the stall watch's (wall clock only)."""

    def __init__(self, clock: Clock, dt: float, *, step: Callable[[], object], event: Callable[[str, str, int], None],
                 fault: Callable[[str, BaseException], None], stall_tick: Callable[[float], object]) -> None:
        self.clock = clock
        self.dt = float(dt)
        self._step, self._event, self._fault, self._stall_tick = step, event, fault, stall_tick
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._times = np.zeros(1000)   # the last ticks' durations, s
        self.late = 0
        self.missed = 0
        self.p50_ms = self.p99_ms = 0.0

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def timed(self, k: int, seconds: float) -> None:
        """Tick `k` took `seconds`; the percentiles are refreshed about once a second of ticks."""
        self._times[k % self._times.size] = seconds
        if k % max(1, round(1.0 / self.dt)) == 0:
            w = self._times[: min(k, self._times.size)]
            self.p50_ms, self.p99_ms = (float(a) * 1e3 for a in np.percentile(w, [50, 99]))

    def _run(self) -> None:
        schedule = self.clock.schedule(self.dt)
        while not self._stop.is_set():
            try:
                self.late += schedule.wait()    # 1 if this tick starts late
                if self.clock.kind == "wall":   # a pause between ticks on the wall clock
                    self._stall_tick(time.perf_counter())
                self._step()
                missed = schedule.done()        # > 0: a whole period behind, the schedule re-anchored
                if missed:
                    self.late += missed
                    self.missed += missed
                    if missed >= 10 * max(1.0, self.clock.speed or 1.0):
                        self._event("loop", f"control loop fell {missed} periods ({missed * self.dt:.2f} s) behind: "
                                            f"schedule re-anchored", 3)
            except Exception as e:  # pragma: no cover - step() contains its own faults; this is the last net
                try:
                    self._fault("the schedule", e)
                except Exception:
                    pass
                schedule.recover()
