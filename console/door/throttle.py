"""Wrong credentials, per client address: counted, throttled, and told to the alarm list.

`SignInThrottle.failed(addr)` counts a wrong bearer credential (a wrong token, a guessed or ended station
credential, a failed `POST /api/session`). More than `free` (10) failures from one address within `window_s`
(60 s) put that address in back-off: for 2^(n - free) s after its n-th failure (at most `max_backoff_s`, 60 s)
the front door answers its requests that offer the token 429 with `Retry-After`, without checking them (so
guessing goes no faster than the back-off). Issued credentials (a live session cookie, a station's credential)
keep working from that address, and the e-stop is never throttled (safety first: a correct token always stops
the fleet).

While an address has more than `free` failures in the window, `conditions()` holds a warning condition for
the loop's alarm list (`ControlLoop.condition_sources`): "12 failed sign-ins from 127.0.0.1 in 60 s". The
alarm clears by itself once the window holds `free` or fewer; it stays in the list until acknowledged.
"""

from __future__ import annotations

import threading
import time
from collections import deque

from console.loop.alarms import Condition

__all__ = ["SignInThrottle"]


class SignInThrottle:
    def __init__(self, *, free: int = 10, window_s: float = 60.0, max_backoff_s: float = 60.0,
                 max_addresses: int = 4096, clock=time.monotonic) -> None:
        self.free, self.window_s, self.max_backoff_s = int(free), float(window_s), float(max_backoff_s)
        self.max_addresses = int(max_addresses)
        self._clock = clock
        self._fails: dict[str, deque[float]] = {}
        self._until: dict[str, float] = {}
        self._lock = threading.Lock()
        self.total = 0          # failures counted since start

    def failed(self, addr: str) -> None:
        now = self._clock()
        with self._lock:
            self.total += 1
            q = self._fails.get(addr)
            if q is None:
                if len(self._fails) >= self.max_addresses:   # a spray of addresses: forget the quietest
                    self._prune(now, force=True)
                q = self._fails[addr] = deque()
            q.append(now)
            self._trim(q, now)
            n = len(q)
            if n > self.free:
                self._until[addr] = now + min(self.max_backoff_s, 2.0 ** (n - self.free))

    def retry_after(self, addr: str) -> float:
        """Seconds this address must wait (0: not throttled)."""
        with self._lock:
            until = self._until.get(addr)
            return 0.0 if until is None else max(0.0, until - self._clock())

    def count(self, addr: str) -> int:
        now = self._clock()
        with self._lock:
            q = self._fails.get(addr)
            if q is None:
                return 0
            self._trim(q, now)
            return len(q)

    def conditions(self) -> tuple[Condition, ...]:
        """For the loop's alarm list (called from the loop thread)."""
        now = self._clock()
        out = []
        with self._lock:
            self._prune(now)
            for addr, q in self._fails.items():
                if len(q) > self.free:
                    out.append(Condition(f"signin:{addr}", "warning", "security",
                                         f"{len(q)} failed sign-ins from {addr} in {self.window_s:g} s"))
        return tuple(out)

    def _trim(self, q: deque, now: float) -> None:
        while q and now - q[0] > self.window_s:
            q.popleft()

    def _prune(self, now: float, force: bool = False) -> None:
        for addr in list(self._fails):
            q = self._fails[addr]
            self._trim(q, now)
            if not q:
                del self._fails[addr]
        for addr in [a for a, u in self._until.items() if u <= now]:
            del self._until[addr]
        if force and len(self._fails) >= self.max_addresses:
            for addr in sorted(self._fails, key=lambda a: self._fails[a][-1])[: len(self._fails) // 2]:
                del self._fails[addr]
