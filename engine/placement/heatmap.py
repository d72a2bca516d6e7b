"""The heat map: what one more tug would add at each station of the perimeter (the objective's gain, exact)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..hull import Hull, Layout
from .perimeter import _TOL, Perimeter, PlacementError, default_length
from .quality import _columns, _pair_normals, inradius
from .search import _Search

# ----------------------------------------------------------------------------------------------------------
# the heat map: what one more tug would add


@dataclass(frozen=True)
class HeatMap:
    """What one more tug at each station along the hull would add to the objective (capability, N, after the
    worst loss of up to `tolerate` tugs). Station j is at arc position s[j] (point points[j]) pushing its best
    allowed direction alpha[j]; gain[j] = value[j] - base >= 0."""

    s: np.ndarray         # (M,) arc positions (m), increasing from vertex 0
    points: np.ndarray    # (M, 2) body-frame contacts
    alpha: np.ndarray     # (M,) the best push direction there (rad)
    value: np.ndarray     # (M,) the objective with the extra tug
    gain: np.ndarray      # (M,) value - base
    soft_gain: np.ndarray  # (M,) the same for the soft minimum over directions (see heat_map)
    base: float           # the objective of the tugs as they are
    u_add: float          # the added tug's thrust limit (N)
    tolerate: int
    length: float

    @property
    def best(self) -> int:
        """Index of the station where one more tug adds most (the first on ties)."""
        return int(np.argmax(self.gain))

    def as_dict(self) -> dict:
        return {"s_m": self.s.tolist(), "points": self.points.tolist(), "alpha_deg": np.degrees(self.alpha).tolist(),
                "gain_n": self.gain.tolist(), "soft_gain_n": self.soft_gain.tolist(), "value_n": self.value.tolist(), "base_n": self.base,
                "u_add_n": self.u_add, "tolerate": self.tolerate, "length_m": self.length, "best": self.best}


def heat_map(hull: Hull, layout: Layout, available: ArrayLike | None = None, *, u_add: float | None = None,
             tolerate: int = 0, length: float | None = None, cone_deg: float = 0.0,
             step: float | None = None) -> HeatMap:
    """What one more tug (thrust limit u_add, default the mean of the available tugs') would add to the capability
    (after the worst loss of up to `tolerate` tugs) at every station along the hull: a grid of `step` (m, default
    perimeter / 240) on every edge and every vertex, each with the best push direction allowed there (its cone
    of `cone_deg` about the inward normal, or a corner's normal cone, fanned out). Exact, one vectorised pass
    (the same closed form as the search's best-station move); the tugs not `available` are left out.

    The objective is a minimum over directions, so where several directions bind at once (a point-symmetric
    layout such as the paper's (23): h(n) = h(-n)) one more tug adds exactly 0 everywhere. `soft_gain` is the
    gain of the soft minimum -tau log sum exp(-h / tau), tau = 0.1 u_add, over the same directions: it ranks
    the stations by how much they lift the weakest directions together, and is what to draw when `gain` is flat."""
    avail = np.ones(layout.n, bool) if available is None else np.asarray(available, dtype=bool).reshape(-1)
    if avail.size != layout.n:
        raise PlacementError(f"available: expected {layout.n} entries, got {avail.size}")
    tolerate = int(tolerate)
    if tolerate < 0:
        raise PlacementError(f"tolerate: must be >= 0, got {tolerate}")
    if not (math.isfinite(cone_deg) and 0.0 <= cone_deg < 90.0):
        raise PlacementError(f"cone: must be between 0 and 90 deg (exclusive), got {cone_deg!r}")
    per = Perimeter(hull)
    L = default_length(hull) if length is None else float(length)
    idx = np.flatnonzero(avail)
    u = layout.u_max[idx]
    ua = float(np.mean(u)) if u_add is None and u.size else float(u_add if u_add is not None else 1.0)
    if not (math.isfinite(ua) and ua > 0):
        raise PlacementError(f"u_add: must be a positive number of N, got {u_add!r}")
    h = step or per.length / 240.0
    if not (math.isfinite(h) and h > 0):
        raise PlacementError(f"step: must be a positive number of metres, got {step!r}")
    cs, ca = per.stations(h, math.radians(cone_deg))
    G = _columns(layout.points[idx], layout.alpha[idx], L)
    base = inradius(layout.B[:, idx], u, L, tolerate) if idx.size - tolerate >= 2 else 0.0
    if idx.size == 0:
        vals = sg = np.zeros(cs.size)
    else:
        # The search's move: the extra tug's column (index n) replaced by every candidate; the placeholder column
        # itself never enters (moves() leaves column i out).
        srch = _Search(per, np.append(u, ua), L, tolerate, None, 0.0, math.radians(cone_deg))
        Ga, Cc = np.hstack([G, G[:, :1]]), _columns(per.point(cs), ca, L)
        vals, _ = srch.moves(Ga, idx.size, Cc)
        vals = np.where(np.isfinite(vals), vals, 0.0)
        vals = np.where(vals > _TOL, vals, 0.0)
        sg = _soft_gain(G, u, Cc, ua, tolerate, 0.1 * ua)
    # one value per position: the best direction among a corner's fan
    order = np.lexsort((-sg, -vals, cs))
    cs, ca, vals, sg = cs[order], ca[order], vals[order], sg[order]
    first = np.r_[True, np.diff(cs) > 1e-12]
    cs, ca, vals, sg = cs[first], ca[first], vals[first], sg[first]
    return HeatMap(cs, per.point(cs), ca, vals, np.maximum(vals - base, 0.0), sg, float(base), ua, tolerate, L)


def _sphere(m: int) -> np.ndarray:
    """m directions spread evenly over the unit sphere (a Fibonacci lattice), (m, 3)."""
    i = np.arange(m) + 0.5
    z = 1.0 - 2.0 * i / m
    r = np.sqrt(1.0 - z * z)
    ph = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(ph), r * np.sin(ph), z])


def _soft_gain(G: np.ndarray, u: np.ndarray, C: np.ndarray, ua: float, k: int, tau: float) -> np.ndarray:
    """Soft-minimum gain of adding each candidate column of C (3, M) (limit ua) to G (3, n), after the worst
    loss of up to k tugs, over a fixed set of directions; >= 0 since the extra tug never lowers any h_k(n)."""
    n = np.vstack([_pair_normals(G), _sphere(400)]) if G.shape[1] >= 2 else _sphere(400)
    Q = np.maximum(n @ G, 0.0) * u                           # (K, n) shares
    c = np.maximum(n @ C, 0.0) * ua                          # (K, M)
    h = Q.sum(axis=1)
    if k == 0:
        hb, ha = h, h[:, None] + c
    else:
        part = -np.sort(-Q, axis=1)[:, :k]
        sk = part.sum(axis=1)
        tk = part[:, -1] if Q.shape[1] >= k else np.zeros(len(Q))
        hb = h - sk
        ha = hb[:, None] + np.minimum(c, tk[:, None])         # the extra tug's share, unless it is the one lost

    def smin(x: np.ndarray, axis: int) -> np.ndarray:
        m = x.min(axis=axis)
        return m - tau * np.log(np.exp(-(x - np.expand_dims(m, axis)) / tau).sum(axis=axis))

    return np.maximum(smin(ha, 0) - smin(hb, 0), 0.0)
