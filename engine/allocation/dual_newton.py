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

import numpy as np

from .base import FloatArray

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
