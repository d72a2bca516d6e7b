"""The control loop's clocks: when each tick starts, and the time base of the loop's own timers.

A clock gives the loop two things:

* `schedule(dt)`: a `Schedule` that paces the loop thread. `wait()` blocks until the next tick is due and says
  whether it starts late; `done()`, after the tick, says how many ticks' deadlines passed while it ran (the
  schedule then re-anchors: the next tick starts at once);
* `now()`: mission seconds for the loop's own timers (recorder retry, recordings-folder checks, fault holds), so
  that at `--speed 10` a 5 s retry comes after 5 s of the mission (0.5 s of wall time) and on the lockstep clock
  after 5 s of simulated time however fast the machine steps. The loop calls `advance(dt)` once per tick.

Three clocks:

* `WallClock()` (live and `serve` by default): one tick per period of real time on absolute deadlines
  (``time.perf_counter``), so it never drifts. A tick that starts more than half a period after its deadline is
  late; a schedule a whole period behind re-anchors and counts every period it missed.
* `WallClock(speed=X)` (`serve --speed X`, simulated plant only): the mission runs X times faster (or slower)
  than real time: tick k is due at t0 + k dt / X of real time. Lateness is judged in real time with the 1x
  tolerance: a tick is late if it starts more than half a real period (0.5 dt) after its deadline, and the
  schedule re-anchors when it is a whole real period behind (counting every tick it missed). At X = 1 this is
  exactly the 1x schedule. (Measured on the 2-core box: one sleep per tick keeps fewer late ticks than frames of
  X ticks back to back, which a loaded scheduler preempts mid-burst.)
* `LockstepClock()` (tests, planning runs): each tick as soon as the previous one is done; simulated time is exact
  (it is the tick count times dt, as on every clock) and no tick is ever late. The loop still yields after every
  tick (`time.sleep(0)`) so that REST handlers, the viewer and commands get the interpreter.
"""

from __future__ import annotations

import math
import time
from typing import Protocol

__all__ = ["MAX_SPEED", "MIN_SPEED", "Clock", "LockstepClock", "Schedule", "WallClock", "check_speed"]

MIN_SPEED = 0.1
MAX_SPEED = 100.0


def check_speed(speed: float) -> float:
    """`speed` as a float, or ValueError naming the field (finite, MIN_SPEED..MAX_SPEED)."""
    try:
        s = float(speed)
    except (TypeError, ValueError):
        raise ValueError(f"speed: must be a number, got {speed!r}") from None
    if not (math.isfinite(s) and MIN_SPEED <= s <= MAX_SPEED):
        raise ValueError(f"speed: must be between {MIN_SPEED:g} and {MAX_SPEED:g}, got {speed!r}")
    return s


class Schedule(Protocol):
    """Paces one loop thread (made by `Clock.schedule`; used by that thread only)."""

    def wait(self) -> int:
        """Block until the next tick is due; 1 if it starts late, else 0."""
        ...

    def done(self) -> int:
        """After a tick: how many ticks' deadlines passed while it ran (0 normally; then the schedule
        re-anchored and the next tick starts at once)."""
        ...

    def recover(self) -> None:
        """After a fault in the schedule itself: pause about one period, then start afresh."""
        ...


class Clock(Protocol):
    """What `ControlLoop(clock=...)` needs."""

    @property
    def kind(self) -> str:
        """"wall" or "lockstep" (GET /api/state: loop.clock)."""
        ...

    @property
    def speed(self) -> float | None:
        """Mission seconds per second of real time; None: as fast as the machine steps (lockstep)."""
        ...

    def now(self) -> float:
        """Monotonic mission seconds: the time base of the loop's own timers."""
        ...

    def advance(self, dt: float) -> None:
        """The loop stepped one tick of `dt` mission seconds."""
        ...

    def schedule(self, dt: float) -> Schedule:
        """A schedule for a loop ticking every `dt` mission seconds."""
        ...


class _WallSchedule:
    def __init__(self, dt: float, speed: float) -> None:
        self.dt = dt                  # one period of real time: the lateness tolerance is half of it
        self.step = dt / speed        # real time per tick
        self.t0 = time.perf_counter()
        self.k = 0                    # ticks since t0

    def wait(self) -> int:
        deadline = self.t0 + self.k * self.step
        now = time.perf_counter()
        if now < deadline:
            time.sleep(deadline - now)
            return 0
        return int(now > deadline + 0.5 * self.dt)

    def done(self) -> int:
        self.k += 1
        now = time.perf_counter()
        if now <= self.t0 + self.k * self.step + self.dt:
            return 0
        # A whole period behind: every tick due up to now (at t0 + k' dt / speed) that has not started.
        missed = max(1, math.floor((now - self.t0) / self.step + 1e-9) - self.k + 1)
        self.t0, self.k = now, 0
        return missed

    def recover(self) -> None:
        time.sleep(self.dt)
        self.t0, self.k = time.perf_counter(), 0


class WallClock:
    """Real time, `speed` times faster (1: the live schedule)."""

    kind = "wall"

    def __init__(self, speed: float = 1.0) -> None:
        self._speed = check_speed(speed)
        self._origin = time.perf_counter()

    @property
    def speed(self) -> float:
        return self._speed

    def now(self) -> float:
        return (time.perf_counter() - self._origin) * self._speed

    def advance(self, dt: float) -> None:
        pass

    def schedule(self, dt: float) -> Schedule:
        return _WallSchedule(float(dt), self._speed)

    def __repr__(self) -> str:
        return f"WallClock(speed={self._speed:g})"


class _LockstepSchedule:
    def __init__(self, dt: float) -> None:
        self.dt = dt

    def wait(self) -> int:
        time.sleep(0)   # give the interpreter to the API, the viewer and command senders once a tick
        return 0

    def done(self) -> int:
        return 0

    def recover(self) -> None:
        time.sleep(self.dt)


class LockstepClock:
    """Each tick as soon as the previous one is done; the timers' time is the simulated time stepped."""

    kind = "lockstep"
    speed = None

    def __init__(self) -> None:
        self._base = 0.0      # mission seconds before the current run of equal periods
        self._dt = 0.0
        self._n = 0           # ticks of _dt since then (n * dt: no drift from summing)

    def now(self) -> float:
        return self._base + self._n * self._dt

    def advance(self, dt: float) -> None:
        if dt != self._dt:
            self._base, self._dt, self._n = self.now(), float(dt), 0
        self._n += 1

    def schedule(self, dt: float) -> Schedule:
        return _LockstepSchedule(float(dt))

    def __repr__(self) -> str:
        return "LockstepClock()"
