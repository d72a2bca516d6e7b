"""General and large-N allocator: OSQP on a sparse formulation plus an exact O(N) finish."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .base import Allocator, BoolArray, FloatArray, tikhonov_eps
from .dual_newton import dual_point, solve_dual_newton

if TYPE_CHECKING:
    import osqp
# osqp and scipy.sparse are imported when an OsqpAllocator is made, not with the engine: a console, a campaign worker
# or a notebook that imports the allocators but uses another does not pay for them (about 0.2 s). Made, not at the
# first OSQP solve: that comes when the Newton method fails, in a control tick that must not wait for an import.


class OsqpAllocator(Allocator):
    """Problem (20)-(21), minimum-effort optimum, for any N.

    OSQP works on z = [u; s] with s = B u - w as a variable, so nothing N x N is ever
    formed: P = diag(eps, ..., eps, 1, 1, 1), A = [[B, -I3], [I_N, 0]],
    l = [w; 0], u = [w; u_max]. It is set up once per geometry; a call only updates
    l and u (a masked-out tug gets upper bound 0) and starts from the last solution. The
    set-up is deferred to the first call that needs OSQP (see below: almost none do).

    OSQP alone cannot deliver the minimum-effort selection: that choice lives in
    directions weighted by eps, which ADMM's termination test does not see. Measured
    with eps_abs = eps_rel = 1e-9 and polishing on a slowly varying demand: up to 25 %
    of u_max away from the minimum-effort u, at 0.25 ms (N = 6) to 56 ms (N = 1000)
    per call, though the objective itself was right to 1e-6.

    So each call first runs the exact Newton method on the problem's 3-variable dual
    (see dual_newton), warm-started from the last dual point: on a slowly varying
    demand it verifies optimality in one to three O(N) steps, and from a cold start
    in three to six. OSQP is the safety net: it runs only if 25 Newton steps do not
    suffice, and the Newton method then restarts from OSQP's active set; only if that
    also fails is OSQP's own (polished, clipped) answer returned. In 3000 random cold
    problems (N = 1 to 60, degenerate layouts included) and the benchmark sequences
    the net was never needed.
    """

    name = "osqp"
    NEWTON_MAX_ITER = 25
    OSQP_SETTINGS: ClassVar[dict] = dict(
        polishing=True,
        eps_abs=1e-7,  # the exact finish removes the remaining error; 1e-9 only slows ADMM
        eps_rel=1e-7,
        max_iter=20000,
        verbose=False,
        warm_starting=True,
    )

    def _setup(self) -> None:
        import osqp
        import scipy.sparse  # noqa: F401 (loaded here for _ensure_osqp: see the module's note)

        self._ok = {osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
                    osqp.SolverStatus.OSQP_MAX_ITER_REACHED}
        B = self._B
        n = B.shape[1]
        self._eps = tikhonov_eps(B)
        self._abs_B = np.abs(B)
        self._osqp = None  # set up on first need: the Newton method answers nearly every call
        self._u_last = np.zeros(n)  # last answer and its wrench: OSQP's warm start
        self._w_last = np.zeros(3)
        self._mu = np.zeros(3)  # last dual point, the Newton method's warm start

    def _ensure_osqp(self) -> osqp.OSQP:
        if self._osqp is not None:
            return self._osqp
        import osqp
        import scipy.sparse as sp

        B = self._B
        n = B.shape[1]
        P = sp.diags(np.concatenate([np.full(n, self._eps), np.ones(3)]), format="csc")
        A = sp.bmat(
            [[sp.csc_matrix(B), -sp.identity(3, format="csc")], [sp.identity(n, format="csc"), None]],
            format="csc",
        )
        self._l = np.zeros(n + 3)
        self._ub = np.concatenate([np.zeros(3), self._u_max])
        solver = osqp.OSQP()
        solver.setup(P, np.zeros(n + 3), A, self._l, self._ub, **self.OSQP_SETTINGS)
        self._osqp = solver
        return solver

    def _solve(self, w: FloatArray, mask: BoolArray | None) -> FloatArray:
        B, eps = self._B, self._eps
        h = self._u_max if mask is None else np.where(mask, self._u_max, 0.0)
        u, mu = solve_dual_newton(B, w, h, eps, self._mu, self.NEWTON_MAX_ITER, self._abs_B)
        if u is None:
            z = self._run_osqp(w, h)
            if z is not None:
                tol = 1e-6 * float(h.max(initial=0.0))
                up = z >= h - tol
                free = (z > tol) & ~up
                mu0 = dual_point(B, w, h, eps, free, up)
                u, mu = solve_dual_newton(B, w, h, eps, mu0, self.NEWTON_MAX_ITER, self._abs_B)
                if u is None:
                    u, mu = z, self._mu
            else:
                # OSQP failed too (not expected for this always-feasible QP): keep the last answer.
                u, mu = np.minimum(self._u_last, h), self._mu
        self._mu = mu
        self._u_last, self._w_last = u, w.copy()  # w may be the caller's array
        return u

    def _run_osqp(self, w: FloatArray, h: FloatArray) -> FloatArray | None:
        B = self._B
        n = B.shape[1]
        solver = self._ensure_osqp()
        self._l[:3] = w
        self._ub[:3] = w
        self._ub[3:] = h
        solver.update(l=self._l, u=self._ub)
        # OSQP's own iterate may be many calls old when the Newton path answered them.
        solver.warm_start(x=np.concatenate([self._u_last, B @ self._u_last - self._w_last]))
        res = solver.solve(raise_error=False)
        if res.info.status_val not in self._ok or not np.isfinite(res.x).all():
            return None
        return np.clip(res.x[:n], 0.0, h)
