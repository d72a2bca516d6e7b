"""The loop's alarm watch (issue 13), a part composed into ControlLoop (`loop.watch`, new with every run): the
debounced conditions judged once a tick after the thrust is known, with an event on every change.

  * saturation per tug: time at the limit over a window (console/loop/saturation.py): on after more than half of
    the last second at >= SAT_OFF_FRACTION * u_max (SAT_ON_S at the earliest), so chatter is caught too;
  * an adaptive drag estimate held at a bound of its projection (engine AdaptiveController.projected) for
    ESTIMATE_ON_S is a warning; it clears ESTIMATE_OFF_S after the estimate left the bound;
  * on station: a track or regulate goal whose reference has reached the goal, with the barge within
    STATION_POSITION_M and STATION_HEADING_DEG and at rest (STATION_SPEED_M_S, STATION_RATE_DEG_S; the same
    criteria as console.client's OnStation); off station again beyond twice the position or heading: an
    excursion (a warning until back on station or a new goal).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from engine import wrap_angle as _wrap
from engine.heading import pose_text

from .alarms import Condition, Debounce
from .saturation import AT_LIMIT_FRACTION, EARLIEST_ON_S, SaturationWindow
from .tugs import Tug

__all__ = [
    "ESTIMATES",
    "ESTIMATE_OFF_S",
    "ESTIMATE_ON_S",
    "SAT_OFF_FRACTION",
    "SAT_ON_S",
    "STATION_HEADING_DEG",
    "STATION_POSITION_M",
    "STATION_RATE_DEG_S",
    "STATION_SPEED_M_S",
    "AlarmWatch",
    "estimates_text",
]

STATION_POSITION_M = 0.25
STATION_HEADING_DEG = 3.0
STATION_SPEED_M_S = 0.05
STATION_RATE_DEG_S = 1.0
SAT_ON_S, SAT_OFF_FRACTION = EARLIEST_ON_S, AT_LIMIT_FRACTION
ESTIMATE_ON_S, ESTIMATE_OFF_S = 1.0, 2.0
ESTIMATES = (("Xu", "N s/m"), ("Yv", "N s/m"), ("Nr", "N m s"))   # the drag estimates' names and units


def estimates_text(th: Sequence[float]) -> str:
    """ "Xu 1.2 N s/m, Yv 3.4 N s/m, Nr 5.6 N m s": the drag estimates for events."""
    return ", ".join(f"{n} {v:.3g} {u}" for (n, u), v in zip(ESTIMATES, th))


class AlarmWatch:
    """Saturation, estimates at a bound, on / off station. `event(kind, message, level)` is the loop's log."""

    def __init__(self, event: Callable[[str, str, int], None]) -> None:
        self._event = event
        self._sat: dict[int, SaturationWindow] = {}   # per tug id
        self._est = [Debounce(ESTIMATE_ON_S, ESTIMATE_OFF_S) for _ in range(3)]
        self._est_side = [0, 0, 0]                    # +1 held at the upper bound, -1 at the lower
        self._station_from: str | None = None         # the mode before "on_station" (track or regulate)
        self.excursion: str | None = None             # off station again: its text

    # Fed once a tick ---------------------------------------------------------------------------------------
    def saturation(self, tugs: Sequence[Tug], u: Sequence[float] | np.ndarray, t: float) -> None:
        seen = set()
        for i, tug in enumerate(tugs):
            d = self._sat.get(tug.id)
            if d is None:
                d = self._sat[tug.id] = SaturationWindow()
            seen.add(tug.id)
            ui = float(u[i]) if i < len(u) else 0.0
            was = d.on
            d.feed(ui >= SAT_OFF_FRACTION * tug.u_max, t)
            if d.on and not was:
                self._event("saturation", f"tug {tug.who} saturated at {tug.u_max:g} N", 3)
            elif was and not d.on:
                self._event("saturation", f"tug {tug.who} out of saturation ({ui:.1f} N of {tug.u_max:g} N)", 2)
        for gone in set(self._sat) - seen:
            del self._sat[gone]

    def estimates(self, ctl: Any, t: float) -> None:
        """After a control step only (no adaptation without one: e-stop, no pose)."""
        proj = getattr(ctl, "projected", (0, 0, 0))
        for i in range(3):
            top = ctl.drag_max[i]
            held = self._est_side[i]
            side = proj[i] or (held if held and abs(ctl.th_hat[i] - (top if held > 0 else 0.0)) <= 1e-9 * max(1.0, top)
                               else 0)
            if side:
                self._est_side[i] = side
            was = self._est[i].on
            if self._est[i].feed(bool(side), t) and not was:
                self._event("estimate", self.estimate_alarm(i, ctl), 3)
            elif was and not self._est[i].on:
                self._event("estimate", f"drag estimate {ESTIMATES[i][0]} off its bound again", 2)
                self._est_side[i] = 0

    def reset_estimates(self, t: float) -> None:
        """The estimates were put back (ResetEstimates): off their bounds, so the bound alarms clear now."""
        for d in self._est:
            d.on = False
            d.feed(False, t)
        self._est_side = [0, 0, 0]

    def station(self, mode: str, goal: Sequence[float], pose: Sequence[float], vel: Sequence[float],
                pose_desired: Sequence[float]) -> str:
        """The mode after this tick's on / off station judgement (`mode` unchanged unless it changes)."""
        g = goal
        d = math.hypot(pose[0] - g[0], pose[1] - g[1])
        h = abs(math.degrees(_wrap(pose[2] - g[2])))
        where = pose_text(*g)
        if mode in ("track", "regulate"):
            pd = pose_desired
            done = math.hypot(pd[0] - g[0], pd[1] - g[1]) <= 1e-3 and abs(_wrap(pd[2] - g[2])) <= 1e-3
            if (done and d <= STATION_POSITION_M and h <= STATION_HEADING_DEG
                    and math.hypot(vel[0], vel[1]) <= STATION_SPEED_M_S
                    and abs(math.degrees(vel[2])) <= STATION_RATE_DEG_S):
                self._station_from, self.excursion = mode, None
                self._event("station", f"on station at {where}: {d:.2f} m, {h:.1f} deg from the goal", 2)
                return "on_station"
        elif mode == "on_station" and (d > 2 * STATION_POSITION_M or h > 2 * STATION_HEADING_DEG):
            self.excursion = f"off station: {d:.2f} m, {h:.1f} deg from the goal {where}"
            self._event("station", self.excursion, 3)
            return self._station_from or "regulate"
        return mode

    # Read when the snapshot is made -------------------------------------------------------------------------
    def saturated(self, tugs: Sequence[Tug]) -> list[Tug]:
        return [tg for tg in tugs if (d := self._sat.get(tg.id)) is not None and d.on]

    def estimate_alarm(self, i: int, ctl: Any) -> str:
        name, unit = ESTIMATES[i]
        upper = self._est_side[i] > 0
        return (f"drag estimate {name} held at its {'upper' if upper else 'lower'} bound "
                f"{ctl.drag_max[i] if upper else 0.0:g} {unit}: the true drag may lie outside [0, "
                f"{ctl.drag_max[i]:g}]; reset estimates or check drag_max")

    def estimate_conditions(self, ctl: Any) -> list[Condition]:
        return [Condition(f"estimate:{ESTIMATES[i][0]}", "warning", "adaptive controller", self.estimate_alarm(i, ctl))
                for i, est in enumerate(self._est) if est.on]
