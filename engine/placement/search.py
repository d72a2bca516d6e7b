"""`place`: the global search over the perimeter (random feasible starts, coordinate ascent of one tug to its
best station among all, then finer grids). Deterministic for a seed."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..hull import Hull, Layout
from .perimeter import _PAR, _REL, Perimeter, PlacementError, default_length, default_spacing
from .quality import (
    LayoutQuality,
    _columns,
    _design,
    _omega,
    _pair_normals,
    _topk,
    _values,
    demand_factor,
    inradius,
    layout_quality,
)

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

    def __init__(self, per: Perimeter, u: np.ndarray, L: float, k: int, W: np.ndarray | None, spacing: float,
                 cone: float) -> None:
        self.per, self.u, self.L, self.k, self.W = per, u, L, k, W
        self.spacing, self.cone = spacing, cone
        self.evals = 0

    def cols(self, s: ArrayLike, a: ArrayLike) -> np.ndarray:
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

    def ascend(self, s: np.ndarray, a: np.ndarray, cand_s: np.ndarray, cand_a: np.ndarray, max_sweeps: int = 40,
               rng: np.random.Generator | None = None,
               tau: float = 0.0) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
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


def _random_start(per: Perimeter, n: int, spacing: float, cand_s: np.ndarray, cand_a: np.ndarray,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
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


def check_swarm_size(n: int, tolerate: int = 0) -> int:
    """`tolerate` as an int, or PlacementError if `n` tugs cannot keep force closure after losing that many (the
    count alone, before any search: `place` checks it first)."""
    tolerate = int(tolerate)
    if tolerate < 0:
        raise PlacementError(f"tolerate: must be >= 0, got {tolerate}")
    if 4 + tolerate > n:
        raise PlacementError(f"{n} tugs cannot have force closure{f' after losing {tolerate}' if tolerate else ''}: "
                             f"a planar swarm needs at least {4 + tolerate} (4 + tolerate)")
    return tolerate


def place(hull: Hull, u_max: ArrayLike, *, cone_deg: float = 0.0, spacing: float | None = None,
          objective: str = "capability", demand: np.ndarray | Sequence[Sequence[float]] | None = None,
          tolerate: int = 0, length: float | None = None, seed: int = 0, starts: int | None = None,
          initial: Iterable[Layout | tuple[ArrayLike, ArrayLike]] = (), step: float | None = None, refine: int = 3,
          kicks: int | None = None, soften: Iterable[float] = (0.1,),
          progress: Callable[[int, int], object] | None = None) -> Placement:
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
    tolerate = check_swarm_size(N, tolerate)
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

    def descend(s: np.ndarray, a: np.ndarray, cands: tuple[np.ndarray, np.ndarray],
                schedule: Iterable[float]) -> tuple[tuple[float, float], np.ndarray, np.ndarray]:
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
    (_best, s, a) = results[0]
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
