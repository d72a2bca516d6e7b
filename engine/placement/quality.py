"""The exact objective of a layout on its attainable zonotope: the capability (the inscribed ball's radius,
N), the demand factor for a design set of wrenches, each after the worst loss of up to k tugs; `layout_quality`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..grasp import wrench_bound
from ..hull import Layout
from .perimeter import _PAR, _TOL, PlacementError

# ----------------------------------------------------------------------------------------------------------
# the exact objective


def _columns(points: ArrayLike, alpha: ArrayLike, L: float) -> np.ndarray:
    """Scaled unit columns (3, M): [cos a, sin a, (x sin a - y cos a) / L]."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    a = np.asarray(alpha, dtype=float).reshape(-1)
    c, s = np.cos(a), np.sin(a)
    return np.vstack([c, s, (p[:, 0] * s - p[:, 1] * c) / L])


def _pair_normals(G: np.ndarray) -> np.ndarray:
    """Unit cross products of the non-parallel column pairs of G (3, N), both signs: (2K, 3)."""
    j, k = np.triu_indices(G.shape[1], 1)
    c = np.cross(G[:, j].T, G[:, k].T)
    nc = np.linalg.norm(c, axis=1)
    cn = np.linalg.norm(G, axis=0)
    keep = nc > _PAR * cn[j] * cn[k]
    n = c[keep] / nc[keep, None]
    return np.vstack([n, -n])


def _omega(n: np.ndarray, W: np.ndarray | None) -> np.ndarray:
    """Support of the design set (scaled) in directions n (..., 3); 1 for the capability objective."""
    if W is None:
        return np.ones(n.shape[:-1])
    return (n @ W.T).max(axis=-1)


def _topk(Q: np.ndarray, k: int) -> np.ndarray:
    """Sum of the k largest entries along the last axis."""
    if k <= 0:
        return np.zeros(Q.shape[:-1])
    if k == 1:
        return Q.max(axis=-1)
    if k >= Q.shape[-1]:
        return Q.sum(axis=-1)
    return np.partition(Q, Q.shape[-1] - k, axis=-1)[..., -k:].sum(axis=-1)


def _values(G: np.ndarray, u: np.ndarray, k: int, W: np.ndarray | None) -> np.ndarray:
    """h_k(n) / omega(n) for every pair normal of G: the per-normal objective."""
    n = _pair_normals(G)
    if n.shape[0] == 0:
        return np.zeros(1)
    Q = np.maximum(n @ G, 0.0) * u
    h = Q.sum(axis=1) - _topk(Q, k)
    om = _omega(n, W)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(om > 0, np.maximum(h, 0.0) / np.where(om > 0, om, 1.0), np.inf)


def _design(W: ArrayLike, L: float, eps: float = 1e-3) -> np.ndarray:
    """A design set in scaled coordinates, reduced to its convex hull's vertices, plus a ball of eps * max|w|
    (the six axis points scaled): a layout without force closure then scores 0."""
    Ws = np.atleast_2d(np.asarray(W, dtype=float)) * np.array([1.0, 1.0, 1.0 / L])
    Ws = Ws[np.linalg.norm(Ws, axis=1) > 0]
    if Ws.shape[0] == 0:
        raise PlacementError("demand: the design set has no nonzero wrench")
    r = eps * float(np.linalg.norm(Ws, axis=1).max())
    Ws = np.vstack([Ws, r * np.eye(3), -r * np.eye(3)])
    try:
        from scipy.spatial import ConvexHull
        Ws = Ws[ConvexHull(Ws).vertices]
    except Exception:  # flat or tiny sets: keep every point (omega is exact either way)
        pass
    return Ws


def inradius(B: ArrayLike, u_max: ArrayLike, length: float, tolerate: int = 0) -> float:
    """The capability objective (N): radius of the largest ball about 0 inside diag(1, 1, 1/length) B [0, u]^N,
    after the worst loss of up to `tolerate` tugs (0 without force closure)."""
    B = np.asarray(B, dtype=float)
    G = B * np.array([[1.0], [1.0], [1.0 / length]])
    u = np.broadcast_to(np.asarray(u_max, dtype=float), (B.shape[1],))
    if B.shape[1] - tolerate < 2:
        return 0.0
    v = float(_values(G, u, tolerate, None).min())
    return v if v > _TOL else 0.0


def demand_factor(B: ArrayLike, u_max: ArrayLike, W: ArrayLike, length: float, tolerate: int = 0) -> float:
    """The largest lam with lam * w attainable for every design wrench w (rows of W, physical units), after the
    worst loss of up to `tolerate` tugs (exact: min_n h(n) / max_w n . w over the facet normals)."""
    B = np.asarray(B, dtype=float)
    G = B * np.array([[1.0], [1.0], [1.0 / length]])
    u = np.broadcast_to(np.asarray(u_max, dtype=float), (B.shape[1],))
    Ws = np.atleast_2d(np.asarray(W, dtype=float)) * np.array([1.0, 1.0, 1.0 / length])
    if B.shape[1] - tolerate < 2:
        return 0.0
    if inradius(B, u, length, tolerate) <= 0.0:
        return 0.0
    return float(_values(G, u, tolerate, Ws).min())


def design_wrenches(peaks: ArrayLike = (), *, drag: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
                    current: float = 0.0, wind: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
                    step_deg: float = 10.0) -> np.ndarray:
    """A design set (k, 3) of body-frame wrenches: the peak demands `peaks` (k0, 3), the steady load of a
    current of speed `current` (m/s) and of the wind `wind` (body force and moment, rotated with the heading)
    at every heading (step_deg), and each peak with each steady load added.

    The current's load at relative heading b is the drag D (X_u, Y_v) times the relative water velocity."""
    P = np.asarray(peaks, dtype=float).reshape(-1, 3)
    b = np.deg2rad(np.arange(0.0, 360.0 - 1e-9, step_deg))
    c, s = np.cos(b), np.sin(b)
    X, Y = float(drag[0]), float(drag[1])
    wf = np.hypot(float(wind[0]), float(wind[1]))
    env = np.column_stack([(X * current + wf) * c, (Y * current + wf) * s, np.full(b.size, abs(float(wind[2])))])
    env = np.vstack([env, env * [1, 1, -1]]) if wind[2] else env
    if not (current > 0 or wf > 0 or wind[2]):
        env = np.zeros((0, 3))
    out = [P, env]
    if P.size and env.size:
        out.append((P[:, None, :] + env[None, :, :]).reshape(-1, 3))
    W = np.vstack(out) if any(x.size for x in out) else np.zeros((0, 3))
    return W[np.linalg.norm(W, axis=1) > 0]


# ----------------------------------------------------------------------------------------------------------
# layout quality


@dataclass(frozen=True)
class LayoutQuality:
    """What a layout can do: capability (N, scaled wrench space), eq (6), demand factor, and single losses."""

    capability: float
    eq6: float
    length: float
    closure: bool
    loss_capability: tuple[float, ...]    # capability after losing tug i
    loss_closure: tuple[bool, ...]
    worst: int | None                     # the single loss that costs most (None for no tugs)
    tolerated: dict                       # k -> capability after the worst loss of up to k tugs
    demand: float | None = None           # demand factor, intact (None without a design set)
    loss_demand: tuple[float, ...] | None = None

    @property
    def redundant(self) -> bool:
        return bool(self.loss_closure) and all(self.loss_closure)

    def as_dict(self) -> dict:
        return {"capability_n": self.capability, "eq6": self.eq6, "length_m": self.length, "closure": self.closure,
                "loss_capability_n": list(self.loss_capability), "loss_closure": list(self.loss_closure),
                "worst_tug": self.worst, "worst_loss_capability_n": min(self.loss_capability, default=0.0),
                "redundant": self.redundant, "tolerated": {str(k): v for k, v in self.tolerated.items()},
                "demand_factor": self.demand,
                "loss_demand_factor": None if self.loss_demand is None else list(self.loss_demand)}


def layout_quality(layout: Layout, length: float, W: np.ndarray | Sequence[Sequence[float]] | None = None,
                   tolerate: int = 0) -> LayoutQuality:
    """The capability, eq (6), the capability (and demand factor) after each single loss, and the worst tug."""
    B, u = layout.B, layout.u_max
    n = layout.n
    cap = inradius(B, u, length)
    keep = [np.flatnonzero(np.arange(n) != i) for i in range(n)]
    lc = tuple(inradius(B[:, k], u[k], length) for k in keep)
    lcl = tuple(c > 0.0 for c in lc)
    worst = int(np.argmin(lc)) if n else None  # ties: the smaller index
    tol = {k: inradius(B, u, length, k) for k in range(1, max(1, tolerate) + 1)}
    dem = ld = None
    if W is not None and len(W):
        dem = demand_factor(B, u, W, length)
        ld = tuple(demand_factor(B[:, k], u[k], W, length) for k in keep)
    return LayoutQuality(cap, wrench_bound(B, u), length, cap > 0.0, lc, lcl, worst, tol, dem, ld)
