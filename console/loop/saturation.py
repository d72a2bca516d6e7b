"""Saturation judged on time at the limit over a window (issue 22 item 3).

A tug is saturated while it spent more than `ON_FRACTION` of the last `WINDOW_S` seconds at its limit (within
`AT_LIMIT_FRACTION` of `u_max`), and stops being saturated once that share falls under `OFF_FRACTION`. A thrust that
chatters between zero and the limit (too high a gain) is caught as surely as one held there: the older rule, "at
the limit for 0.2 s without a break", never fired on chatter that dropped for a tick every few ticks.

Pure bookkeeping on the mission time the loop feeds once a tick (no clock of its own).
"""

from __future__ import annotations

from collections import deque

__all__ = ["AT_LIMIT_FRACTION", "EARLIEST_ON_S", "OFF_FRACTION", "ON_FRACTION", "WINDOW_S", "SaturationWindow"]

WINDOW_S = 1.0            # the window the time at the limit is measured over (s)
ON_FRACTION = 0.5         # saturated: more than this share of the window at the limit
OFF_FRACTION = 0.25       # no longer saturated: under this share (hysteresis: the alarm itself does not chatter)
AT_LIMIT_FRACTION = 0.95  # "at the limit": at least this share of u_max
EARLIEST_ON_S = ON_FRACTION * WINDOW_S   # a thrust held at the limit is saturated after this long


class SaturationWindow:
    """`feed(at_limit, t)` once a tick; `on` says whether the tug is saturated. A time earlier than the last one
    (a simulation reset restarts the clock) starts afresh; the same time twice changes nothing."""

    __slots__ = ("_last_t", "_limit_s", "_spans", "off_fraction", "on", "on_fraction", "window_s")

    def __init__(self, window_s: float = WINDOW_S, on_fraction: float = ON_FRACTION,
                 off_fraction: float = OFF_FRACTION) -> None:
        self.window_s, self.on_fraction, self.off_fraction = window_s, on_fraction, off_fraction
        self.on = False
        self._spans: deque[tuple[float, float]] = deque()   # (end time, seconds at the limit) per tick interval
        self._limit_s = 0.0
        self._last_t: float | None = None

    def fraction(self) -> float:
        """The share of the last window spent at the limit."""
        return self._limit_s / self.window_s

    def feed(self, at_limit: bool, t: float) -> bool:
        last = self._last_t
        if last is None or t < last:
            self._spans.clear()
            self._limit_s, self.on = 0.0, False
        elif t > last:
            # The interval since the last tick counts with this tick's state (the thrust held over it).
            span = (t - last) if at_limit else 0.0
            self._spans.append((t, span))
            self._limit_s += span
            start = t - self.window_s
            while self._spans and self._spans[0][0] <= start + 1e-12:
                self._limit_s -= self._spans.popleft()[1]
            self._limit_s = max(0.0, self._limit_s)
            f = self.fraction()
            if not self.on and f > self.on_fraction + 1e-12:
                self.on = True
            elif self.on and f < self.off_fraction:
                self.on = False
        self._last_t = t
        return self.on
