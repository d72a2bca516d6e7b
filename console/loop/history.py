"""The memory of the charts and the position plot's trail: the last `HISTORY_S` seconds of the signals the
dashboard plots, decimated to `HISTORY_HZ`.

The loop appends one sample every 1 / HISTORY_HZ s of mission time (a tuple of floats: O(1), under a lock held
for the append only); `GET /api/history?seconds=S` copies the samples of the last S seconds from any thread.
A sim reset (mission time going back) starts the ring afresh: its samples belong to another run.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import NamedTuple

__all__ = ["HISTORY_HZ", "HISTORY_S", "HistoryRing", "Sample"]

HISTORY_S = 600.0   # 10 minutes
HISTORY_HZ = 5.0    # samples per second of mission time: 3000 in 10 minutes, a few pixels apart on a chart


class Sample(NamedTuple):
    t: float
    wall_time: float
    wrench_command: tuple
    wrench_allocated: tuple
    drag_estimate: tuple
    tug_ids: tuple                  # the columns of thrust / thrust_feedback (the layout may change)
    thrust: tuple                   # setpoints, N
    thrust_feedback: tuple | None   # what the plant applied, N (None: the plant cannot tell)
    pose: tuple | None = None       # the barge's (x m, y m, psi rad): the position plot's trail after a reload


class HistoryRing:
    def __init__(self, seconds: float = HISTORY_S, rate_hz: float = HISTORY_HZ) -> None:
        self.seconds, self.rate_hz = float(seconds), float(rate_hz)
        self._ring: deque[Sample] = deque(maxlen=int(seconds * rate_hz) + 1)
        self._lock = threading.Lock()
        self._next_t = 0.0

    def due(self, t: float) -> bool:
        """Is a sample due at mission time t (loop thread)? Also true after a reset (t went back)."""
        return t >= self._next_t or (bool(self._ring) and t < self._ring[-1].t)

    def append(self, s: Sample) -> None:
        with self._lock:
            if self._ring and s.t < self._ring[-1].t:
                self._ring.clear()
            self._ring.append(s)
        self._next_t = s.t + 1.0 / self.rate_hz - 1e-9

    def samples(self, seconds: float) -> list[Sample]:
        """The samples of the last `seconds` of mission time (oldest first)."""
        with self._lock:
            ring = list(self._ring)
        if not ring:
            return []
        t0 = ring[-1].t - seconds
        k = 0
        while k < len(ring) and ring[k].t < t0 - 1e-9:
            k += 1
        return ring[k:]
