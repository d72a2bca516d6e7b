"""Re-grasp: a new layout for the tugs that survive a loss, and their transits along the perimeter with no
tug passing another (`plan_regrasp`, `RegraspPlan`, `transit_target`, `transit_done`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..hull import Hull, Layout
from .perimeter import Perimeter, PlacementError, default_length, default_spacing
from .quality import inradius
from .search import Placement, place

# ----------------------------------------------------------------------------------------------------------
# re-grasp


@dataclass(frozen=True)
class RegraspPlan:
    """Move the surviving tugs to new stations along the perimeter. Tug i (survivors only) leaves s0[i] at t0,
    moves the signed arc distance d[i] at `speed` (the order of the tugs around the hull never changes, so no
    tug passes another), and pushes again on arrival at t0 + |d[i]| / speed."""

    t0: float
    speed: float
    tugs: np.ndarray            # survivor indices into the layout
    s0: np.ndarray              # start arc positions
    d: np.ndarray               # signed arc displacement (m; + = counter-clockwise)
    points: np.ndarray          # (n, 2) target contact points
    alpha: np.ndarray           # (n,) target push directions
    capability_before: float    # capability (N) of the survivors where they are
    capability_after: float     # capability (N) in the new layout
    transit_m: float            # sum of |d|
    assignment_m: float         # the linear_sum_assignment optimum (a lower bound on transit_m; equal here)
    perimeter: float
    placement: Placement = field(repr=False)

    @property
    def arrival(self) -> np.ndarray:
        return self.t0 + np.abs(self.d) / self.speed

    @property
    def duration(self) -> float:
        return float(np.max(np.abs(self.d), initial=0.0) / self.speed)

    def s_at(self, t: float) -> np.ndarray:
        """Arc positions of the survivors at time t."""
        tr = np.clip((t - self.t0) * self.speed, 0.0, None)
        return np.mod(self.s0 + np.sign(self.d) * np.minimum(np.abs(self.d), tr), self.perimeter)

    def moving(self, t: float) -> np.ndarray:
        """(n,) bool: survivor still in transit at t (pushes nothing)."""
        return (np.abs(self.d) > 1e-9) & (t < self.arrival - 1e-12)

    def apply(self, layout: Layout, arrived: Sequence[bool] | np.ndarray) -> Layout:
        """`layout` with the survivors flagged in `arrived` (n,) at their new stations."""
        p, a = layout.points.copy(), layout.alpha.copy()
        for j, i in enumerate(self.tugs):
            if arrived[j]:
                p[i], a[i] = self.points[j], self.alpha[j]
        return Layout(p, a, layout.u_max)

    def as_dict(self) -> dict:
        return {"t0": self.t0, "speed_m_s": self.speed, "tugs": self.tugs.tolist(), "s0_m": self.s0.tolist(),
                "d_m": self.d.tolist(), "arrival_s": self.arrival.tolist(), "duration_s": self.duration,
                "points": self.points.tolist(), "alpha_deg": np.degrees(self.alpha).tolist(),
                "capability_before_n": self.capability_before, "capability_after_n": self.capability_after,
                "transit_m": self.transit_m, "assignment_m": self.assignment_m}


def transit_target(per: Perimeter, s0: float, d: float, s_now: float, *, reach: float = 0.4) -> float:
    """Where to send a tug on a re-grasp transit (arc position) from s0 by the signed arc d, now at s_now.

    A tug goes to any station by the shorter way round the hull; the plan keeps the tugs' order, so a transit
    may be the longer way (|d| over half the perimeter). Such a tug is sent a waypoint a quarter perimeter
    ahead of where it is, in the plan's direction, until the rest of its way is under `reach` x the perimeter;
    then its station s0 + d, whose shorter way is then the plan's."""
    P = per.length
    if abs(d) - transit_done(per, s0, d, s_now) <= reach * P:
        return float(per.wrap(s0 + d))
    return float(per.wrap(s_now + math.copysign(0.25 * P, d)))


def transit_done(per: Perimeter, s0: float, d: float, s_now: float) -> float:
    """The arc (m, >= 0) a tug on a transit from s0 by the signed arc d has covered in the plan's direction,
    now at s_now; 0 while it sits just behind its start (it has not left, or a report's noise)."""
    P = per.length
    done = float(np.mod((s_now - s0) * (1.0 if d >= 0 else -1.0), P))
    return 0.0 if done > (abs(d) + P) / 2 else done


def ordered_transit(per: Perimeter, s0: np.ndarray, s1: np.ndarray, u0: np.ndarray,
                    u1: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The order-preserving assignment of start positions s0 to targets s1 with least total arc travel:
    (target index per start, signed displacement per start), or None if no order-preserving assignment
    matches equal thrust limits. Lifting both sequences to the line, every order-preserving assignment is a
    shift j of the sorted targets (periodically extended); the cost is convex in j, so all shifts are scanned."""
    P, n = per.length, s0.size
    o0, o1 = np.argsort(s0), np.argsort(s1)
    a0, a1 = s0[o0], s1[o1]
    best = None
    for j in range(-2 * n, 2 * n + 1):
        idx = np.arange(n) + j
        tgt = a1[np.mod(idx, n)] + P * np.floor_divide(idx, n)
        if not np.array_equal(u0[o0], u1[o1][np.mod(idx, n)]):
            continue
        d = tgt - a0
        c = float(np.abs(d).sum())
        if best is None or c < best[0] - 1e-12:
            best = (c, idx, d)
    if best is None:
        return None
    _, idx, d = best
    tgt_of = np.empty(n, int)
    dd = np.empty(n)
    tgt_of[o0] = o1[np.mod(idx, n)]
    dd[o0] = d
    return tgt_of, dd


def plan_regrasp(hull: Hull, layout: Layout, available: ArrayLike, *, t0: float = 0.0, speed: float = 0.5,
                 spacing: float | None = None, cone_deg: float = 0.0, length: float | None = None,
                 quality: float = 0.5, seed: int = 0, starts: int = 2, kicks: int = 2, refine: int = 2) -> RegraspPlan:
    """A new layout for the available tugs of `layout`, reached with the least transit.

    The survivors' layout is designed with `place` (capability objective, starting also from where they are);
    among the local optima within `quality` of the best capability found, the one with the least total transit
    is chosen. Tugs are matched to stations by scipy.optimize.linear_sum_assignment on arc lengths around the
    hull (equal thrust limits only); on a closed curve an optimal matching can always be taken order-preserving,
    which is what is executed (so no transit crosses another tug's path)."""
    from scipy.optimize import linear_sum_assignment

    avail = np.asarray(available, dtype=bool).reshape(-1)
    if avail.size != layout.n:
        raise PlacementError(f"available: expected {layout.n} entries, got {avail.size}")
    if not (math.isfinite(speed) and speed > 0):
        raise PlacementError(f"speed: must be a positive number of m/s, got {speed!r}")
    if not 0.0 < quality <= 1.0:
        raise PlacementError(f"quality: must be in (0, 1], got {quality!r}")
    tugs = np.flatnonzero(avail)
    per = Perimeter(hull)
    L = default_length(hull) if length is None else float(length)
    u = layout.u_max[tugs]
    s_now = per.project(layout.points[tugs])
    sp = default_spacing(hull, tugs.size) if spacing is None else float(spacing)
    pl = place(hull, u, cone_deg=cone_deg, spacing=sp, tolerate=0, length=L, seed=seed, starts=starts,
               kicks=kicks, refine=refine, soften=(), initial=[(s_now, layout.alpha[tugs])])
    best_val = pl.local_optima[0][0]
    before = inradius(layout.B[:, tugs], u, L)
    chosen = None
    for val, s1, a1 in pl.local_optima:
        if val < quality * best_val:
            continue
        D = per.arc_distance(s_now[:, None], s1[None, :])
        D = np.where(u[:, None] == u[None, :], D, 1e6 + D)
        r, c = linear_sum_assignment(D)
        lsa = float(D[r, c].sum())
        ordered = ordered_transit(per, s_now, s1, u, u)
        if ordered is None:
            continue
        tgt_of, d = ordered
        cost = float(np.abs(d).sum())
        key = (round(cost, 9), -val)
        if chosen is None or key < chosen[0]:
            chosen = (key, val, s1, a1, tgt_of, d, lsa)
    if chosen is None:  # every optimum's order-preserving matching mixes tugs of different thrust limits
        raise PlacementError("re-grasp: no new layout keeps each tug's thrust limit and the tugs' order on the hull")
    _, val, s1, a1, tgt_of, d, lsa = chosen
    d = np.where(np.abs(d) < 1e-9, 0.0, d)
    pts = per.point(s1[tgt_of])
    return RegraspPlan(float(t0), float(speed), tugs, s_now, d, pts, a1[tgt_of], float(before), float(val),
                       float(np.abs(d).sum()), lsa, per.length, pl)
