"""Small-N allocator: DAQP's dual active-set QP solver, warm-started per mask."""

from __future__ import annotations

import daqp
import numpy as np

from .base import Allocator, BoolArray, FloatArray, tikhonov_eps
from .bvls_alloc import bvls_solve

_EQUALITY = 5  # daqp sense flag: the row holds with equality


class _DaqpQP:
    """One DAQP workspace for the Tikhonov problem on a fixed set of columns.

    The residual is a variable: z = [u; s], min eps ||u||^2 + ||s||^2 s.t. B u - s = w,
    0 <= u <= h. Its Hessian is diagonal. The textbook form H = B^T B + eps I has
    condition number ~1/eps, and measured it lost up to 3e-5 of u_max in the
    minimum-effort selection; this form is exact to the Tikhonov bias and as fast or
    faster (warm: 3.5 us at N = 6, 8 us at N = 64, against 3.5 and 14 us).
    """

    def __init__(self, B: FloatArray, h: FloatArray, eps: float) -> None:
        n = B.shape[1]
        self.n = n
        self.B = B
        self.h = h
        self.eps = eps
        self.H = np.diag(np.concatenate([np.full(n, eps), np.ones(3)]))
        self.f = np.zeros(n + 3)
        self.A = np.ascontiguousarray(np.hstack([B, -np.eye(3)]))
        # n simple bounds on u, then the 3 equality rows; s is unbounded.
        self.bu = np.concatenate([h, np.zeros(3)])
        self.bl = np.zeros(n + 3)
        self.sense = np.concatenate([np.zeros(n), np.full(3, _EQUALITY)]).astype(np.int32)
        self.model: daqp.Model | None = None

    def _build(self) -> daqp.Model | None:
        """Set up a new workspace (also kept in self.model); None if DAQP refuses the problem."""
        model = daqp.Model()
        # Automatic proximal regularization would pick some other optimum; H is definite.
        # primal_tol is absolute: the bound violation that clipping later turns into
        # objective error.
        model.settings = {"eps_prox": 0.0, "primal_tol": 1e-12 * max(1.0, float(self.h.max(initial=0.0)))}
        ok = model.setup(self.H, self.f, self.A, self.bu, self.bl, self.sense)[0] >= 0
        self.model = model if ok else None
        return self.model

    def solve(self, w: FloatArray) -> FloatArray:
        """Return u (n,) for wrench w; falls back to (regularized) bvls if DAQP fails."""
        self.bu[-3:] = w
        self.bl[-3:] = w
        model = self.model
        if model is None:
            model = self._build()
        elif model.update(bupper=self.bu, blower=self.bl) < 0:
            model = None
        if model is not None:
            x, _, exitflag, _ = model.solve()
            if exitflag >= 1:
                return x[: self.n]
        # A failed workspace may hold a bad active set: rebuild it on the next call.
        self.model = None
        return bvls_solve(self.B, w, self.h, self.eps)


class DaqpAllocator(Allocator):
    """Problem (20)-(21), minimum-effort optimum, by DAQP (dual active set).

    For small N (dense (N+3)-sized workspace). Each geometry gets one workspace, set
    up once; each call only updates the wrench bounds and re-solves, starting from
    the previous active set. A mask selects a sub-problem on the available columns,
    built on first use and cached by mask (each keeps its own warm start). If DAQP
    reports failure the call falls back to bvls with the same Tikhonov term.
    """

    name = "daqp"
    MASK_CACHE_SIZE = 16

    def _setup(self) -> None:
        self._eps = tikhonov_eps(self._B)
        self._full = _DaqpQP(self._B, self._u_max, self._eps)
        self._full._build()
        self._masked: dict[bytes, tuple[np.ndarray, _DaqpQP | None]] = {}

    def _solve(self, w: FloatArray, mask: BoolArray | None) -> FloatArray:
        if mask is None:
            return self._full.solve(w)
        key = mask.tobytes()
        entry = self._masked.get(key)
        if entry is None:
            idx = np.flatnonzero(mask)
            qp = _DaqpQP(self._B[:, idx], self._u_max[idx], self._eps) if idx.size else None
            if len(self._masked) >= self.MASK_CACHE_SIZE:
                self._masked.pop(next(iter(self._masked)))  # oldest first
            entry = self._masked[key] = (idx, qp)
        idx, qp = entry
        u = np.zeros(self._B.shape[1])
        if qp is not None:
            u[idx] = qp.solve(w)
        return u
