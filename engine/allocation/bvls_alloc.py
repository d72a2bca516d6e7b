"""Reference allocator: scipy's bounded-variable least squares (Stark and Parker)."""

from __future__ import annotations

import numpy as np

from .base import Allocator, BoolArray, FloatArray


def bvls_solve(B: FloatArray, w: FloatArray, h: FloatArray, eps: float = 0.0) -> FloatArray:
    """Solve min ||B u - w||^2 + eps ||u||^2 s.t. 0 <= u <= h with scipy's bvls.

    eps = 0 is problem (20)-(21) as is; eps > 0 stacks sqrt(eps) I under B, which gives
    the Tikhonov (minimum-effort) solution exactly. Tugs with h_i = 0 are left out
    because lsq_linear wants strictly ordered bounds.
    """
    from scipy.optimize import lsq_linear  # here, not with the engine: scipy.optimize takes about 0.6 s to import

    u = np.zeros(B.shape[1])
    live = np.flatnonzero(h > 0.0)
    if live.size == 0:
        return u
    A = B[:, live]
    b = w
    if eps > 0.0:
        A = np.vstack([A, np.sqrt(eps) * np.eye(live.size)])
        b = np.concatenate([w, np.zeros(live.size)])
    u[live] = lsq_linear(A, b, bounds=(0.0, h[live]), method="bvls", tol=1e-12).x
    return u


class BvlsAllocator(Allocator):
    """Problem (20)-(21) by scipy.optimize.lsq_linear(method="bvls").

    The reference for the objective value. It returns *an* optimal u, not the
    minimum-effort one: when N > 3 the optimum is a face and bvls stops at whichever
    point of it its active set reaches. It has no warm start (about 100 us at N = 6).
    """

    name = "bvls"

    def _setup(self) -> None:
        # scipy.optimize is loaded when the allocator is made (a console's start, or a layout change), not in the
        # first control tick that solves.
        import scipy.optimize  # noqa: F401

    def _solve(self, w: FloatArray, mask: BoolArray | None) -> FloatArray:
        h = self._u_max if mask is None else np.where(mask, self._u_max, 0.0)
        return bvls_solve(self._B, w, h)
