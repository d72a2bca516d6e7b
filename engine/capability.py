"""DP capability in what an operator reads: the limiting current speed per direction (DNV-ST-0111 level 1).

With the barge at rest at heading psi in a world current c = s c^ (speed s, unit direction c^ it sets toward),
the plant's drag law (engine.vessel) puts the body-frame load s D R(psi)^T c^ on it (D = diag(X_u, Y_v), no
moment: the drag acts at the centroid). The swarm must produce its negative,

    w(s) = -s [X_u cu, Y_v cv, 0],   [cu, cv] = R(psi)^T c^,

which is linear in s: the limiting speed is the largest s with w(s) in the attainable zonotope B [0, u_max]^N,
a ray-zonotope intersection, in closed form through the zonotope's facet normals (engine.grasp.AttainableSet's
scale limit; an LP gives the same to rounding). After the loss of one tug the facet normals are the intact
ones with that tug's share taken off every offset (engine.grasp.loss_limits), so the 36 directions intact and
after every single loss cost one pass.

Directions and headings are compass degrees (clockwise from north, the world y axis; the engine's angles are
counter-clockwise from x, east): compass theta is the math angle 90 - theta. The current's direction is where it
sets toward (as `vessel.current` is a velocity).

A loss that leaves the swarm without force closure cannot keep position whatever the current (some wrench,
e.g. a yaw moment, could not be answered): its limit counts as 0 in the worst-loss curve.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .grasp import loss_limits
from .heading import compass_to_math, math_to_compass

__all__ = [
    "CurrentCapability",
    "compass_to_math",
    "current_capability",
    "current_wrench_rays",
    "environment_report",
    "equivalent_current",
    "math_to_compass",
]


def current_wrench_rays(drag: Sequence[float] | np.ndarray, psi: float, directions_deg: ArrayLike) -> np.ndarray:
    """The body wrench per unit current speed (k, 3) the swarm must produce to hold against a current setting
    toward each compass direction, the barge at math heading psi (rad): -[X_u cu, Y_v cv, 0]."""
    a = compass_to_math(directions_deg)
    cx, cy = np.cos(a), np.sin(a)
    c, s = math.cos(psi), math.sin(psi)
    cu, cv = c * cx + s * cy, -s * cx + c * cy
    return -np.column_stack([drag[0] * cu, drag[1] * cv, np.zeros_like(cu)])


def equivalent_current(load: Sequence[float] | np.ndarray, drag: Sequence[float] | np.ndarray,
                       psi: float) -> tuple[float, float]:
    """The current (speed m/s, compass direction it sets toward, deg) whose drag at rest is the world-frame load
    (Fx, Fy) at math heading psi: c = R D^-1 R^T F (the inverse of engine.vessel.Vessel.load without wind).
    A zero drag component gives an infinite speed along it (no current could be told from the load)."""
    c, s = math.cos(psi), math.sin(psi)
    fu, fv = c * load[0] + s * load[1], -s * load[0] + c * load[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cu = fu / drag[0] if drag[0] > 0 else (0.0 if fu == 0 else math.copysign(math.inf, fu))
        cv = fv / drag[1] if drag[1] > 0 else (0.0 if fv == 0 else math.copysign(math.inf, fv))
    wx, wy = c * cu - s * cv, s * cu + c * cv
    speed = float(math.hypot(wx, wy))
    direction = float(math_to_compass(math.atan2(wy, wx))) if speed > 0 and math.isfinite(speed) else 0.0
    return speed, direction


@dataclass(frozen=True, eq=False)
class CurrentCapability:
    """The limiting current speed (m/s) per compass direction, intact and after the worst single tug loss."""

    heading_deg: float                 # compass heading of the barge
    direction_deg: np.ndarray          # (k,) compass directions the current sets toward
    limit_mps: np.ndarray              # (k,) intact
    limit_worst_loss_mps: np.ndarray   # (k,) smallest over single losses (0 where a loss breaks closure)
    worst_tug_id: np.ndarray           # (k,) the tug (1..N) whose loss gives it (0: no tug available)
    loss_limits_mps: dict              # {tug id: (k,) the limit after that loss, as the LP gives it}
    loss_closure: dict                 # {tug id: closure after that loss}
    closure: bool                      # intact force closure

    def as_dict(self) -> dict:
        """JSON-ready: the public fields (infinite limits, from zero drag, as null)."""
        def fin(a: ArrayLike) -> list[float | None]:
            return [float(x) if math.isfinite(x) else None for x in np.asarray(a, dtype=float)]
        return {
            "heading_deg": float(self.heading_deg),
            "direction_deg": [float(x) for x in self.direction_deg],
            "limit_mps": fin(self.limit_mps),
            "limit_worst_loss_mps": fin(self.limit_worst_loss_mps),
            "worst_tug_id": [int(x) for x in self.worst_tug_id],
            "closure": bool(self.closure),
        }

    def at(self, direction_deg: float) -> tuple[float, float, int]:
        """(intact limit, worst-loss limit, worst tug id) at a compass direction, linear between the tabulated
        directions (wrapping at 360; a table of regular steps, as `current_capability` makes without
        `directions_deg`)."""
        d = np.asarray(self.direction_deg, dtype=float)
        x = float(direction_deg) % 360.0
        step = float(d[1] - d[0]) if d.size > 1 else 360.0
        i = int(x // step) % d.size
        j = (i + 1) % d.size
        f = (x - i * step) / step

        def lerp(a: np.ndarray) -> float:
            return float(a[i] + f * (a[j] - a[i])) if math.isfinite(a[i]) and math.isfinite(a[j]) else float(a[i])
        return lerp(self.limit_mps), lerp(self.limit_worst_loss_mps), int(self.worst_tug_id[i if f < 0.5 else j])


def current_capability(B: ArrayLike, u_max: ArrayLike, drag: ArrayLike, heading_deg: float,
                       mask: ArrayLike | None = None, step_deg: float = 10.0,
                       directions_deg: ArrayLike | None = None) -> CurrentCapability:
    """The capability table of layout B (3, N) with thrust limits u_max and availability mask, for the barge at
    compass heading `heading_deg` with drag (X_u, Y_v, ...) (N s/m): directions 0, step_deg, ... < 360, or
    exactly the compass `directions_deg` given (e.g. a campaign's current directions)."""
    if not (math.isfinite(step_deg) and 0 < step_deg <= 180):
        raise ValueError(f"step_deg: must be in (0, 180], got {step_deg!r}")
    dr = np.asarray(drag, dtype=float).reshape(-1)
    if dr.size < 2 or not np.all(np.isfinite(dr[:2])) or np.any(dr[:2] < 0):
        raise ValueError(f"drag: expected X_u, Y_v >= 0, got {dr.tolist()}")
    hd = float(heading_deg)
    if not math.isfinite(hd):
        raise ValueError(f"heading_deg: must be finite, got {heading_deg!r}")
    if directions_deg is None:
        dirs = np.arange(0.0, 360.0 - 1e-9, float(step_deg))
    else:
        dirs = np.mod(np.asarray(directions_deg, dtype=float).reshape(-1), 360.0)
        if dirs.size == 0 or not np.all(np.isfinite(dirs)):
            raise ValueError(f"directions_deg: expected finite compass directions, got {directions_deg!r}")
    psi = float(compass_to_math(hd))
    W = current_wrench_rays(dr, psi, dirs)
    intact, closure, raw = loss_limits(B, u_max, W, mask)
    k = dirs.size
    worst = np.full(k, math.inf)
    tug = np.zeros(k, dtype=int)
    per: dict[int, np.ndarray] = {}
    closed: dict[int, bool] = {}
    for i, (lim, cl) in raw.items():  # in index order: ties go to the smaller id
        per[i + 1], closed[i + 1] = lim, cl
        eff = lim if cl else np.zeros(k)
        better = eff < worst
        worst = np.where(better, eff, worst)
        tug = np.where(better, i + 1, tug)
    if not raw:
        worst = np.zeros(k)
    return CurrentCapability(hd % 360.0, dirs, intact, worst, tug, per, closed, closure)


def environment_report(load: Iterable[float], drag: Sequence[float] | np.ndarray, psi: float) -> dict:
    """The environment as an operator reads it (JSON-ready): a world-frame load estimate (Fx, Fy, Mz) (the
    controller's b_hat) at math heading psi (rad), with drag (X_u, Y_v) (the drag estimate):

    `force_n` [Fx, Fy] and `moment_nm` (world frame), `body` [Fx, Fy, Mz] (R(psi)^T load), and the equivalent
    current `current_mps`, `current_dir_deg` (compass, the direction it sets toward) by `equivalent_current`
    (None where a zero drag leaves it undetermined)."""
    c, s = math.cos(psi), math.sin(psi)
    fx, fy, mz = (float(a) for a in load)
    speed, direction = equivalent_current((fx, fy), drag, psi)
    ok = math.isfinite(speed)
    return {"force_n": [fx, fy], "moment_nm": mz, "body": [c * fx + s * fy, -s * fx + c * fy, mz],
            "current_mps": speed if ok else None, "current_dir_deg": direction if ok else None}
