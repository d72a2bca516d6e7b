"""Exact O(N) solution of the Tikhonov allocation problem through its 3-variable dual.

Problem: min 0.5 ||B u - w||^2 + 0.5 eps ||u||^2 s.t. 0 <= u <= h. Its optimality
conditions are, with mu = -(B u - w) / eps,

    u = clip(B^T mu, 0, h),    F(mu) = B clip(B^T mu, 0, h) + eps mu - w = 0,

and F is the gradient of a strongly convex, piecewise quadratic function phi of
three variables. Newton's method on phi, with an exact line search along each step,
converges in finitely many steps. Each step costs O(N): classify the tugs
(free / at 0 / at h) from t = B^T mu, then solve one 3 x 3 system
(B_F B_F^T + eps I) mu = w - B_U h_U. The step is final when the tugs' classes at the
new point match the ones it was computed from, which is exactly optimality.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from ..ops import fixed_order_sum
from .base import FloatArray, tikhonov_eps
from .bvls_alloc import bvls_solve

__all__ = ["BatchedDualNewton", "allocate_batch", "dual_point", "face_solution", "solve_dual_newton"]

_ROUNDING = 1e-14  # relative rounding allowance in t = B^T mu (mu grows like 1/eps when saturated)


def dual_point(B: FloatArray, w: FloatArray, h: FloatArray, eps: float, free: np.ndarray, up: np.ndarray) -> FloatArray:
    """Return mu solving the optimality conditions with the tugs' classes held fixed."""
    G = (B * free) @ B.T
    G.flat[::4] += eps
    return np.linalg.solve(G, w - B @ (h * up))


def face_solution(BF: FloatArray, r: FloatArray, eps: float) -> FloatArray:
    """argmin ||BF v - r||^2 + eps ||v||^2 by the SVD of BF, free of the 1/eps growth of mu.

    Singular values below 1e-10 of the largest are rounding of an exactly rank-deficient
    BF and are dropped (their Tikhonov filter sigma / (sigma^2 + eps) would amplify it).
    """
    U, sig, Vt = np.linalg.svd(BF, full_matrices=False)
    filt = np.where(sig > 1e-10 * sig[0], sig / (sig * sig + eps), 0.0)
    return Vt.T @ (filt * (U.T @ r))


def _line_search(B: FloatArray, w: FloatArray, h: FloatArray, eps: float, mu: FloatArray, t: FloatArray, d: FloatArray) -> float:
    """Exact minimizer in (0, 1] of phi(mu + a d): the root of a monotone piecewise-linear phi'."""
    dl = d @ B
    g0 = float(d @ (B @ np.clip(t, 0.0, h) + eps * mu - w))
    if g0 >= 0.0:  # not a descent direction only through rounding: take the Newton step
        return 1.0
    nz = dl != 0.0
    dz, tz, hz = dl[nz], t[nz], h[nz]
    a0, a1 = -tz / dz, (hz - tz) / dz
    # Tug i contributes slope dl_i^2 to phi' while 0 < t_i + a dl_i < h_i.
    lo = np.clip(np.where(dz > 0.0, a0, a1), 0.0, 1.0)
    hi = np.clip(np.where(dz > 0.0, a1, a0), 0.0, 1.0)
    keep = lo < hi
    s2 = dz[keep] ** 2
    ev = np.concatenate([lo[keep], hi[keep]])
    dv = np.concatenate([s2, -s2])
    order = np.argsort(ev, kind="stable")
    pts = np.concatenate([[0.0], ev[order], [1.0]])
    slopes = eps * float(d @ d) + np.concatenate([[0.0], np.cumsum(dv[order])])
    vals = g0 + np.concatenate([[0.0], np.cumsum(slopes * np.diff(pts))])
    j = int(np.argmax(vals >= 0.0))
    if vals[j] < 0.0:  # still descending at a = 1
        return 1.0
    s = slopes[j - 1]
    return float(pts[j - 1] - vals[j - 1] / s) if s > 0.0 else float(pts[j])


def solve_dual_newton(
    B: FloatArray,
    w: FloatArray,
    h: FloatArray,
    eps: float,
    mu0: FloatArray,
    max_iter: int,
    abs_B: FloatArray | None = None,
) -> tuple[FloatArray | None, FloatArray]:
    """Return (u, mu) at the optimum, or (None, last mu) if max_iter steps do not suffice.

    mu0 is the warm start (the previous call's mu, or zeros); abs_B = |B| may be
    passed in to save recomputing it.
    """
    if not h.any():
        return np.zeros(B.shape[1]), np.zeros(3)
    if abs_B is None:
        abs_B = np.abs(B)
    tol_u = 1e-10 * float(h.max())
    mu = mu0
    t = mu @ B
    for _ in range(max_iter):
        up = t >= h
        free = (t > 0.0) & ~up
        mu_new = dual_point(B, w, h, eps, free, up)
        t_new = mu_new @ B
        u = np.clip(t_new, 0.0, h)
        # u minus the point the classes assumed: zero exactly when F(mu_new) = 0, up
        # to the rounding of each t_i (|b_i|^T |mu| bounds it per tug).
        gap = np.abs(u - np.where(free, t_new, h * up))
        rounding = _ROUNDING * (np.abs(mu_new) @ abs_B)
        if (gap <= tol_u + rounding).all():
            if free.any() and rounding[free].max() > tol_u:
                # Saturated: mu ~ residual / eps is huge and t_F = B_F^T mu lost digits
                # to cancellation; the free tugs' values are recomputed from B_F itself.
                u[free] = np.clip(face_solution(B[:, free], w - B @ (h * up), eps), 0.0, h[free])
            return u, mu_new
        d = mu_new - mu
        a = _line_search(B, w, h, eps, mu, t, d)
        if a <= 1e-14:
            break
        mu = mu + a * d
        t = mu @ B
    return None, mu


# ------------------------------------------------------------------------------------------------------------
# The same method over a batch axis: many independent problems, one per column (engine.batch, allocate_batch).
#
# Arrays are component-major: B is three (N, R) arrays (the rows of each problem's B, one column per problem),
# h (N, R), w and mu (3, R). Per iteration: classify the tugs of every unfinished problem from t = B^T mu, solve
# each problem's 3 x 3 system (B_F B_F^T + eps I) mu = w - B_U h_U in closed form (Cholesky), stop the problems
# whose classes are confirmed (the same test as solve_dual_newton, with the same rounding allowance), and move
# the others by the exact line search (_line_search_columns: _line_search with sorted breakpoints along the
# batch). Sums over tugs run along axis 0 in a fixed order (ops.fixed_order_sum), so a problem's result does not
# depend on which others share its batch. The saturated-face correction is face_solution's, by the closed form of the
# plane or line the free columns span (_face_geometry / _face_eval), face_solution itself when they span R^3.


class BatchedDualNewton:
    """The held state of R allocation problems solved tick after tick (engine.batch): geometry B (3, N, R),
    limits h (N, R) (0 for lost tugs), Tikhonov eps (R,), and each problem's warm start (its last dual point).

    `solve(w)` returns the thrusts (N, R) of the minimum-effort bounded least-squares optimum of every problem,
    or of the problems `cols` only; each problem iterates until its own classes are confirmed."""

    def __init__(self, B: ArrayLike, h: ArrayLike, eps: ArrayLike, max_iter: int = 50) -> None:
        B = np.asarray(B, dtype=float)  # (3, N, R)
        self.B = [np.ascontiguousarray(B[j]) for j in range(3)]
        self.absB = [np.abs(b) for b in self.B]
        self.h = np.array(h, dtype=float)
        self.eps = np.asarray(eps, dtype=float)
        N, R = self.h.shape
        self.tol = 1e-10 * self.h.max(axis=0)
        self.mu = np.zeros((3, R))
        self.t = np.zeros((N, R))
        self.max_iter = int(max_iter)
        self._cache = _FactorCache()

    def set_limits(self, j: int, h: ArrayLike) -> None:
        """Problem j's thrust limits become h (N,) (a tug lost: 0)."""
        self.h[:, j] = h
        self.tol[j] = 1e-10 * self.h[:, j].max()
        if self._cache.dirty is not None:
            self._cache.dirty[j] = True

    def solve(self, w: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray:
        """Thrusts (N, len(cols)) for wrenches w (3, R) (all problems when cols is None)."""
        if cols is None:
            h, eps, tol, mu0, t0, Bc, Ac, cache = self.h, self.eps, self.tol, self.mu, self.t, self.B, self.absB, \
                self._cache
        else:
            h, eps, tol = self.h[:, cols], self.eps[cols], self.tol[cols]
            mu0, t0 = self.mu[:, cols], self.t[:, cols]
            Bc, Ac, cache = [b[:, cols] for b in self.B], [a[:, cols] for a in self.absB], None
            w = w[:, cols]
        u, mu, t, conv = _newton_step(Bc, Ac, h, eps, tol, t0, w, cache)
        if not conv.all():
            nc = np.flatnonzero(~conv)
            uu, mm, tt = _continue([b[:, nc] for b in Bc], [a[:, nc] for a in Ac], h[:, nc], eps[nc], tol[nc],
                                   w[:, nc], mu0[:, nc], t0[:, nc], mu[:, nc], self.max_iter)
            u[:, nc], mu[:, nc], t[:, nc] = uu, mm, tt
        if cols is None:
            self.mu, self.t = mu, t
        else:
            self.mu[:, cols], self.t[:, cols] = mu, t
        return np.minimum(np.maximum(u, 0.0), h)


def _continue(B: Sequence[np.ndarray], A: Sequence[np.ndarray], h: np.ndarray, eps: np.ndarray, tol: np.ndarray,
              w: np.ndarray, mu: np.ndarray, t: np.ndarray, mu_new: np.ndarray,
              max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The runs whose first step did not confirm their classes: exact line search, then further
    Newton steps, on compact arrays; a run that does not converge falls back to the single-run method."""
    n = h.shape[1]
    U = np.zeros_like(h)
    MU, T = mu.copy(), t.copy()
    act = np.arange(n)  # positions (in the compact arrays) still iterating
    fallback: list[int] = []
    for _ in range(max_iter):
        d = mu_new - MU[:, act]
        Bs, hs = [b[:, act] for b in B], h[:, act]
        a = _line_search_columns(Bs, w[:, act], hs, eps[act], MU[:, act], T[:, act], d)
        stuck = a <= 1e-14
        if stuck.any():
            fallback.extend(act[stuck].tolist())
        act, a, d = act[~stuck], a[~stuck], d[:, ~stuck]
        if act.size == 0:
            break
        m = MU[:, act] + a * d
        MU[:, act] = m
        T[:, act] = m[0] * B[0][:, act] + m[1] * B[1][:, act] + m[2] * B[2][:, act]
        uu, mn, tn, conv = _newton_step([b[:, act] for b in B], [x[:, act] for x in A], h[:, act], eps[act],
                                        tol[act], T[:, act], w[:, act])
        done = act[conv]
        U[:, done], MU[:, done], T[:, done] = uu[:, conv], mn[:, conv], tn[:, conv]
        act, mu_new = act[~conv], mn[:, ~conv]
        if act.size == 0:
            break
    else:
        fallback.extend(act.tolist())
    for j in fallback:  # rare: the single-run method with more steps, then bvls
        Bj = np.vstack([B[0][:, j], B[1][:, j], B[2][:, j]])
        wj = w[:, j]
        if not np.all(np.isfinite(wj)):
            U[:, j], MU[:, j], T[:, j] = 0.0, 0.0, 0.0
            continue
        uj, mj = solve_dual_newton(Bj, wj, h[:, j], float(eps[j]), np.nan_to_num(MU[:, j]), 500)
        if uj is None:
            uj, mj = bvls_solve(Bj, wj, h[:, j], float(eps[j])), np.zeros(3)
        U[:, j], MU[:, j], T[:, j] = uj, mj, mj @ Bj
    return U, MU, T


def allocate_batch(B: ArrayLike, W: ArrayLike, u_max: ArrayLike, mask: ArrayLike | None = None, *,
                   max_iter: int = 50) -> np.ndarray:
    """Solve many independent allocation problems (20)-(21) at once, each min ||B u - w||^2 s.t. 0 <= u <= u_max
    at its minimum-effort optimum (the Tikhonov selection of engine.allocation): B (3, N) shared or (R, 3, N) per
    problem, W (R, 3), u_max scalar, (N,) or (R, N), mask (N,) or (R, N) bool (False: lost). Returns U (R, N)."""
    W = np.atleast_2d(np.asarray(W, dtype=float))
    R = W.shape[0]
    Bs = np.asarray(B, dtype=float)
    Bs = np.broadcast_to(Bs, (R, *Bs.shape[-2:])) if Bs.ndim == 2 else Bs
    N = Bs.shape[2]
    Bc = [np.ascontiguousarray(Bs[:, j, :].T) for j in range(3)]
    Ac = [np.abs(b) for b in Bc]
    h = np.ascontiguousarray(np.broadcast_to(np.asarray(u_max, dtype=float), (R, N)).T).copy()
    if mask is not None:
        h[~np.ascontiguousarray(np.broadcast_to(np.asarray(mask, dtype=bool), (R, N)).T)] = 0.0
    eps = np.array([tikhonov_eps(Bs[r]) for r in range(R)])
    tol = 1e-10 * h.max(axis=0)
    w = np.ascontiguousarray(W.T)
    t0 = np.zeros((N, R))
    mu0 = np.zeros((3, R))
    u, mu, _t, conv = _newton_step(Bc, Ac, h, eps, tol, t0, w)
    if not conv.all():
        nc = np.flatnonzero(~conv)
        u[:, nc] = _continue([b[:, nc] for b in Bc], [a[:, nc] for a in Ac], h[:, nc], eps[nc], tol[nc], w[:, nc],
                             mu0[:, nc], t0[:, nc], mu[:, nc], max_iter)[0]
    return np.minimum(np.maximum(u, 0.0), h).T


def _newton_step(B: Sequence[np.ndarray], A: Sequence[np.ndarray], h: np.ndarray, eps: np.ndarray, tol: np.ndarray,
                 t: np.ndarray, w: np.ndarray,
                 cache: _FactorCache | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of the dual Newton method per run (columns) from t = B^T mu: (u, mu_new, t_new, converged).

    Converged runs' u already has the saturated-face correction of dual_newton.face_solution."""
    up = t >= h
    free = (t > 0.0) & ~up
    if cache is None:
        L, buh = _factor(B, h, eps, free, up)
    else:
        L, buh = cache.get(B, h, eps, free, up)
    r = w - buh
    mu_new = _chol_solve(L, r)
    t_new = mu_new[0] * B[0] + mu_new[1] * B[1] + mu_new[2] * B[2]
    u = np.minimum(np.maximum(t_new, 0.0), h)
    gap = np.abs(u - np.where(free, t_new, np.where(up, h, 0.0)))
    amu = np.abs(mu_new)
    rounding = _ROUNDING * (amu[0] * A[0] + amu[1] * A[1] + amu[2] * A[2])
    conv = (gap <= tol + rounding).all(axis=0)
    big = rounding.max(axis=0) > tol
    if big.any():
        # Saturated: mu ~ residual / eps lost digits in t_F; the free tugs' thrusts come from B_F itself.
        rf = np.where(free, rounding, -np.inf).max(axis=0)
        fix = np.flatnonzero(conv & big & (rf > tol))
        if fix.size:
            if cache is None:
                geo = _face_geometry([b[:, fix] for b in B], free[:, fix], eps[fix])
            else:
                geo = cache.face(B, free, eps, fix)
            v = _face_eval(geo, [b[:, fix] for b in B], free[:, fix], r[:, fix], eps[fix])
            v = np.minimum(np.maximum(v, 0.0), h[:, fix])
            uf = u[:, fix]
            fr = free[:, fix]
            uf[fr] = v[fr]
            u[:, fix] = uf
    return u, mu_new, t_new, conv


def _factor(B: Sequence[np.ndarray], h: np.ndarray, eps: np.ndarray, free: np.ndarray,
            up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per run, the Cholesky factor (6, R) of B_F B_F^T + eps I and B_U h_U (3, R): the part of the dual
    Newton system that depends only on the tugs' classes."""
    B0, B1, B2 = B
    f = free.astype(float)
    hu = np.where(up, h, 0.0)
    F0, F1, F2 = B0 * f, B1 * f, B2 * f
    # The nine sums over the tugs in one fixed-order sum: the same terms in the same order as nine separate ones.
    g = fixed_order_sum(np.stack([F0 * B0, F1 * B0, F2 * B0, F1 * B1, F2 * B1, F2 * B2, B0 * hu, B1 * hu, B2 * hu],
                                 axis=1))
    g00 = g[0] + eps
    g10 = g[1]
    g20 = g[2]
    g11 = g[3] + eps
    g21 = g[4]
    g22 = g[5] + eps
    l00 = np.sqrt(g00)
    l10 = g10 / l00
    l20 = g20 / l00
    # The Schur complements are >= eps exactly; the floor only guards rounding.
    l11 = np.sqrt(np.maximum(g11 - l10 * l10, eps))
    l21 = (g21 - l20 * l10) / l11
    l22 = np.sqrt(np.maximum(g22 - l20 * l20 - l21 * l21, eps))
    return np.array([l00, l10, l20, l11, l21, l22]), g[6:]


def _chol_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    l00, l10, l20, l11, l21, l22 = L
    y0 = b[0] / l00
    y1 = (b[1] - l10 * y0) / l11
    y2 = (b[2] - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return np.array([x0, x1, x2])


_GEO = ("kind", "e1", "e2", "a", "c", "g")


class _FactorCache:
    """_factor's (and _face_geometry's) results per run, kept while the run's tug classes and limits stay the
    same: classes rarely change from one tick to the next, and the cached numbers are exactly the ones a fresh
    computation would give, so caching changes no result."""

    def __init__(self) -> None:
        self.free: np.ndarray | None = None
        self.up: np.ndarray | None = None
        self.L: np.ndarray | None = None
        self.buh: np.ndarray | None = None
        self.dirty: np.ndarray | None = None
        self.geo: dict | None = None
        self.geo_ok: np.ndarray | None = None

    def get(self, B: Sequence[np.ndarray], h: np.ndarray, eps: np.ndarray, free: np.ndarray,
            up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cL, cbuh, cfree, cup, dirty, geo_ok = self.L, self.buh, self.free, self.up, self.dirty, self.geo_ok
        if cL is None or cbuh is None or cfree is None or cup is None or dirty is None or geo_ok is None:
            # first call (all of them are set together)
            self.L, self.buh = _factor(B, h, eps, free, up)
            self.free, self.up = free, up
            self.dirty = np.zeros(free.shape[1], dtype=bool)
            self.geo_ok = np.zeros(free.shape[1], dtype=bool)
            return self.L, self.buh
        ch = (free != cfree).any(axis=0) | (up != cup).any(axis=0) | dirty
        if ch.any():
            j = np.flatnonzero(ch)
            L, buh = _factor([b[:, j] for b in B], h[:, j], eps[j], free[:, j], up[:, j])
            cL[:, j], cbuh[:, j] = L, buh
            cfree[:, j], cup[:, j] = free[:, j], up[:, j]
            dirty[j] = False
            geo_ok[j] = False
        return cL, cbuh

    def face(self, B: Sequence[np.ndarray], free: np.ndarray, eps: np.ndarray,
             cols: np.ndarray) -> dict[str, np.ndarray]:
        """_face_geometry for the runs `cols` (classes as of the last `get`)."""
        N, R = free.shape
        geo_ok = self.geo_ok
        assert geo_ok is not None, "_FactorCache.face before get"
        if self.geo is None:
            self.geo = {"kind": np.zeros(R, dtype=np.int8), "e1": np.zeros((3, R)), "e2": np.zeros((3, R)),
                        "a": np.zeros((N, R)), "c": np.zeros((N, R)), "g": np.zeros((4, R))}
        need = cols[~geo_ok[cols]]
        if need.size:
            g = _face_geometry([b[:, need] for b in B], free[:, need], eps[need])
            for k in _GEO:
                self.geo[k][..., need] = g[k]
            geo_ok[need] = True
        return {k: self.geo[k][..., cols] for k in _GEO}


@lru_cache(maxsize=64)
def _pair_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(n, 1)


def _face_geometry(B: Sequence[np.ndarray], free: np.ndarray, eps: np.ndarray) -> dict:
    """The span of each run's free columns B_F, for dual_newton.face_solution without the dual point.

    A run needs the face solution only when saturated, and then its free columns span a plane or a line (a
    full-rank B_F would leave no residual, hence no large dual point). kind 2: a plane, with an orthonormal
    basis e1, e2 (e1 along the first column of the best-conditioned pair, e2 = n x e1 with n the pair's unit
    cross product), the columns' coordinates a, c in it, and the 2 x 2 Tikhonov Gram matrix g = (g00, g01, g11,
    det); kind 1: a line along e1 (the longest free column), a its coordinates, g0 = sum a^2 + eps; kind 3: full
    rank (rare: solved by SVD in _face_eval); kind 0: no free column."""
    N, C = free.shape
    f = free.astype(float)
    Bf = [b * f for b in B]
    cn2 = Bf[0] * Bf[0] + Bf[1] * Bf[1] + Bf[2] * Bf[2]  # (N, C)
    ar = np.arange(C)
    big = np.argmax(cn2, axis=0)
    cmax2 = cn2[big, ar]
    i, k = _pair_index(N)
    cx = [Bf[1][i] * Bf[2][k] - Bf[2][i] * Bf[1][k], Bf[2][i] * Bf[0][k] - Bf[0][i] * Bf[2][k],
          Bf[0][i] * Bf[1][k] - Bf[1][i] * Bf[0][k]]  # (P, C) each
    cc = np.sqrt(cx[0] * cx[0] + cx[1] * cx[1] + cx[2] * cx[2])
    best = np.argmax(cc, axis=0)
    cbest = cc[best, ar]
    plane = cbest > 1e-10 * cmax2
    out: dict[str, np.ndarray]
    out = {"kind": np.where(plane, 2, np.where(cmax2 > 0.0, 1, 0)).astype(np.int8), "e1": np.zeros((3, C)),
           "e2": np.zeros((3, C)), "a": np.zeros((N, C)), "c": np.zeros((N, C)), "g": np.zeros((4, C))}
    q = np.flatnonzero(plane)
    if q.size:
        nb = best[q]
        nrm = [cx[j][nb, q] / cbest[q] for j in range(3)]
        off = np.abs(Bf[0][:, q] * nrm[0] + Bf[1][:, q] * nrm[1] + Bf[2][:, q] * nrm[2])
        full = (off > 1e-9 * np.sqrt(cn2[:, q])).any(axis=0)  # some free column off the plane
        bi = i[nb]
        l1 = np.sqrt(cn2[bi, q])
        e1 = [Bf[j][bi, q] / l1 for j in range(3)]
        e2 = [nrm[1] * e1[2] - nrm[2] * e1[1], nrm[2] * e1[0] - nrm[0] * e1[2], nrm[0] * e1[1] - nrm[1] * e1[0]]
        a = Bf[0][:, q] * e1[0] + Bf[1][:, q] * e1[1] + Bf[2][:, q] * e1[2]
        c = Bf[0][:, q] * e2[0] + Bf[1][:, q] * e2[1] + Bf[2][:, q] * e2[2]
        g00 = fixed_order_sum(a * a) + eps[q]
        g01 = fixed_order_sum(a * c)
        g11 = fixed_order_sum(c * c) + eps[q]
        out["e1"][:, q], out["e2"][:, q], out["a"][:, q], out["c"][:, q] = e1, e2, a, c
        out["g"][:, q] = [g00, g01, g11, g00 * g11 - g01 * g01]
        out["kind"][q[full]] = 3
    q = np.flatnonzero(out["kind"] == 1)
    if q.size:
        bb = big[q]
        l1 = np.sqrt(cmax2[q])
        e1 = [Bf[j][bb, q] / l1 for j in range(3)]
        a = Bf[0][:, q] * e1[0] + Bf[1][:, q] * e1[1] + Bf[2][:, q] * e1[2]
        out["e1"][:, q], out["a"][:, q] = e1, a
        out["g"][0, q] = fixed_order_sum(a * a) + eps[q]
    return out


def _face_eval(geo: dict[str, np.ndarray], B: Sequence[np.ndarray], free: np.ndarray, r: np.ndarray,
               eps: np.ndarray) -> np.ndarray:
    """The free tugs' thrusts argmin ||B_F v - r||^2 + eps ||v||^2 per run (N, C), from _face_geometry."""
    kind, e1, e2, a, c, g = (geo[k] for k in _GEO)
    v = np.zeros(a.shape)
    q = np.flatnonzero(kind == 2)
    if q.size:
        ra = r[0][q] * e1[0][q] + r[1][q] * e1[1][q] + r[2][q] * e1[2][q]
        rc = r[0][q] * e2[0][q] + r[1][q] * e2[1][q] + r[2][q] * e2[2][q]
        g00, g01, g11, det = g[0][q], g[1][q], g[2][q], g[3][q]
        y0 = (g11 * ra - g01 * rc) / det
        y1 = (g00 * rc - g01 * ra) / det
        v[:, q] = a[:, q] * y0 + c[:, q] * y1
    q = np.flatnonzero(kind == 1)
    if q.size:
        rd = r[0][q] * e1[0][q] + r[1][q] * e1[1][q] + r[2][q] * e1[2][q]
        v[:, q] = a[:, q] * (rd / g[0][q])
    for j in np.flatnonzero(kind == 3):  # full rank (rare): face_solution itself
        f = free[:, j].astype(float)
        BFj = np.vstack([B[0][:, j] * f, B[1][:, j] * f, B[2][:, j] * f])
        v[:, j] = face_solution(BFj, r[:, j], float(eps[j]))
    return v


def _line_search_columns(B: Sequence[np.ndarray], w: np.ndarray, h: np.ndarray, eps: np.ndarray, mu: np.ndarray,
                         t: np.ndarray, d: np.ndarray) -> np.ndarray:
    """dual_newton._line_search per run (columns): the exact minimizer in (0, 1] of phi(mu + a d)."""
    B0, B1, B2 = B
    dl = d[0] * B0 + d[1] * B1 + d[2] * B2
    ut = np.minimum(np.maximum(t, 0.0), h)
    F = fixed_order_sum(np.stack([B0 * ut, B1 * ut, B2 * ut], axis=1)) + eps * mu - w
    g0 = d[0] * F[0] + d[1] * F[1] + d[2] * F[2]
    nz = dl != 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        a0 = np.where(nz, -t / np.where(nz, dl, 1.0), 0.0)
        a1 = np.where(nz, (h - t) / np.where(nz, dl, 1.0), 0.0)
    pos = dl > 0.0
    lo = np.clip(np.where(pos, a0, a1), 0.0, 1.0)
    hi = np.clip(np.where(pos, a1, a0), 0.0, 1.0)
    keep = nz & (lo < hi)
    s2 = np.where(keep, dl * dl, 0.0)
    ev = np.concatenate([np.where(keep, lo, 1.0), np.where(keep, hi, 1.0)])
    dv = np.concatenate([s2, -s2])
    order = np.argsort(ev, axis=0, kind="stable")
    ev = np.take_along_axis(ev, order, axis=0)
    dv = np.take_along_axis(dv, order, axis=0)
    C = d.shape[1]
    pts = np.vstack([np.zeros((1, C)), ev, np.ones((1, C))])
    slopes = eps * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) + np.vstack([np.zeros((1, C)), np.cumsum(dv, axis=0)])
    vals = g0 + np.vstack([np.zeros((1, C)), np.cumsum(slopes * np.diff(pts, axis=0), axis=0)])
    nonneg = vals >= 0.0
    j = np.argmax(nonneg, axis=0)
    cols = np.arange(C)
    jm = np.maximum(j - 1, 0)
    s = slopes[jm, cols]
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(s > 0.0, pts[jm, cols] - vals[jm, cols] / np.where(s > 0.0, s, 1.0), pts[j, cols])
    a = np.where(nonneg.any(axis=0) & (j > 0), a, 1.0)
    return np.where(g0 >= 0.0, 1.0, a)
