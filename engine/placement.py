"""Placement design and re-grasp: where the swarm should push, and how it re-forms after losing a tug.

Pure numerics (no I/O, threads or clocks). Geometry is in the body frame; perimeter positions `s` are arc
lengths (m) along the hull boundary, counter-clockwise from vertex 0.

The quality of a layout is measured on the attainable set Z = B [0, u_max]^N in the scaled wrench space
(Fx, Fy, Mz / L), L a length (default half the hull's largest dimension):

* `capability`: the radius (N) of the largest ball about 0 inside Z, Ferrari and Canny's quality for bounded
  one-way pushes. Z is a zonotope whose facet normals are among the unit cross products of column pairs, its
  support is h(n) = sum_i u_i max(0, n . b_i), and the radius is min over those normals of h(n).
* `demand`: the largest factor lam with lam * W inside Z for a design set W of wrenches; it equals
  min_n h(n) / omega(n), omega the support function of W (a tiny ball is added to W so that a layout without
  force closure scores 0). lam >= 1 means the set is covered, with relative margin 1 - 1/lam.
* `tolerate = k`: the quality after the worst loss of up to k tugs. The intact normals describe every
  remainder exactly (each facet of a remainder is spanned by two surviving columns), so the worst loss is
  closed form per normal: h(n) minus the sum of its k largest per-tug shares u_i max(0, n . b_i).

The search (`place`) is global over the perimeter: every start (random feasible layouts, plus given ones)
runs coordinate ascent where each move puts one tug at its best station among all candidate stations on the
whole perimeter (every station's objective computed at once, exactly), then refines around the result on
finer grids. It is deterministic for a given seed. `plan_regrasp` designs a new layout for the tugs that
survive a loss and moves them there along the perimeter with no tug passing another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .grasp import wrench_bound
from .hull import Hull, Layout

__all__ = ["Perimeter", "LayoutQuality", "Placement", "PlacementError", "RegraspPlan", "place", "layout_quality",
           "inradius", "demand_factor", "design_wrenches", "plan_regrasp", "default_length", "default_spacing",
           "min_tugs", "HeatMap", "heat_map", "transit_target", "transit_done"]

_PAR = 1e-9      # relative |b_j x b_k| at or below which two columns count as parallel
_TOL = 1e-9      # objective values at or below this (N, or factor) count as zero: no closure
_REL = 1e-9      # relative improvement a move must make to be taken


class PlacementError(ValueError):
    """Inputs no placement can satisfy (too few tugs, spacing that does not fit, bad arguments)."""


def min_tugs(tolerate: int = 0) -> int:
    """Fewest tugs that can keep force closure after any loss of `tolerate` tugs in the planar wrench space.

    Every open half-space of R^3 must hold at least k + 1 pushes. In general position a plane through two
    pushes leaves the other N - 2 on its two sides; tilting it puts both pushes on the fuller side, so the
    other side holds at most (N - 2) // 2: N >= 2k + 4 (4 for closure, 6 for single-loss tolerance)."""
    return 2 * int(tolerate) + 4


def default_length(hull: Hull) -> float:
    """Half the hull's largest dimension (m): the moment scale of the capability objective."""
    v = hull.vertices
    d = np.sqrt(((v[:, None, :] - v[None, :, :]) ** 2).sum(-1))
    return 0.5 * float(d.max())


def default_spacing(hull: Hull, n: int) -> float:
    """A default minimum spacing (m) along the hull between contacts: a tenth of the largest dimension (a tug's
    beam on a barge), at most half the mean gap perimeter / N."""
    return min(0.2 * default_length(hull), Perimeter(hull).length / (2.0 * n))


# ----------------------------------------------------------------------------------------------------------
# the perimeter


class Perimeter:
    """Arc-length parametrisation of a hull's boundary, with the push directions allowed at each point."""

    def __init__(self, hull: Hull) -> None:
        v = np.asarray(hull.vertices, dtype=float)
        e = np.roll(v, -1, axis=0) - v
        ln = np.hypot(e[:, 0], e[:, 1])
        self.hull = hull
        self.vertices = v
        self.edges = e
        self.edge_length = ln
        self.start = np.concatenate(([0.0], np.cumsum(ln)[:-1]))  # arc length of vertex k
        self.length = float(ln.sum())
        nrm = np.arctan2(e[:, 0], -e[:, 1])  # inward (left) normal of a CCW edge: (-e_y, e_x)
        self.normal = nrm
        # At vertex k the normal cone runs CCW from the normal of edge k-1 to that of edge k.
        turn = np.mod(nrm - np.roll(nrm, 1), 2 * math.pi)
        self.vertex_lo = np.roll(nrm, 1)
        self.vertex_hi = np.roll(nrm, 1) + turn

    def wrap(self, s):
        return np.mod(s, self.length)

    def locate(self, s) -> tuple[np.ndarray, np.ndarray]:
        """(edge index, fraction along it) of arc positions s."""
        s = self.wrap(np.asarray(s, dtype=float))
        k = np.clip(np.searchsorted(self.start, s, side="right") - 1, 0, len(self.start) - 1)
        return k, (s - self.start[k]) / self.edge_length[k]

    def point(self, s) -> np.ndarray:
        """Body-frame points (..., 2) at arc positions s."""
        k, f = self.locate(s)
        return self.vertices[k] + f[..., None] * self.edges[k]

    def vertex_at(self, s, tol: float = 1e-9):
        """Index of the vertex at arc position s (scalar), or -1."""
        s = float(self.wrap(s))
        d = np.abs(self.start - s)
        d = np.minimum(d, self.length - d)
        k = int(np.argmin(d))
        return k if d[k] <= tol else -1

    def allowed(self, s, cone: float) -> tuple[float, float]:
        """The allowed push directions (rad, lo <= hi) at arc position s: within `cone` of an inward normal
        (at a vertex, of any direction of its normal cone)."""
        k = self.vertex_at(s)
        if k >= 0:
            return float(self.vertex_lo[k] - cone), float(self.vertex_hi[k] + cone)
        e, _ = self.locate(s)
        n = float(self.normal[int(e)])
        return n - cone, n + cone

    def project(self, points) -> np.ndarray:
        """Arc positions of the boundary points nearest to body-frame points (k, 2)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        v, e, ln = self.vertices, self.edges, self.edge_length
        f = np.clip(np.einsum("kej,ej->ke", p[:, None, :] - v[None], e) / ln**2, 0.0, 1.0)
        q = v[None] + f[..., None] * e[None]
        d = np.hypot(*(p[:, None, :] - q).transpose(2, 0, 1))
        k = np.argmin(d, axis=1)
        return self.wrap(self.start[k] + f[np.arange(len(p)), k] * ln[k])

    def arc_distance(self, a, b) -> np.ndarray:
        """Shortest distance along the perimeter between arc positions a and b (broadcast)."""
        d = np.abs(self.wrap(np.asarray(a, dtype=float)) - self.wrap(np.asarray(b, dtype=float)))
        return np.minimum(d, self.length - d)

    def stations(self, step: float, cone: float, n_dir: int | None = None, extra=()) -> tuple[np.ndarray, np.ndarray]:
        """Candidate stations (arc position, push direction): a grid of `step` (m) on every edge plus every vertex
        (with its normal cone fanned out), plus `extra` (s, alpha) pairs. Returns (s (M,), alpha (M,))."""
        S, A = [], []
        nd = 1 if cone <= 0 else (n_dir or 5)
        offs = np.linspace(-cone, cone, nd) if nd > 1 else np.zeros(1)
        for k, (s0, ln) in enumerate(zip(self.start, self.edge_length)):
            m = max(1, int(math.ceil(ln / step)))
            ss = s0 + ln * np.arange(1, m) / m
            for o in offs:
                S.append(ss)
                A.append(np.full(ss.size, self.normal[k] + o))
            lo, hi = self.vertex_lo[k] - cone, self.vertex_hi[k] + cone
            nv = max(3, int(math.ceil((hi - lo) / math.radians(10.0))) + 1)
            S.append(np.full(nv, s0))
            A.append(np.linspace(lo, hi, nv))
        for s, a in extra:
            S.append(np.array([float(self.wrap(s))]))
            A.append(np.array([float(a)]))
        return np.concatenate(S), np.concatenate(A)


# ----------------------------------------------------------------------------------------------------------
# the exact objective


def _columns(points, alpha, L: float) -> np.ndarray:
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


def _values(G: np.ndarray, u: np.ndarray, k: int, W) -> np.ndarray:
    """h_k(n) / omega(n) for every pair normal of G: the per-normal objective."""
    n = _pair_normals(G)
    if n.shape[0] == 0:
        return np.zeros(1)
    Q = np.maximum(n @ G, 0.0) * u
    h = Q.sum(axis=1) - _topk(Q, k)
    om = _omega(n, W)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(om > 0, np.maximum(h, 0.0) / np.where(om > 0, om, 1.0), np.inf)


def _design(W, L: float, eps: float = 1e-3) -> np.ndarray:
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


def inradius(B, u_max, length: float, tolerate: int = 0) -> float:
    """The capability objective (N): radius of the largest ball about 0 inside diag(1, 1, 1/length) B [0, u]^N,
    after the worst loss of up to `tolerate` tugs (0 without force closure)."""
    B = np.asarray(B, dtype=float)
    G = B * np.array([[1.0], [1.0], [1.0 / length]])
    u = np.broadcast_to(np.asarray(u_max, dtype=float), (B.shape[1],))
    if B.shape[1] - tolerate < 2:
        return 0.0
    v = float(_values(G, u, tolerate, None).min())
    return v if v > _TOL else 0.0


def demand_factor(B, u_max, W, length: float, tolerate: int = 0) -> float:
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


def design_wrenches(peaks=(), *, drag=(0.0, 0.0, 0.0), current: float = 0.0, wind=(0.0, 0.0, 0.0),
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


def layout_quality(layout: Layout, length: float, W=None, tolerate: int = 0) -> LayoutQuality:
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


# ----------------------------------------------------------------------------------------------------------
# the search


@dataclass(frozen=True)
class Placement:
    """A designed layout: tug i (in the order of the given u_max) at arc position s[i] pushing alpha[i]."""

    layout: Layout
    s: np.ndarray
    objective: str
    value: float                  # the objective: capability (N) or demand factor, after the worst k-loss
    tolerate: int
    length: float
    spacing: float
    cone_deg: float
    quality: LayoutQuality
    seed: int
    starts: int
    evaluations: int              # candidate layouts whose objective was computed
    local_optima: tuple = field(default=(), repr=False)  # (value, s, alpha) of every start's result, best first

    def as_dict(self) -> dict:
        return {"objective": self.objective, "value": self.value, "tolerate": self.tolerate,
                "length_m": self.length, "spacing_m": self.spacing, "cone_deg": self.cone_deg,
                "seed": self.seed, "starts": self.starts, "evaluations": self.evaluations,
                "s_m": self.s.tolist(), "layout": self.layout.as_dict(), "quality": self.quality.as_dict()}


class _Search:
    """Coordinate ascent on stations: each move gives one tug its best station among many (vectorized, exact)."""

    def __init__(self, per: Perimeter, u: np.ndarray, L: float, k: int, W, spacing: float, cone: float) -> None:
        self.per, self.u, self.L, self.k, self.W = per, u, L, k, W
        self.spacing, self.cone = spacing, cone
        self.evals = 0

    def cols(self, s, a) -> np.ndarray:
        return _columns(self.per.point(s), a, self.L)

    def score(self, G: np.ndarray) -> tuple[float, float]:
        v = _values(G, self.u, self.k, self.W)
        self.evals += 1
        return float(v.min()), float(np.sort(v)[:4].sum())

    def moves(self, G: np.ndarray, i: int, C: np.ndarray, tau: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(objective, tie-break) of the layout with tug i's column replaced by each candidate column of C (3, M).
        With tau > 0 the objective is the soft minimum -tau log sum exp(-v / tau) over the normals (a smoothed
        min for the first sweeps); with tau = 0 the exact min, and the sum of the four smallest as tie-break."""
        N, M = G.shape[1], C.shape[1]
        o = np.flatnonzero(np.arange(N) != i)
        GO, uO, ui, k, W = G[:, o], self.u[o], self.u[i], self.k, self.W
        # (a) normals of pairs among the other tugs: fixed, the candidate adds its share.
        n = _pair_normals(GO)
        QO = np.maximum(n @ GO, 0.0) * uO                       # (Ka, N-1)
        hO = QO.sum(axis=1)
        c = np.maximum(n @ C, 0.0) * ui                          # (Ka, M)
        if k == 0:
            ha = hO[:, None] + c
        else:
            part = -np.sort(-QO, axis=1)[:, :k]                  # the k largest shares, descending
            sk = part.sum(axis=1)
            tk = part[:, -1] if QO.shape[1] >= k else np.zeros(len(QO))
            ha = hO[:, None] + c - sk[:, None] - np.maximum(c - tk[:, None], 0.0)
        va = ha / _omega(n, W)[:, None] if W is not None else ha
        # (b) normals of pairs (other tug j, candidate): the candidate and tug j add nothing.
        g0, g1, g2 = (GO[r][:, None] for r in range(3))
        c0, c1, c2 = C[0][None, :], C[1][None, :], C[2][None, :]
        X = np.stack((g1 * c2 - g2 * c1, g2 * c0 - g0 * c2, g0 * c1 - g1 * c0), axis=-1)  # (N-1, M, 3)
        nx = np.sqrt(np.einsum("jmd,jmd->jm", X, X))
        ok = nx > _PAR * np.sqrt((GO * GO).sum(0))[:, None] * np.sqrt((C * C).sum(0))[None, :]
        X /= np.where(ok, nx, 1.0)[..., None]
        R = (X @ GO) * uO                                        # (N-1, M, N-1): signed shares
        hp = np.maximum(R, 0.0).sum(axis=2)
        hm = hp - R.sum(axis=2)
        if k == 1:
            hp = hp - np.maximum(R.max(axis=2), 0.0)
            hm = hm - np.maximum(-R.min(axis=2), 0.0)
        elif k > 1:
            hp = hp - _topk(np.maximum(R, 0.0), k)
            hm = hm - _topk(np.maximum(-R, 0.0), k)
        if W is not None:
            op, om = _omega(X, W), _omega(-X, W)
            hp = np.where(op > 0, hp / np.where(op > 0, op, 1.0), np.inf)
            hm = np.where(om > 0, hm / np.where(om > 0, om, 1.0), np.inf)
        V = np.vstack([va, np.where(ok, hp, np.inf), np.where(ok, hm, np.inf)])   # (K, M)
        self.evals += M
        prim = V.min(axis=0)
        if tau > 0:
            z = np.exp(-(np.where(np.isfinite(V), V, prim + 1e3 * tau) - prim) / tau)
            return prim - tau * np.log(z.sum(axis=0)), prim
        m = min(4, V.shape[0])
        sec = np.partition(V, m - 1, axis=0)[:m].sum(axis=0)
        return prim, sec

    def soft(self, G: np.ndarray, tau: float) -> tuple[float, float]:
        v = _values(G, self.u, self.k, self.W)
        self.evals += 1
        m = float(v.min())
        if tau > 0:
            f = np.isfinite(v)
            return m - tau * float(np.log(np.exp(-(v[f] - m) / tau).sum())), m
        return m, float(np.sort(v)[:4].sum())

    def feasible(self, s_all: np.ndarray, i: int, cand_s: np.ndarray) -> np.ndarray:
        if s_all.size < 2 or self.spacing <= 0:
            return np.ones(cand_s.size, bool)
        others = np.concatenate((s_all[:i], s_all[i + 1:]))
        d = np.abs(cand_s[:, None] - others[None, :])
        d = np.minimum(d, self.per.length - d)
        return d.min(axis=1) >= self.spacing - 1e-12

    def ascend(self, s, a, cand_s, cand_a, max_sweeps: int = 40, rng=None, tau: float = 0.0):
        """Coordinate ascent from (s, a) over the candidate stations; returns (s, a, (value, tie-break))."""
        s, a = s.copy(), a.copy()
        Cc = self.cols(cand_s, cand_a)
        G = self.cols(s, a)
        best = self.soft(G, tau)
        N = s.size
        for _ in range(max_sweeps):
            improved = False
            order = np.arange(N) if rng is None else rng.permutation(N)
            for i in order:
                ok = self.feasible(s, i, cand_s)
                if not ok.any():
                    continue
                prim, sec = self.moves(G, i, Cc[:, ok], tau)
                top = prim.max()
                tied = prim >= top - _REL * max(1.0, abs(top))
                j = int(np.argmax(np.where(tied, sec, -np.inf)))
                cand = (float(prim[j]), float(sec[j]))
                tb = _REL * max(1.0, abs(best[0]))
                if cand[0] > best[0] + tb or (tau == 0 and cand[0] >= best[0] - tb
                                              and cand[1] > best[1] + _REL * max(1.0, abs(best[1]))):
                    idx = np.flatnonzero(ok)[j]
                    s[i], a[i] = cand_s[idx], cand_a[idx]
                    G[:, i] = Cc[:, idx]
                    best = self.soft(G, tau)
                    improved = True
            if not improved:
                break
        return s, a, best

    def local_stations(self, s: np.ndarray, a: np.ndarray, h: float, dth: float) -> tuple[np.ndarray, np.ndarray]:
        """Stations near the current ones: positions within +-h, directions within +-dth of the current one and
        inside what is allowed there; the current vertices kept."""
        S, A = [s], [a]
        for si, ai in zip(s, a):
            ds = np.linspace(-h, h, 9)
            for x in self.per.wrap(si + ds):
                lo, hi = self.per.allowed(x, self.cone)
                cand = np.clip(ai + np.linspace(-dth, dth, 5), lo, hi)
                if hi - lo < 1e-12:
                    cand = np.array([lo])
                S.append(np.full(cand.size, x))
                A.append(cand)
            # the vertices within reach, with their fans
            for sv in self.per.start:
                if self.per.arc_distance(sv, si) <= h:
                    lo, hi = self.per.allowed(sv, self.cone)
                    cand = np.clip(ai + np.linspace(-dth, dth, 5), lo, hi)
                    S.append(np.full(cand.size, sv))
                    A.append(cand)
        return np.concatenate(S), np.concatenate(A)


def _random_start(per: Perimeter, n: int, spacing: float, cand_s, cand_a, rng):
    """A random feasible layout drawn from the candidate stations (positions spread with the spacing kept)."""
    free = per.length - n * spacing
    g = rng.dirichlet(np.ones(n)) * free + spacing
    s0 = per.wrap(rng.uniform(0, per.length) + np.concatenate(([0.0], np.cumsum(g)[:-1])))
    s = np.empty(n)
    a = np.empty(n)
    taken = np.zeros(cand_s.size, bool)
    for i, x in enumerate(rng.permutation(s0)):
        d = per.arc_distance(cand_s, x)
        ok = ~taken
        if i and spacing > 0:
            ok &= per.arc_distance(cand_s[:, None], s[None, :i]).min(axis=1) >= spacing - 1e-12
        if not ok.any():
            ok = ~taken
        dd = np.where(ok, d, np.inf)
        near = np.flatnonzero(dd <= dd.min() + 1e-12)
        j = int(rng.choice(near))
        s[i], a[i] = cand_s[j], cand_a[j]
        taken[cand_s == cand_s[j]] = True
    return s, a


def _spacing_ok(per: Perimeter, s: np.ndarray, spacing: float) -> bool:
    if spacing <= 0 or s.size < 2:
        return True
    d = per.arc_distance(s[:, None], s[None, :]) + np.eye(s.size) * per.length
    return bool(d.min() >= spacing - 1e-9)


def place(hull: Hull, u_max, *, cone_deg: float = 0.0, spacing: float | None = None, objective: str = "capability",
          demand=None, tolerate: int = 0, length: float | None = None, seed: int = 0, starts: int | None = None,
          initial=(), step: float | None = None, refine: int = 3, kicks: int | None = None,
          soften=(0.1,), progress=None) -> Placement:
    """Design a layout of len(u_max) tugs on `hull` (see the module docstring for the objectives).

    u_max (N,) or (n_tugs, N as a list): per-tug thrust limits (N); tug i of the result has u_max[i].
    cone_deg: the angle (deg) from an inward normal a tug may push at (at a vertex: from its normal cone).
    spacing: minimum distance along the hull between contacts (m), default `default_spacing`.
    demand: design wrenches (k, 3) for objective "demand" (see `design_wrenches`).
    tolerate: the objective is taken after the worst loss of up to this many tugs.
    initial: layouts (each a Layout, or (s, alpha) arrays) to start from as well (e.g. the current one); a start
    never gets worse, so the result is at least as good as every initial layout that respects the spacing.
    progress: optional callable(done, total) after each start.
    """
    u = np.asarray(u_max, dtype=float).reshape(-1)
    N = u.size
    if not (np.all(np.isfinite(u)) and np.all(u > 0)):
        raise PlacementError(f"u_max: every tug's limit must be a positive finite number, got {u.tolist()}")
    tolerate = int(tolerate)
    if tolerate < 0:
        raise PlacementError(f"tolerate: must be >= 0, got {tolerate}")
    if N < 4 + tolerate:
        raise PlacementError(f"{N} tugs cannot have force closure{' after losing %d' % tolerate if tolerate else ''}: "
                             f"a planar swarm needs at least {4 + tolerate} (4 + tolerate)")
    if objective not in ("capability", "demand"):
        raise PlacementError(f"objective: must be capability or demand, got {objective!r}")
    if not (math.isfinite(cone_deg) and 0.0 <= cone_deg < 90.0):
        raise PlacementError(f"cone: must be between 0 and 90 deg (exclusive), got {cone_deg!r}")
    per = Perimeter(hull)
    L = default_length(hull) if length is None else float(length)
    if not (math.isfinite(L) and L > 0):
        raise PlacementError(f"length: must be positive, got {length!r}")
    sp = default_spacing(hull, N) if spacing is None else float(spacing)
    if not (math.isfinite(sp) and sp >= 0):
        raise PlacementError(f"spacing: must be a non-negative number of metres, got {spacing!r}")
    if N * sp > per.length + 1e-12:
        raise PlacementError(f"spacing {sp:g} m does not fit: {N} tugs need {N * sp:.3g} m of hull, the perimeter "
                             f"is {per.length:.3g} m")
    W = None
    if objective == "demand":
        if demand is None or len(demand) == 0:
            raise PlacementError("objective demand: no design wrenches (plan demands or steady loads) given")
        W = _design(demand, L)
    cone = math.radians(cone_deg)
    h0 = step or per.length / max(96, 8 * N)
    h0 = min(h0, sp / 2) if sp > 0 else h0
    inits = []
    for lay in initial:
        if isinstance(lay, Layout):
            si, ai = per.project(lay.points), np.asarray(lay.alpha, float)
        else:
            si, ai = (np.asarray(x, float) for x in lay)
        if si.size == N:
            inits.append((per.wrap(si), ai))
    extra = [(x, y) for si, ai in inits for x, y in zip(si, ai)]
    cand_s, cand_a = per.stations(h0, cone, extra=extra)
    rng = np.random.default_rng(seed)
    n_starts = starts if starts is not None else max(6, min(12, 72 // N))
    kicks = 2 * n_starts if kicks is None else int(kicks)
    srch = _Search(per, u, L, tolerate, W, sp, cone)
    results = []
    total = n_starts + len(inits)
    taus = [c * float(np.mean(u)) for c in soften]

    def descend(s, a, cands: tuple[np.ndarray, np.ndarray], schedule):
        for tau in schedule:
            s, a, best = srch.ascend(s, a, *cands, rng=rng, tau=tau)
        s, a, best = srch.ascend(s, a, *cands, rng=rng)
        h, dth = h0, max(cone / 2, math.radians(5.0))
        for _ in range(refine):
            ls, la = srch.local_stations(s, a, h, dth)
            s, a, best = srch.ascend(s, a, ls, la, rng=rng)
            h, dth = h / 4, dth / 4
        return best, s, a

    for r in range(total):
        if r < len(inits):
            s, a = inits[r]  # a start that breaks the spacing only takes feasible moves from there
            results.append(descend(s, a, (cand_s, cand_a), []))
        else:
            s, a = _random_start(per, N, sp, cand_s, cand_a, rng)
            results.append(descend(s, a, (cand_s, cand_a), taus))
        if progress is not None:
            progress(r + 1, total + kicks)
    # Iterated local search: kick one or two tugs of the best layouts to random stations and descend again.
    results.sort(key=lambda x: (-x[0][0], -x[0][1]))
    for r in range(kicks):
        base = results[r % min(3, len(results))]
        s, a = base[1].copy(), base[2].copy()
        for i in rng.choice(N, size=min(N, 1 + r % 2), replace=False):
            ok = srch.feasible(s, i, cand_s)
            if ok.any():
                j = int(rng.choice(np.flatnonzero(ok)))
                s[i], a[i] = cand_s[j], cand_a[j]
        res = descend(s, a, (cand_s, cand_a), taus[-1:])
        results.append(res)
        results.sort(key=lambda x: (-x[0][0], -x[0][1]))
        if progress is not None:
            progress(total + r + 1, total + kicks)
    results = [x for x in results if _spacing_ok(per, x[1], sp)] or results
    results.sort(key=lambda x: (-x[0][0], -x[0][1]))
    (best, s, a) = results[0]
    # Keep the spacing honest: an initial layout that violates it is only a start.
    lay = Layout(per.point(s), a, u)
    B = lay.B
    if objective == "capability":
        value = inradius(B, u, L, tolerate)
    else:
        value = demand_factor(B, u, np.asarray(demand, float), L, tolerate)
    q = layout_quality(lay, L, None if W is None else np.asarray(demand, float), tolerate)
    optima = tuple((float(b[0]), si.copy(), ai.copy()) for b, si, ai in results)
    return Placement(lay, per.wrap(s), objective, float(value), tolerate, L, sp, float(cone_deg), q, int(seed),
                     total + kicks, srch.evals, optima)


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


def heat_map(hull: Hull, layout: Layout, available=None, *, u_add: float | None = None, tolerate: int = 0,
             length: float | None = None, cone_deg: float = 0.0, step: float | None = None) -> HeatMap:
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

    def smin(x, axis):
        m = x.min(axis=axis)
        return m - tau * np.log(np.exp(-(x - np.expand_dims(m, axis)) / tau).sum(axis=axis))

    return np.maximum(smin(ha, 0) - smin(hb, 0), 0.0)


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

    def apply(self, layout: Layout, arrived) -> Layout:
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


def _ordered_transit(per: Perimeter, s0: np.ndarray, s1: np.ndarray, u0: np.ndarray, u1: np.ndarray):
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


def plan_regrasp(hull: Hull, layout: Layout, available, *, t0: float = 0.0, speed: float = 0.5,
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
        ordered = _ordered_transit(per, s_now, s1, u, u)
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
