"""Batched simulation: many independent runs of `engine.sim.Simulation` stepped at once with numpy.

Every quantity of a run gets a trailing batch axis (one column per run): the vessel model (1)-(3) and its RK4
with zero-order hold, the sensor (latency, noise, quantization) and the velocity estimator, the trapezoid (24)
sampling, the adaptive controller (14) with the projected update law (15), tug faults and loss of closure, and
the thrust allocation (20)-(21). Arrays are component-major: a pose is (3, R), thrusts are (N, R) for R runs of
N tugs, so that every reduction over tugs runs along axis 0 in a fixed order. A run's numbers therefore do not
depend on which other runs share its batch (tested bit for bit) and the single-run engine is reproduced to
rounding (tested against `Simulation` to 1e-6 on the trajectory).

Allocation. `daqp`, `osqp` and `bvls` runs solve the Tikhonov problem every optimizing allocator of
`engine.allocation` solves (the minimum-effort bounded least-squares optimum):

    min ||B u - w||^2 + eps ||u||^2  s.t.  0 <= u <= h,   eps = tikhonov_eps(B),  h = u_max (0 for lost tugs)

by the exact dual Newton method of `engine.allocation.dual_newton`, vectorized: per iteration, classify the
tugs of every unfinished run from t = B^T mu, solve each run's 3 x 3 system (B_F B_F^T + eps I) mu = w - B_U h_U
in closed form (Cholesky), stop the runs whose classes are confirmed, and move the others by the exact line
search (sorted breakpoints along the batch). Warm-started from the previous tick's dual point, almost every
tick finishes in one iteration. (scipy's bvls returns *an* optimum, not the minimum-effort one, so bvls
scenarios agree on B u but may split thrust differently.) `commutation` runs are vectorized directly.

Metrics per run (`RUN_METRICS`, also computable from a single run's log with `metrics_from_log`, by the same
definitions): reached or not and time to goal (the first time from which the barge stays within the goal
tolerance until the end), success (reached, and tracking error within a bound), peak and RMS tracking error,
time with any tug saturated, effort, peak thrust and allocation residual, the minimum capability margin
(1 - |u_net| / capability in its direction, over the run, with the tugs then available) and loss of closure.

Pure numerics: no I/O, threads or clocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np

from .allocation.base import tikhonov_eps
from .allocation.bvls_alloc import bvls_solve
from .allocation.commutation import CommutationAllocator
from .allocation.dual_newton import solve_dual_newton
from .grasp import AttainableSet
from .scenario import Scenario
from .trajectory import Unreachable, plan_trajectory
from .vessel import wrap_angle

__all__ = ["BatchSimulation", "SuccessCriteria", "RUN_METRICS", "simulate_batch", "metrics_from_log",
           "allocate_batch", "empty_metrics", "BATCH_ALLOCATORS"]

TWO_PI = 2.0 * math.pi
_ROUNDING = 1e-14          # as engine.allocation.dual_newton
_UTIL_CAP = 100.0          # capability utilization is capped here, so the margin is >= -99 (not -inf)
_SAT = 1.0 - 1e-9          # thrust >= u_max * _SAT counts as saturated (as engine.sim)
_NOISE_BLOCK = 256         # sensor noise is drawn per run in blocks of this many ticks

#: The allocator names a batch understands, and the method each runs as.
BATCH_ALLOCATORS = {"daqp": "lsq", "osqp": "lsq", "bvls": "lsq", "commutation": "commutation"}

#: The metrics of one run, in table order (units in the names; angles in degrees).
RUN_METRICS = (
    "success", "reached", "time_to_goal_s", "final_position_error_m", "final_heading_error_deg",
    "peak_tracking_error_m", "rms_tracking_error_m", "peak_heading_tracking_error_deg",
    "saturation_time_s", "effort_ns", "peak_thrust_n", "peak_residual", "min_capability_margin",
    "closure_lost", "closure_lost_at_s", "plan_duration_s", "plan_slowed",
    "final_x_m", "final_y_m", "final_psi_deg", "final_drag_xu", "final_drag_yv", "final_drag_nr",
)


@dataclass(frozen=True)
class SuccessCriteria:
    """What counts as a successful run: the barge ends within the goal tolerance (and stays from
    `time_to_goal_s` on), and its position tracking error never exceeds `max_tracking_error_m`."""

    goal_tolerance_m: float = 1.0
    goal_tolerance_deg: float = 5.0
    max_tracking_error_m: float = math.inf

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or v <= 0:
                raise ValueError(f"success.{f.name}: must be a positive number, got {v!r}")
            object.__setattr__(self, f.name, float(v))


def empty_metrics() -> dict:
    """RUN_METRICS of a run that did not run: NaN, and False for the flags."""
    out = {k: math.nan for k in RUN_METRICS}
    out.update(success=False, reached=False, closure_lost=False, plan_slowed=False)
    return out


def _tsum(x: np.ndarray) -> np.ndarray:
    """Sum over axis 0 (the tugs) in a fixed order, so a run's sums do not depend on the batch's width."""
    acc = x[0].copy()
    for i in range(1, x.shape[0]):
        acc += x[i]
    return acc


def _wrap(a: np.ndarray) -> np.ndarray:
    """engine.vessel.wrap_angle, elementwise: to (-pi, pi]."""
    a = np.fmod(a + math.pi, TWO_PI)
    a = np.where(a <= 0.0, a + TWO_PI, a)
    return a - math.pi


# ------------------------------------------------------------------------------------------------------------
# facets of the attainable set, for the capability margin


_FACETS: dict = {}


def _facets(B: np.ndarray, u_max: np.ndarray, mask: np.ndarray):
    """(s (3,), normals (K, 3), offsets (K,), complement (3, c), closure) of AttainableSet(B, u_max, mask) in
    its scaled coordinates, duplicate normals merged: the data of AttainableSet._limit, for batching."""
    key = (B.tobytes(), u_max.tobytes(), mask.tobytes())
    hit = _FACETS.get(key)
    if hit is not None:
        return hit
    z = AttainableSet(B, u_max, mask=mask)
    n, h = np.asarray(z._nin), np.asarray(z._hin)
    if n.shape[0]:
        _, first = np.unique(np.round(n, 12), axis=0, return_index=True)
        first = np.sort(first)
        # Duplicates have the same support value up to rounding; keep the smallest (the tighter) one.
        keep = []
        for i in first:
            same = np.all(np.abs(n - n[i]) <= 1e-12, axis=1)
            keep.append((i, float(h[same].min())))
        n = n[[i for i, _ in keep]]
        h = np.array([v for _, v in keep])
    out = (np.asarray(z._s), n, h, np.asarray(z._comp), bool(z.closure))
    if len(_FACETS) > 4096:
        _FACETS.clear()
    _FACETS[key] = out
    return out


def _utilization_from_scale(s: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.minimum(np.where(np.isinf(s), 0.0, 1.0 / s), _UTIL_CAP)


# ------------------------------------------------------------------------------------------------------------
# one run's constants


class _Run:
    """Everything a run needs that does not change while it steps (plus its fault list)."""

    def __init__(self, sc: Scenario, allocator: str | None, dt: float, steps: int) -> None:
        self.sc = sc
        name = allocator or sc.allocator
        if name not in BATCH_ALLOCATORS:
            raise ValueError(f"allocator: the batch runs {', '.join(BATCH_ALLOCATORS)}, not {name!r}")
        self.allocator = name
        self.method = BATCH_ALLOCATORS[name]
        lay = sc.layout
        self.B = np.array(lay.B)
        self.u_max = np.array(lay.u_max, dtype=float)
        self.n = lay.n
        self.steps = steps
        self.commutation = None
        if self.method == "commutation":
            self.commutation = CommutationAllocator(self.B, self.u_max)  # raises AllocationError if impossible
        m = sc.mission
        z = AttainableSet(self.B, self.u_max)
        self.plan = None
        if m.mode == "track":
            self.plan = _plan(sc, z)
            axes = self.plan.trajectory.axes
            self.axes = [(ax.q0, ax.qf, ax.v, ax.a, ax.tb, ax.tf) for ax in axes]
        else:
            if sc.workspace is not None:
                xmin, xmax, ymin, ymax = sc.workspace
                g = m.goal
                if not (xmin <= g[0] <= xmax and ymin <= g[1] <= ymax):
                    raise Unreachable(f"goal ({g[0]:g}, {g[1]:g}) m is outside the workspace")
            self.axes = [(g, g, 0.0, 0.0, 0.0, 0.0) for g in m.goal]  # tf = 0: hold at the goal
        self.faults = sorted(((f.at_s, f.tug) for f in sc.faults), key=lambda x: x[0])
        self.eps = tikhonov_eps(self.B)
        s = sc.sensor
        self.delay = int(round(s.latency_s / dt))
        self.noisy = any(s.noise_std)


_PLANS: dict = {}


def _plan(sc: Scenario, z: AttainableSet):
    c, m = sc.controller, sc.mission
    key = (sc.layout.B.tobytes(), sc.layout.u_max.tobytes(), m.start, m.goal, m.max_velocity,
           m.max_acceleration, m.margin, c.mass, c.drag_max, sc.workspace)
    hit = _PLANS.get(key)
    if hit is not None:
        if isinstance(hit, Unreachable):
            raise hit
        return hit
    try:
        p = plan_trajectory(m.start, m.goal, m.max_velocity, m.max_acceleration, mass=c.mass, drag=c.drag_max,
                            attainable=z, t0=0.0, margin=m.margin, workspace=sc.workspace)
    except Unreachable as e:
        _PLANS[key] = e
        raise
    if len(_PLANS) > 1024:
        _PLANS.clear()
    _PLANS[key] = p
    return p


# ------------------------------------------------------------------------------------------------------------
# the batch


class BatchSimulation:
    """R runs of the same rate and tug count, stepped together. All scenarios must already be valid; a run
    whose goal is refused or whose allocator cannot be set up is kept out of the arrays and reported with
    status "refused" / "error" (see `results`).

    `record=True` keeps the whole time series of every run (for tests and replays; memory grows as R x ticks).
    """

    def __init__(self, scenarios, *, allocator: str | None = None, criteria: SuccessCriteria | None = None,
                 record: bool = False, max_iter: int = 50) -> None:
        scs = list(scenarios)
        if not scs:
            raise ValueError("BatchSimulation: no scenarios")
        rates = {float(s.rate_hz) for s in scs}
        if len(rates) != 1:
            raise ValueError(f"BatchSimulation: one rate per batch, got {sorted(rates)} (use simulate_batch)")
        ns = {s.layout.n for s in scs}
        if len(ns) != 1:
            raise ValueError(f"BatchSimulation: one tug count per batch, got {sorted(ns)} (use simulate_batch)")
        self.criteria = criteria or SuccessCriteria()
        self.rate_hz = rates.pop()
        self.dt = dt = 1.0 / self.rate_hz
        self.n_tugs = N = ns.pop()
        self.max_iter = int(max_iter)
        self.scenarios = scs
        self.status = ["ok"] * len(scs)
        self.errors = [""] * len(scs)
        runs, self.index = [], []  # index[j] = position in `scenarios` of batch column j
        for i, sc in enumerate(scs):
            steps = int(round(float(sc.mission.duration) * self.rate_hz))
            try:
                runs.append(_Run(sc, allocator, dt, steps))
                self.index.append(i)
            except Unreachable as e:
                self.status[i], self.errors[i] = "refused", f"goal refused: {e}"
            except ValueError as e:
                self.status[i], self.errors[i] = "error", f"{type(e).__name__}: {e}"
        self.runs = runs
        self.R = R = len(runs)
        self.k = 0
        self.steps = np.array([r.steps for r in runs], dtype=np.int64)
        self.max_steps = int(self.steps.max()) if R else 0
        self._uniform = R == 0 or bool(np.all(self.steps == self.steps[0]))
        if R == 0:
            return

        def col(f, n=3):
            return np.ascontiguousarray(np.array([f(r) for r in runs], dtype=float).reshape(R, n).T)

        # Plant.
        self.mass = col(lambda r: r.sc.vessel.mass)
        self.drag = col(lambda r: r.sc.vessel.drag)
        self.cur = col(lambda r: r.sc.vessel.current, 2)
        self.wind = col(lambda r: r.sc.vessel.wind)
        self._has_cur = bool(np.any(self.cur != 0.0))
        self._has_wind = bool(np.any(self.wind != 0.0))
        st = col(lambda r: r.sc.mission.start)
        self.X = np.vstack([st, np.zeros((3, R))])  # (6, R): x, y, psi (unwrapped), u, v, r
        # Controller.
        self.cmass = col(lambda r: r.sc.controller.mass)
        self.kp = np.array([r.sc.controller.kp for r in runs])
        self.kr = np.array([r.sc.controller.kr for r in runs])
        self.gamma = col(lambda r: r.sc.controller.gamma)
        self.th = col(lambda r: r.sc.controller.drag_initial)
        self.th_max = col(lambda r: r.sc.controller.drag_max)
        # Reference: per axis (3, R) arrays of the trapezoid's numbers.
        ax = np.array([r.axes for r in runs], dtype=float)  # (R, 3, 6)
        flat, inv = np.unique(ax.reshape(R, 18), axis=0, return_inverse=True)
        self._plan_of = None if flat.shape[0] == R else inv.reshape(-1)  # runs sharing a reference share it
        ax = flat.reshape(-1, 3, 6) if self._plan_of is not None else ax
        q0, qf, v, a, tb, tf = (np.ascontiguousarray(ax[:, :, j].T) for j in range(6))
        sg = np.where(qf >= q0, 1.0, -1.0)
        self._tr = dict(q0=q0, qf=qf, tf=tf, tb=tb, tftb=tf - tb, zero=tf == 0.0,
                        sga_half=sg * 0.5 * a, sga=sg * a, sgv=sg * v, vhalf_tb=0.5 * v * tb, v=v, sg=sg)
        self.goal = col(lambda r: r.sc.mission.goal)
        # Sensor and estimator.
        sens = [r.sc.sensor for r in runs]
        self.quant = np.array([s.quantization for s in sens])
        self._qdiv = np.where(self.quant > 0.0, self.quant, 1.0)
        self._any_quant = bool(np.any(self.quant > 0.0))
        self.noise_std = col(lambda r: r.sc.sensor.noise_std)
        self._noisy = np.array([r.noisy for r in runs])
        self._rng = {j: np.random.default_rng(runs[j].sc.sensor.seed) for j in np.flatnonzero(self._noisy)}
        self._noise = np.zeros((_NOISE_BLOCK, 3, R))
        self.delay = np.array([r.delay for r in runs], dtype=np.int64)
        self._L = int(self.delay.max()) + 1
        self._hist = np.zeros((self._L, 3, R)) if self._L > 1 else None
        self.est = np.array([s.velocity == "estimated" for s in sens])
        self._any_est = bool(self.est.any())
        self._est_a = np.array([dt / (s.filter_tau + dt) for s in sens])
        self._prev = np.zeros((3, R))
        self._vw = np.zeros((3, R))
        # Allocation: tugs-major (N, R).
        Bs = np.array([r.B for r in runs])  # (R, 3, N)
        self.B = [np.ascontiguousarray(Bs[:, j, :].T) for j in range(3)]
        self.absB = [np.abs(b) for b in self.B]
        self.u_max = np.ascontiguousarray(np.array([r.u_max for r in runs]).T)
        self.mask = np.ones((N, R), dtype=bool)
        self._usat = self.u_max * _SAT
        self._fcache = _FactorCache()
        self.h = self.u_max.copy()
        self.eps = np.array([r.eps for r in runs])
        self._tol_u = 1e-10 * self.h.max(axis=0)
        self.mu = np.zeros((3, R))
        self._t = np.zeros((N, R))
        self._lsq = np.array([r.method == "lsq" for r in runs])
        self._com = np.flatnonzero(~self._lsq)
        if self._com.size:
            self._P_inv = np.array([runs[j].commutation._P_inv for j in self._com])  # (C, 3, 3)
            self._rep = np.array([runs[j].commutation._rep for j in self._com]).T  # (3, C)
            self._partner = np.array([runs[j].commutation._partner for j in self._com]).T
        # Faults.
        self._fault_i = [0] * R
        self._next_fault = np.array([r.faults[0][0] if r.faults else math.inf for r in runs])
        self.closure = np.ones(R, dtype=bool)
        # Capability facets per run (padded).
        self._fs = np.ones((3, R))
        self._fq = np.zeros((3, 1, R))   # facet normals over their (positive) offsets, zero-padded
        self._fz = np.zeros((3, 0, R))   # facet normals with offset 0 (closure lost), zero-padded
        self._fc = np.zeros((3, 3, R))   # basis of the complement of a flat set's span, zero-padded
        self._any_comp = False
        for j in range(R):
            self._set_facets(j)
        # Metrics.
        z = np.zeros(R)
        self._m = dict(peak_track=z.copy(), sum_track2=z.copy(), peak_head=z.copy(), sat_ticks=z.copy(),
                       effort=np.zeros((N, R)), peak_thrust=np.zeros((N, R)), peak_resid=z.copy(), min_margin=np.full(R, math.inf),
                       closure_lost_at=np.full(R, math.nan), last_out=np.full(R, -1, dtype=np.int64))
        self.diverged = np.zeros(R, dtype=bool)
        self.final = np.zeros((3, R))
        self.final_th = np.zeros((3, R))
        self.record = bool(record)
        if record:
            K = self.max_steps + 1
            self.log = {k: np.zeros((K, 3, R)) for k in ("pose", "pose_desired", "velocity", "velocity_used",
                                                          "wrench_command", "wrench_allocated", "drag_estimate")}
            self.log["thrust"] = np.zeros((K, N, R))
            self.log["available"] = np.ones((K, N, R), dtype=bool)

    # Set-up helpers -----------------------------------------------------------------------------------------
    def _set_facets(self, j: int) -> None:
        r = self.runs[j]
        s, n, h, comp, closure = _facets(r.B, r.u_max, self.mask[:, j])
        self._fs[:, j] = s
        zero = h <= 1e-12 * max(float(h.max(initial=0.0)), 1e-300)
        q = (n[~zero] / h[~zero, None]).T
        z = n[zero].T
        for name, a in (("_fq", q), ("_fz", z)):
            arr = getattr(self, name)
            if a.shape[1] > arr.shape[1]:  # grow the padding
                arr = np.concatenate([arr, np.zeros((3, a.shape[1] - arr.shape[1], self.R))], axis=1)
                setattr(self, name, arr)
            arr[:, :, j] = 0.0
            arr[:, : a.shape[1], j] = a
        self._fc[:, :, j] = 0.0
        if comp.shape[1]:
            self._fc[:, : comp.shape[1], j] = comp
            self._any_comp = True
        self.closure[j] = closure

    def _apply_faults(self, t: float) -> None:
        for j in np.flatnonzero(self._next_fault <= t + 1e-12):
            r = self.runs[j]
            while self._fault_i[j] < len(r.faults) and r.faults[self._fault_i[j]][0] <= t + 1e-12:
                self.mask[r.faults[self._fault_i[j]][1], j] = False
                self._fault_i[j] += 1
            self._next_fault[j] = r.faults[self._fault_i[j]][0] if self._fault_i[j] < len(r.faults) else math.inf
            self.h[:, j] = np.where(self.mask[:, j], self.u_max[:, j], 0.0)
            self._tol_u[j] = 1e-10 * self.h[:, j].max()
            if self._fcache.dirty is not None:
                self._fcache.dirty[j] = True
            was = self.closure[j]
            self._set_facets(j)
            if was and not self.closure[j] and math.isnan(self._m["closure_lost_at"][j]):
                self._m["closure_lost_at"][j] = t

    # The step -----------------------------------------------------------------------------------------------
    def _reference(self, t: float):
        """(P_d, dP_d, ddP_d), each (3, R), at time t: Trapezoid.sample, elementwise (once per distinct plan)."""
        P, dP, ddP = self._reference_plans(t)
        if self._plan_of is not None:
            i = self._plan_of
            return P[:, i], dP[:, i], ddP[:, i]
        return P, dP, ddP

    def _reference_plans(self, t: float):
        T = self._tr
        if t <= 0.0:
            done = T["zero"]
            P = np.where(done, T["qf"], T["q0"])
            z = np.zeros_like(P)
            return P, z, z
        tt = T["tf"] - t
        acc = t < T["tb"]
        cru = t <= T["tftb"]
        P = np.where(acc, T["q0"] + T["sga_half"] * t * t,
                     np.where(cru, T["q0"] + T["sg"] * (T["v"] * t - T["vhalf_tb"]),
                              T["qf"] - T["sga_half"] * tt * tt))
        dP = np.where(acc, T["sga"] * t, np.where(cru, T["sgv"], T["sga"] * tt))
        ddP = np.where(acc, T["sga"], np.where(cru, 0.0, -T["sga"]))
        done = T["zero"] | (t >= T["tf"])
        if done.any():
            P = np.where(done, T["qf"], P)
            dP = np.where(done, 0.0, dP)
            ddP = np.where(done, 0.0, ddP)
        return P, dP, ddP

    def _measure(self, pose: np.ndarray) -> np.ndarray:
        k = self.k
        if self._hist is not None:
            L = self._L
            if k == 0:
                self._hist[:] = pose
            self._hist[k % L] = pose
            idx = np.maximum(k - self.delay, 0) % L
            m = self._hist[idx, :, np.arange(self.R)].T.copy()
        else:
            m = pose.copy()
        if self._rng:
            b = k % _NOISE_BLOCK
            if b == 0:
                for j, g in self._rng.items():
                    self._noise[:, :, j] = g.standard_normal((_NOISE_BLOCK, 3))
            m += self.noise_std * self._noise[b]
        if self._any_quant:
            q = self.quant
            m[:2] = np.where(q > 0.0, q * np.round(m[:2] / self._qdiv), m[:2])
        m[2] = _wrap(m[2])
        return m

    def _estimate(self, meas: np.ndarray) -> np.ndarray:
        if self.k > 0:
            raw = (meas - self._prev) / self.dt
            raw[2] = _wrap(meas[2] - self._prev[2]) / self.dt
            self._vw += self._est_a * (raw - self._vw)
        self._prev = meas.copy()
        c, s = np.cos(meas[2]), np.sin(meas[2])
        vx, vy, r = self._vw
        return np.array([c * vx + s * vy, -s * vx + c * vy, r])

    def _control(self, pose, nu, pd, dpd, ddpd) -> np.ndarray:
        """u_net of (14), (3, R); also adapts Th_hat by (15)."""
        x, y, psi = pose
        u, v, w = nu
        m0, m1, m2 = self.cmass
        kp, kr = self.kp, self.kr
        th = self.th
        c, s = np.cos(psi), np.sin(psi)
        ex, ey = x - pd[0], y - pd[1]
        ep0, ep1, ep2 = c * ex + s * ey, -s * ex + c * ey, _wrap(psi - pd[2])
        dxd, dyd, dpsid = dpd
        axd, ayd, apsid = ddpd
        vd0, vd1, vd2 = c * dxd + s * dyd, -s * dxd + c * dyd, dpsid
        ad0, ad1, ad2 = c * axd + s * ayd, -s * axd + c * ayd, apsid
        en0, en1, en2 = u - vd0, v - vd1, w - vd2
        r0, r1, r2 = en0 + kp * ep0, en1 + kp * ep1, en2 + kp * ep2
        a0, a1 = vd0 - kp * ep0, vd1 - kp * ep1
        f0 = u * th[0] + m0 * w * a1 + m0 * ad0 - kp * m0 * en0 - ep0 - kr * r0
        f1 = v * th[1] - m1 * w * a0 + m1 * ad1 - kp * m1 * en1 - ep1 - kr * r1
        f2 = w * th[2] + m2 * ad2 - kp * m2 * en2 - ep2 - kr * r2
        # (15), explicit Euler, clipped onto [0, Th_bar].
        g = self.gamma
        rr = (r0, r1, r2)
        nn = (u, v, w)
        for i in range(3):
            ti = th[i] - self.dt * g[i] * nn[i] * rr[i]
            th[i] = np.where(ti < 0.0, 0.0, np.where(ti > self.th_max[i], self.th_max[i], ti))
        return np.array([f0, f1, f2])

    def _deriv(self, X, tau):
        """Vessel._deriv per run. Zero current or wind terms are skipped only where they are zero for the whole
        batch (adding an exact 0 changes nothing)."""
        x, y, psi, u, v, r = X
        m0, m1, m2 = self.mass
        d0, d1, d2 = self.drag
        c, s = np.cos(psi), np.sin(psi)
        out = np.empty_like(X)
        out[0] = c * u - s * v
        out[1] = s * u + c * v
        out[2] = r
        if self._has_cur:
            cx, cy = self.cur
            ur = u - (c * cx + s * cy)
            vr = v - (-s * cx + c * cy)
        else:
            ur, vr = u, v
        if self._has_wind:
            wx, wy, wn = self.wind
            fx = tau[0] + c * wx + s * wy
            fy = tau[1] - s * wx + c * wy
            fn = tau[2] + wn
        else:
            fx, fy, fn = tau
        out[3] = (fx - d0 * ur) / m0
        out[4] = (fy - d1 * vr) / m1
        out[5] = (fn - d2 * r) / m2
        return out

    def _rk4(self, X, tau):
        dt = self.dt
        h = 0.5 * dt
        k1 = self._deriv(X, tau)
        k2 = self._deriv(X + h * k1, tau)
        k3 = self._deriv(X + h * k2, tau)
        k4 = self._deriv(X + dt * k3, tau)
        return X + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def step(self) -> None:
        """Advance every run one tick (as Simulation.step: faults, measure, control, adapt, allocate, RK4)."""
        k, dt = self.k, self.dt
        if k > self.max_steps:
            raise RuntimeError(f"the batch has ended ({self.max_steps} steps)")
        t = k * dt
        if np.any(self._next_fault <= t + 1e-12):
            self._apply_faults(t)
        X = self.X
        pose = np.array([X[0], X[1], _wrap(X[2])])
        nu = X[3:]
        meas = self._measure(pose)
        vel = nu
        if self._any_est:
            ve = self._estimate(meas)
            vel = np.where(self.est, ve, nu) if not self.est.all() else ve
        pd, dpd, ddpd = self._reference(t)
        w = self._control(meas, vel, pd, dpd, ddpd)
        u = self._allocate(w)
        wa = np.array([_tsum(self.B[j] * u) for j in range(3)])
        self._metrics(k, t, pose, pd, w, wa, u)
        if self.record:
            L = self.log
            L["pose"][k], L["pose_desired"][k], L["velocity"][k], L["velocity_used"][k] = pose, pd, nu, vel
            L["wrench_command"][k], L["wrench_allocated"][k], L["thrust"][k] = w, wa, u
            L["drag_estimate"][k], L["available"][k] = self.th, self.mask
        end = self.steps == k
        if end.any():
            self.final[:, end] = pose[:, end]
            self.final_th[:, end] = np.array(self.th)[:, end]
        if k < self.max_steps:
            Xn = self._rk4(X, wa)
            if not self._uniform:
                Xn = np.where(k < self.steps, Xn, X)
            bad = ~np.all(np.isfinite(Xn), axis=0)
            if bad.any():
                self._diverge(np.flatnonzero(bad & ~self.diverged), t, Xn)
            self.X = Xn
        self.k = k + 1

    def _diverge(self, js, t, Xn) -> None:
        for j in js:
            self.diverged[j] = True
            i = self.index[j]
            self.status[i], self.errors[i] = "error", f"the state became non-finite at t = {t:.3f} s"
        Xn[:, self.diverged] = 0.0

    # Allocation -------------------------------------------------------------------------------------------
    def _allocate(self, w: np.ndarray) -> np.ndarray:
        if self._com.size == 0:
            return self._lsq_solve(w)
        u = np.zeros((self.n_tugs, self.R))
        if self._lsq.any():
            u[:, self._lsq] = self._lsq_solve(w, np.flatnonzero(self._lsq))
        c = self._com
        wc = w[:, c]
        P = self._P_inv
        f = np.array([P[:, j, 0] * wc[0] + P[:, j, 1] * wc[1] + P[:, j, 2] * wc[2] for j in range(3)])
        cols = np.arange(c.size)
        uc = np.zeros((self.n_tugs, c.size))
        for j in range(3):
            uc[self._rep[j], cols] = np.maximum(f[j], 0.0)
            uc[self._partner[j], cols] = np.maximum(-f[j], 0.0)
        uc = np.minimum(uc, self.u_max[:, c])
        uc[~self.mask[:, c]] = 0.0
        u[:, c] = uc
        return u

    def _lsq_solve(self, w: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray:
        """The Tikhonov bounded least squares for the runs `cols` (all if None): thrusts (N, len(cols)).

        One Newton step for every run from its warm start (the previous tick's dual point); the few runs whose
        tug classes change continue on their own (line search, further steps), gathered into compact arrays.
        Each run iterates until its own classes are confirmed, so its result does not depend on the others."""
        if cols is None:
            h, eps, tol, mu0, t0, Bc, Ac, cache = self.h, self.eps, self._tol_u, self.mu, self._t, self.B, self.absB, \
                self._fcache
        else:
            h, eps, tol = self.h[:, cols], self.eps[cols], self._tol_u[cols]
            mu0, t0 = self.mu[:, cols], self._t[:, cols]
            Bc, Ac, cache = [b[:, cols] for b in self.B], [a[:, cols] for a in self.absB], None
            w = w[:, cols]
        u, mu, t, conv = _newton_step(Bc, Ac, h, eps, tol, t0, w, cache)
        if not conv.all():
            nc = np.flatnonzero(~conv)
            uu, mm, tt = _continue([b[:, nc] for b in Bc], [a[:, nc] for a in Ac], h[:, nc], eps[nc], tol[nc],
                                   w[:, nc], mu0[:, nc], t0[:, nc], mu[:, nc], self.max_iter)
            u[:, nc], mu[:, nc], t[:, nc] = uu, mm, tt
        self._store(cols, mu, t)
        return np.minimum(np.maximum(u, 0.0), h)

    def _store(self, cols, mu, t) -> None:
        if cols is None:
            self.mu, self._t = mu, t
        else:
            self.mu[:, cols], self._t[:, cols] = mu, t

    # Metrics ---------------------------------------------------------------------------------------------------
    def _metrics(self, k, t, pose, pd, w, wa, u) -> None:
        M = self._m
        live = None if self._uniform else (k <= self.steps)
        track = np.hypot(pose[0] - pd[0], pose[1] - pd[1])
        head = np.abs(_wrap(pose[2] - pd[2]))
        e = wa - w
        resid = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        sat = (u >= self._usat).any(axis=0)
        util = self._utilization(w)
        gp = np.hypot(pose[0] - self.goal[0], pose[1] - self.goal[1])
        gh = np.abs(_wrap(pose[2] - self.goal[2]))
        cr = self.criteria
        out = (gp > cr.goal_tolerance_m) | (gh > math.radians(cr.goal_tolerance_deg))
        if live is not None:
            z = ~live
            track, head, resid, util = (np.where(z, 0.0, a) for a in (track, head, resid, util))
            sat = sat & live
            out = out & live
            u = np.where(z, 0.0, u)
        np.maximum(M["peak_track"], track, out=M["peak_track"])
        M["sum_track2"] += track * track
        np.maximum(M["peak_head"], head, out=M["peak_head"])
        M["sat_ticks"] += sat
        M["effort"] += u  # (N, R): summed over tugs at the end
        np.maximum(M["peak_thrust"], u, out=M["peak_thrust"])  # (N, R), reduced at the end
        np.maximum(M["peak_resid"], resid, out=M["peak_resid"])
        np.minimum(M["min_margin"], 1.0 - util, out=M["min_margin"])
        M["last_out"] = np.where(out, k, M["last_out"])

    def _utilization(self, W: np.ndarray) -> np.ndarray:
        """|w| / capability along w, per run (AttainableSet.scale_limit inverted, capped)."""
        Ws = W * self._fs
        nrm = np.sqrt(Ws[0] * Ws[0] + Ws[1] * Ws[1] + Ws[2] * Ws[2])
        outside = None
        if self._any_comp:
            fc = self._fc  # (3, 3, R): complement basis (zero-padded columns)
            c = np.array([fc[0, i] * Ws[0] + fc[1, i] * Ws[1] + fc[2, i] * Ws[2] for i in range(3)])
            outside = np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) > 1e-9 * nrm
            Ws = Ws - np.array([fc[j, 0] * c[0] + fc[j, 1] * c[1] + fc[j, 2] * c[2] for j in range(3)])
        q = self._fq
        util = np.maximum((q[0] * Ws[0] + q[1] * Ws[1] + q[2] * Ws[2]).max(axis=0), 0.0)  # max_k n_k.w / h_k
        if self._fz.shape[1]:
            z = self._fz
            hit = ((z[0] * Ws[0] + z[1] * Ws[1] + z[2] * Ws[2]) > 1e-12 * nrm).any(axis=0)
            util = np.where(hit, _UTIL_CAP, util)
        if outside is not None:
            util = np.where(outside, _UTIL_CAP, util)
        return np.minimum(util, _UTIL_CAP)

    # Running and results ------------------------------------------------------------------------------------
    def run(self, on_block=None, block: int = 500) -> list[dict]:
        """Run every run to its end; on_block(k, max_steps) after each `block` ticks. Returns `results()`."""
        while self.R and self.k <= self.max_steps:
            self.step()
            if on_block is not None and (self.k % block == 0 or self.k > self.max_steps):
                on_block(self.k, self.max_steps + 1)
        return self.results()

    def results(self) -> list[dict]:
        """Per scenario (input order): {"status", "error", **metrics} (metrics NaN / False if not "ok")."""
        out = [dict(status=s, error=e, **empty_metrics()) for s, e in zip(self.status, self.errors)]
        if self.R == 0:
            return out
        if self.k <= self.max_steps:
            raise RuntimeError("results: the batch has not finished")
        M, cr, dt = self._m, self.criteria, self.dt
        n = self.steps + 1
        for j, r in enumerate(self.runs):
            i = self.index[j]
            if self.status[i] != "ok":
                continue
            last = int(M["last_out"][j])
            reached = last < r.steps
            fp = self.final[:, j]
            g = r.sc.mission.goal
            peak = float(M["peak_track"][j])
            out[i].update(
                success=bool(reached and peak <= cr.max_tracking_error_m),
                reached=bool(reached),
                time_to_goal_s=(last + 1) * dt if reached else math.nan,
                final_position_error_m=float(math.hypot(fp[0] - g[0], fp[1] - g[1])),
                final_heading_error_deg=float(abs(math.degrees(wrap_angle(fp[2] - g[2])))),
                peak_tracking_error_m=peak,
                rms_tracking_error_m=float(math.sqrt(M["sum_track2"][j] / n[j])),
                peak_heading_tracking_error_deg=float(math.degrees(M["peak_head"][j])),
                saturation_time_s=float(M["sat_ticks"][j] * dt),
                effort_ns=float(math.fsum(M["effort"][:, j]) * dt),
                peak_thrust_n=float(M["peak_thrust"][:, j].max()),
                peak_residual=float(M["peak_resid"][j]),
                min_capability_margin=float(M["min_margin"][j]),
                closure_lost=bool(not math.isnan(M["closure_lost_at"][j])),
                closure_lost_at_s=float(M["closure_lost_at"][j]),
                plan_duration_s=float(r.plan.duration) if r.plan is not None else 0.0,
                plan_slowed=bool(r.plan.slowed) if r.plan is not None else False,
                final_x_m=float(fp[0]), final_y_m=float(fp[1]), final_psi_deg=float(math.degrees(fp[2])),
                final_drag_xu=float(self.final_th[0, j]), final_drag_yv=float(self.final_th[1, j]),
                final_drag_nr=float(self.final_th[2, j]),
            )
        return out

    def run_log(self, i: int) -> dict[str, np.ndarray]:
        """The recorded time series of scenario i (record=True): arrays (ticks, 3) / (ticks, N), like SimLog."""
        if not self.record:
            raise RuntimeError("run_log: the batch was not recorded (record=True)")
        j = self.index.index(i)
        n = int(self.steps[j]) + 1
        out = {k: np.ascontiguousarray(v[:n, :, j]) for k, v in self.log.items()}
        out["t"] = np.arange(n) * self.dt
        return out


def _continue(B, A, h, eps, tol, w, mu, t, mu_new, max_iter):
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
        a = _line_search(Bs, w[:, act], hs, eps[act], MU[:, act], T[:, act], d)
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


def allocate_batch(B, W, u_max, mask=None, *, max_iter: int = 50) -> np.ndarray:
    """Solve many independent allocation problems (20)-(21) at once, each min ||B u - w||^2 s.t. 0 <= u <= u_max
    at its minimum-effort optimum (the Tikhonov selection of engine.allocation): B (3, N) shared or (R, 3, N) per
    problem, W (R, 3), u_max scalar, (N,) or (R, N), mask (N,) or (R, N) bool (False: lost). Returns U (R, N)."""
    W = np.atleast_2d(np.asarray(W, dtype=float))
    R = W.shape[0]
    Bs = np.asarray(B, dtype=float)
    Bs = np.broadcast_to(Bs, (R,) + Bs.shape[-2:]) if Bs.ndim == 2 else Bs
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
    u, mu, t, conv = _newton_step(Bc, Ac, h, eps, tol, t0, w)
    if not conv.all():
        nc = np.flatnonzero(~conv)
        u[:, nc] = _continue([b[:, nc] for b in Bc], [a[:, nc] for a in Ac], h[:, nc], eps[nc], tol[nc], w[:, nc],
                             mu0[:, nc], t0[:, nc], mu[:, nc], max_iter)[0]
    return np.minimum(np.maximum(u, 0.0), h).T


def _newton_step(B, A, h, eps, tol, t, w, cache=None):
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
    conv = np.all(gap <= tol + rounding, axis=0)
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


def _factor(B, h, eps, free, up) -> tuple[np.ndarray, np.ndarray]:
    """Per run, the Cholesky factor (6, R) of B_F B_F^T + eps I and B_U h_U (3, R): the part of the dual
    Newton system that depends only on the tugs' classes."""
    B0, B1, B2 = B
    f = free.astype(float)
    hu = np.where(up, h, 0.0)
    F0, F1, F2 = B0 * f, B1 * f, B2 * f
    g00 = _tsum(F0 * B0) + eps
    g10 = _tsum(F1 * B0)
    g20 = _tsum(F2 * B0)
    g11 = _tsum(F1 * B1) + eps
    g21 = _tsum(F2 * B1)
    g22 = _tsum(F2 * B2) + eps
    l00 = np.sqrt(g00)
    l10 = g10 / l00
    l20 = g20 / l00
    # The Schur complements are >= eps exactly; the floor only guards rounding.
    l11 = np.sqrt(np.maximum(g11 - l10 * l10, eps))
    l21 = (g21 - l20 * l10) / l11
    l22 = np.sqrt(np.maximum(g22 - l20 * l20 - l21 * l21, eps))
    return np.array([l00, l10, l20, l11, l21, l22]), np.array([_tsum(B0 * hu), _tsum(B1 * hu), _tsum(B2 * hu)])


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
        self.free = self.up = self.L = self.buh = None
        self.dirty: np.ndarray | None = None
        self.geo: dict | None = None
        self.geo_ok: np.ndarray | None = None

    def get(self, B, h, eps, free, up):
        if self.L is None:
            self.L, self.buh = _factor(B, h, eps, free, up)
            self.free, self.up = free, up
            self.dirty = np.zeros(free.shape[1], dtype=bool)
            self.geo_ok = np.zeros(free.shape[1], dtype=bool)
            return self.L, self.buh
        ch = (free != self.free).any(axis=0) | (up != self.up).any(axis=0) | self.dirty
        if ch.any():
            j = np.flatnonzero(ch)
            L, buh = _factor([b[:, j] for b in B], h[:, j], eps[j], free[:, j], up[:, j])
            self.L[:, j], self.buh[:, j] = L, buh
            self.free[:, j], self.up[:, j] = free[:, j], up[:, j]
            self.dirty[j] = False
            self.geo_ok[j] = False
        return self.L, self.buh

    def face(self, B, free, eps, cols):
        """_face_geometry for the runs `cols` (classes as of the last `get`)."""
        N, R = free.shape
        if self.geo is None:
            self.geo = {"kind": np.zeros(R, dtype=np.int8), "e1": np.zeros((3, R)), "e2": np.zeros((3, R)),
                        "a": np.zeros((N, R)), "c": np.zeros((N, R)), "g": np.zeros((4, R))}
        need = cols[~self.geo_ok[cols]]
        if need.size:
            g = _face_geometry([b[:, need] for b in B], free[:, need], eps[need])
            for k in _GEO:
                self.geo[k][..., need] = g[k]
            self.geo_ok[need] = True
        return {k: self.geo[k][..., cols] for k in _GEO}


@lru_cache(maxsize=64)
def _pair_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(n, 1)


def _face_geometry(B, free, eps) -> dict:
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
        g00 = _tsum(a * a) + eps[q]
        g01 = _tsum(a * c)
        g11 = _tsum(c * c) + eps[q]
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
        out["g"][0, q] = _tsum(a * a) + eps[q]
    return out


def _face_eval(geo, B, free, r, eps) -> np.ndarray:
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
    for j in np.flatnonzero(kind == 3):  # full rank: the SVD route of face_solution
        f = free[:, j].astype(float)
        BFj = np.vstack([B[0][:, j] * f, B[1][:, j] * f, B[2][:, j] * f])
        U, sig, Vt = np.linalg.svd(BFj, full_matrices=False)
        filt = np.where(sig > 1e-10 * sig[0], sig / (sig * sig + eps[j]), 0.0)
        v[:, j] = Vt.T @ (filt * (U.T @ r[:, j]))
    return v


def _line_search(B, w, h, eps, mu, t, d) -> np.ndarray:
    """dual_newton._line_search per run (columns): the exact minimizer in (0, 1] of phi(mu + a d)."""
    B0, B1, B2 = B
    dl = d[0] * B0 + d[1] * B1 + d[2] * B2
    ut = np.minimum(np.maximum(t, 0.0), h)
    F = np.array([_tsum(b * ut) for b in B]) + eps * mu - w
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


# ------------------------------------------------------------------------------------------------------------
# many scenarios of any rates and sizes


def simulate_batch(scenarios, *, allocator: str | None = None, criteria: SuccessCriteria | None = None,
                   on_block=None) -> list[dict]:
    """Run scenarios (any mix of rates and tug counts) in batches of equal rate and tug count; results in
    input order (see BatchSimulation.results). on_block(done_ticks, total_ticks) reports progress."""
    scs = list(scenarios)
    groups: dict = {}
    for i, sc in enumerate(scs):
        groups.setdefault((float(sc.rate_hz), sc.layout.n), []).append(i)
    out: list = [None] * len(scs)
    total = sum(max(int(round(scs[i].mission.duration * key[0])) for i in ix) + 1 for key, ix in groups.items())
    done = 0
    for key, ix in groups.items():
        b = BatchSimulation([scs[i] for i in ix], allocator=allocator, criteria=criteria)
        res = b.run(on_block=None if on_block is None else (lambda k, n, _d=done: on_block(_d + k, total)))
        done += b.max_steps + 1
        for i, r in zip(ix, res):
            out[i] = r
    return out


# ------------------------------------------------------------------------------------------------------------
# the same metrics from one run of engine.sim.Simulation


def metrics_from_log(sim, criteria: SuccessCriteria | None = None) -> dict:
    """RUN_METRICS of a finished `engine.sim.Simulation` (its log), by the batch's definitions."""
    cr = criteria or SuccessCriteria()
    L, sc, dt = sim.log, sim.scenario, sim.dt
    n = L.n
    pose, pd = L.pose[:n], L.pose_desired[:n]
    goal = np.array(sc.mission.goal)
    track = np.hypot(pose[:, 0] - pd[:, 0], pose[:, 1] - pd[:, 1])
    head = np.abs(_wrap(pose[:, 2] - pd[:, 2]))
    gp = np.hypot(pose[:, 0] - goal[0], pose[:, 1] - goal[1])
    gh = np.abs(_wrap(pose[:, 2] - goal[2]))
    out = (gp > cr.goal_tolerance_m) | (gh > math.radians(cr.goal_tolerance_deg))
    last = int(np.flatnonzero(out)[-1]) if out.any() else -1
    reached = last < n - 1
    u_max = sc.layout.u_max
    thrust = L.thrust[:n]
    resid = np.linalg.norm(L.wrench_allocated[:n] - L.wrench_command[:n], axis=1)
    util = np.zeros(n)
    lost_at = math.nan
    for m in np.unique(L.available[:n], axis=0):
        rows = np.all(L.available[:n] == m, axis=1)
        z = AttainableSet(sc.layout.B, u_max, mask=m)
        util[rows] = _utilization_from_scale(z.scale_limit(L.wrench_command[:n][rows]))
        if not z.closure:
            t0 = float(L.t[np.flatnonzero(rows)[0]])
            lost_at = t0 if math.isnan(lost_at) else min(lost_at, t0)
    fp = pose[-1]
    plan = sim.plan
    th = L.drag_estimate[n - 1]
    return dict(
        success=bool(reached and float(track.max()) <= cr.max_tracking_error_m),
        reached=bool(reached),
        time_to_goal_s=(last + 1) * dt if reached else math.nan,
        final_position_error_m=float(np.hypot(*(fp[:2] - goal[:2]))),
        final_heading_error_deg=float(abs(math.degrees(wrap_angle(fp[2] - goal[2])))),
        peak_tracking_error_m=float(track.max()),
        rms_tracking_error_m=float(np.sqrt(np.mean(track * track))),
        peak_heading_tracking_error_deg=float(np.degrees(head.max())),
        saturation_time_s=float(np.sum(np.any(thrust >= u_max * _SAT, axis=1)) * dt),
        effort_ns=float(np.sum(thrust) * dt),
        peak_thrust_n=float(thrust.max()),
        peak_residual=float(resid.max()),
        min_capability_margin=float(np.min(1.0 - util)),
        closure_lost=bool(not math.isnan(lost_at)),
        closure_lost_at_s=lost_at,
        plan_duration_s=float(plan.duration) if plan is not None else 0.0,
        plan_slowed=bool(plan.slowed) if plan is not None else False,
        final_x_m=float(fp[0]), final_y_m=float(fp[1]), final_psi_deg=float(math.degrees(fp[2])),
        final_drag_xu=float(th[0]), final_drag_yv=float(th[1]), final_drag_nr=float(th[2]),
    )
