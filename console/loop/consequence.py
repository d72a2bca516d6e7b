"""Consequence analysis (issue 20 item 5): would the swarm still hold the present environment after its worst
single tug loss? A DP console's online check, run by the loop at CHECK_HZ on the controller's load estimate b_hat.

The demand is the body wrench that balances the estimated load with a margin, W = -(1 + margin) R(psi)^T b_hat
(margin 20 % by default). `engine.grasp.loss_limits` gives the largest scale of W inside the attainable set
intact and after each single loss (exact, one ray through the zonotope's facets; a loss that breaks force
closure counts as 0). A scale below 1 means: not held.

    warning  "consequence"  while some single loss would not hold it (names the tug, the present current and what
                            that loss would leave in its direction)
    alarm    "capability"   while even the intact swarm would not

Hysteresis: raised when the scale falls below 1, cleared only when it is back above 1 / (1 - HYSTERESIS) (10 %
more than needed) or the load falls below NEGLIGIBLE of the swarm's capability along it (the estimate's
residue of a transient in still water raises nothing). It is a station-keeping check: the loop runs it while
holding or regulating, not while tracking a trajectory (whose planner counts the estimate in its demand, and
during which b_hat also absorbs tracking transients).

The attainable set is the swarm's whole zonotope, what an optimising allocator reaches (daqp, osqp, bvls). The
paper's commutation allocator drives three opposing pairs only, so on a layout with more tugs it reaches less
than the analysis says: use an optimising allocator where the consequence analysis is relied on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from engine.capability import environment_report
from engine.grasp import loss_limits

__all__ = ["CHECK_HZ", "DEFAULT_MARGIN", "HYSTERESIS", "NEGLIGIBLE", "ConsequenceMonitor", "ConsequenceState"]

DEFAULT_MARGIN = 0.2
HYSTERESIS = 0.1
NEGLIGIBLE = 0.05     # a load needing under 5 % of the intact capability along it counts as none
CHECK_HZ = 2.0


@dataclass(frozen=True)
class ConsequenceState:
    warning: str | None   # the consequence warning's text while raised
    alarm: str | None     # the capability alarm's text while raised
    scale_intact: float   # largest scale of the margin-loaded demand, intact (inf: no load)
    scale_worst: float    # ... after the worst single loss
    worst_tug: int | None  # its layout index


def _dir(deg: float) -> str:
    return f"{int(round(deg)) % 360:03d}"


def check_margin(margin: float) -> float:
    """The consequence margin as a float; ValueError unless in [0, 10)."""
    if not (math.isfinite(margin) and 0.0 <= margin < 10.0):
        raise ValueError(f"consequence margin: must be in [0, 10), got {margin!r}")
    return float(margin)


class ConsequenceMonitor:
    def __init__(self, margin: float = DEFAULT_MARGIN) -> None:
        self.margin = check_margin(margin)
        self._warn = False
        self._alarm = False
        self.state = ConsequenceState(None, None, math.inf, math.inf, None)

    def update(self, B: np.ndarray, u_max: np.ndarray, mask: np.ndarray, load: Any, drag: Any, psi: float,
               ids: Sequence[int]) -> ConsequenceState:
        """One check: B (3, N), u_max (N,), mask (N,) available, load b_hat (world Fx, Fy, Mz), drag estimate,
        heading psi (rad), ids the tugs' ids in layout order."""
        c, s = math.cos(psi), math.sin(psi)
        body = np.array([c * load[0] + s * load[1], -s * load[0] + c * load[1], float(load[2])])
        W = -(1.0 + self.margin) * body
        if not np.any(W) or not np.any(mask):
            self._warn = self._alarm = False
            self.state = ConsequenceState(None, None, math.inf, math.inf, None)
            return self.state
        lim, _, losses = loss_limits(B, u_max, W[None, :], mask)
        si = float(lim[0])
        sw, worst = math.inf, None
        for i, (li, closed) in losses.items():
            v = float(li[0]) if closed else 0.0
            if v < sw:
                sw, worst = v, i
        negligible = si > (1.0 + self.margin) / NEGLIGIBLE   # the load itself needs < NEGLIGIBLE of capability
        clear = 1.0 / (1.0 - HYSTERESIS)
        self._alarm = not negligible and (si < 1.0 or (self._alarm and si < clear))
        self._warn = not negligible and worst is not None and (sw < 1.0 or (self._warn and sw < clear))
        env = environment_report(load, drag, psi)
        sp, dr = env["current_mps"], env["current_dir_deg"]
        cur = "the present environment" if sp is None else f"the present current {sp:.2f} m/s toward {_dir(dr)}"
        m = f" (+{self.margin:.0%} margin)"
        warn = alarm = None
        if self._warn and worst is not None:
            left = "no force closure after it" if sw == 0.0 else (
                f"{sw * (1.0 + self.margin) * sp:.2f} m/s left" if sp is not None else f"{sw:.0%} of it left")
            warn = f"loss of tug {ids[worst]} would not hold {cur}{m}: {left}"
        if self._alarm:
            cap = f"{si * (1.0 + self.margin) * sp:.2f} m/s" if sp is not None else f"{si:.0%} of it"
            alarm = f"the swarm cannot hold {cur}{m}: it can hold {cap} in that direction"
        self.state = ConsequenceState(warn, alarm, si, sw, worst)
        return self.state
