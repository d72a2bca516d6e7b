"""The control loop's watchdog: a thread outside the loop that notices when the loop stops or stalls.

The loop publishes one snapshot per tick (`snapshot.seq` goes up). The watchdog polls that counter; the loop is
*stalled* when its thread is not running or no new snapshot came for `stall_s` (default: 10 periods, at least
0.5 s: a busy 2-core machine can pause a thread for a few hundred ms with nothing wrong). On the transition to
stalled it calls `loop.plant.fail_safe()` (a live plant sends the fleet its safe
setpoint, zero thrust), and again once a second while the stall lasts (it is idempotent). `status()` answers
from any thread, for the API's 503 and every state dict's "watchdog" field.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["Watchdog", "WatchdogStatus"]

FAIL_SAFE_REPEAT_S = 1.0


@dataclass(frozen=True)
class WatchdogStatus:
    ok: bool
    reason: str | None
    age_s: float          # wall-clock age of the last published tick, s

    def as_dict(self) -> dict:
        return {"ok": self.ok, "reason": self.reason, "age_s": self.age_s}


class Watchdog:
    def __init__(self, loop: Any, *, stall_s: float | None = None, poll_s: float | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.loop = loop
        self.stall_s = float(stall_s) if stall_s is not None else max(0.5, 10.0 / float(loop.rate_hz))
        self.poll_s = float(poll_s) if poll_s is not None else min(0.05, self.stall_s / 5.0)
        self.clock = clock
        self._lock = threading.Lock()
        self._seq = loop.snapshot.seq
        self._seen = clock()          # when _seq was first seen
        self._stalled = False
        self._reason: str | None = None
        self._last_fail_safe = -1e18
        self.stalls = 0               # transitions to stalled
        self.fail_safe_calls = 0
        self.fail_safe_errors: list[str] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> Watchdog:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="loop-watchdog", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def __enter__(self) -> Watchdog:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # Any thread ------------------------------------------------------------------------------------------
    def status(self) -> WatchdogStatus:
        """Fresh on every call (it does not wait for the next poll)."""
        with self._lock:
            self._update()
            return WatchdogStatus(not self._stalled, self._reason, self._age())

    def _age(self) -> float:
        wall = getattr(self.loop.snapshot, "wall_time", 0.0) or 0.0
        if wall > 0.0:
            return max(0.0, time.time() - wall)
        return max(0.0, self.clock() - self._seen)

    def _update(self) -> bool:
        """Re-evaluate (under the lock); True on a transition to stalled."""
        now = self.clock()
        snap = self.loop.snapshot
        if snap.seq != self._seq:
            self._seq, self._seen = snap.seq, now
        quiet = now - self._seen
        if not self.loop.running:
            reason = "control loop stopped: its thread is not running"
        elif quiet > self.stall_s:
            reason = f"control loop stalled: no tick for {quiet:.2f} s (limit {self.stall_s:.2f} s)"
        else:
            reason = None
        was = self._stalled
        self._stalled = reason is not None
        self._reason = reason
        if self._stalled and not was:
            self.stalls += 1
        return self._stalled and not was

    # The watchdog thread -------------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.wait(self.poll_s):
            try:
                with self._lock:
                    new = self._update()
                    stalled = self._stalled
                now = self.clock()
                if stalled and (new or now - self._last_fail_safe >= FAIL_SAFE_REPEAT_S):
                    self._last_fail_safe = now
                    self._fail_safe()
            except Exception:  # pragma: no cover - the watchdog must outlive whatever it watches
                pass

    def _fail_safe(self) -> None:
        fn = getattr(self.loop.plant, "fail_safe", None)
        if fn is None:
            return
        self.fail_safe_calls += 1
        try:
            fn()
        except Exception as e:
            self.fail_safe_errors.append(f"{type(e).__name__}: {e}")
            del self.fail_safe_errors[:-10]
