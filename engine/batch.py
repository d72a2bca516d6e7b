"""Batched simulation: many independent runs of `engine.sim.Simulation` stepped at once with numpy.

Every quantity of a run gets a trailing batch axis (one column per run), and every law is the engine's own, called
in its array form (`engine.ops.ARRAY`): the vessel model (1)-(3) and its RK4 (`engine.vessel.rk4_step`), the
sensor and the velocity estimator (`engine.estimation.measurement_law`, `velocity_filter_law`), the trapezoid
(24) (`engine.trajectory.sample_trapezoids`), the adaptive controller (14) with the projected update law (15)
(`engine.controller.control_law`, `adaptation_law`), the workspace check (`engine.trajectory.check_workspace`),
the capability margin (`engine.grasp.AttainableStack`) and the thrust allocation (20)-(21). This module only
holds the runs' state and steps it; it uses public engine names only. Arrays are component-major: a pose is
(3, R), thrusts are (N, R) for R runs of N tugs, so that every reduction over tugs runs along axis 0 in a fixed
order. A run's numbers therefore do not depend on which other runs share its batch (tested bit for bit) and the
single-run engine is reproduced to rounding (tested against `Simulation` to 1e-6 on the trajectory).

Allocation. `daqp`, `osqp` and `bvls` runs solve the Tikhonov problem every optimizing allocator of
`engine.allocation` solves (the minimum-effort bounded least-squares optimum):

    min ||B u - w||^2 + eps ||u||^2  s.t.  0 <= u <= h,   eps = tikhonov_eps(B),  h = u_max (0 for lost tugs)

by the exact dual Newton method of `engine.allocation.dual_newton` in its batched form (`BatchedDualNewton`):
warm-started from the previous tick's dual point, almost every tick finishes in one iteration. (scipy's bvls
returns *an* optimum, not the minimum-effort one, so bvls scenarios agree on B u but may split thrust
differently.) `commutation` runs use `CommutationAllocator`'s pairs and `commutation_thrusts`.

Metrics per run (`RUN_METRICS`): `engine.metrics`, the one definition shared with `simulate`, `report`,
`reallocate` and campaigns; `metrics_from_log` gives the same figures from a single run's log.

Pure numerics: no I/O, threads or clocks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike

from .allocation import CommutationAllocator, commutation_thrusts
from .allocation.base import tikhonov_eps
from .allocation.dual_newton import BatchedDualNewton, allocate_batch
from .controller import adaptation_law, bias_law, control_law
from .estimation import measurement_law, velocity_filter_law
from .grasp import AttainableSet, AttainableStack, Facets
from .metrics import RUN_METRICS, MetricsAccumulator, SuccessCriteria, empty_metrics
from .ops import ARRAY, fixed_order_sum, wrap_angles
from .scenario import Scenario
from .trajectory import Plan, Unreachable, check_workspace, plan_trajectory, sample_trapezoids
from .vessel import rk4_step
from .zones import check_trajectory

if TYPE_CHECKING:
    from .sim import Simulation
    from .trajectory import Trapezoid

__all__ = [
    "BATCH_ALLOCATORS",
    "RUN_METRICS",
    "BatchSimulation",
    "SuccessCriteria",
    "allocate_batch",
    "empty_metrics",
    "metrics_from_log",
    "simulate_batch",
]

_NOISE_BLOCK = 256         # sensor noise is drawn per run in blocks of this many ticks
_REF_BLOCK = 256           # the reference is sampled for this many ticks at once

#: The allocator names a batch understands, and the method each runs as.
BATCH_ALLOCATORS = {"daqp": "lsq", "osqp": "lsq", "bvls": "lsq", "commutation": "commutation"}


# ------------------------------------------------------------------------------------------------------------
# the attainable sets' facets and the plans, cached across batches (campaigns repeat layouts and goals)


_FACETS: dict = {}


def _facets(B: np.ndarray, u_max: np.ndarray, mask: np.ndarray) -> Facets:
    key = (B.tobytes(), u_max.tobytes(), mask.tobytes())
    hit = _FACETS.get(key)
    if hit is None:
        hit = AttainableSet(B, u_max, mask=mask).facets()
        if len(_FACETS) > 4096:
            _FACETS.clear()
        _FACETS[key] = hit
    return hit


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
        self.plan = None
        if m.mode == "track":
            self.plan = _plan(sc, lambda: AttainableSet(self.B, self.u_max))
            axes = cast("tuple[Trapezoid, Trapezoid, Trapezoid]", self.plan.trajectory.axes)  # planned: not a hold
            self.axes = [(ax.q0, ax.qf, ax.v, ax.a, ax.tb, ax.tf) for ax in axes]
        else:
            check_workspace(m.goal, sc.workspace)
            self.axes = [(g, g, 0.0, 0.0, 0.0, 0.0) for g in m.goal]  # tf = 0: hold at the goal
        self.faults = sorted(((f.at_s, f.tug) for f in sc.faults), key=lambda x: x[0])
        self.eps = tikhonov_eps(self.B)
        s = sc.sensor
        self.delay = int(round(s.latency_s / dt))
        self.noisy = any(s.noise_std)


_PLANS: dict = {}


def _plan(sc: Scenario, attainable: Callable[[], AttainableSet]) -> Plan:
    c, m = sc.controller, sc.mission
    key = (sc.layout.B.tobytes(), sc.layout.u_max.tobytes(), m.start, m.goal, m.max_velocity,
           m.max_acceleration, m.margin, m.sync, c.mass, c.drag_max, sc.workspace, sc.chart,
           sc.hull.vertices.tobytes())
    hit = _PLANS.get(key)
    if hit is not None:
        if isinstance(hit, Unreachable):
            raise hit
        return hit
    try:
        p = plan_trajectory(m.start, m.goal, m.max_velocity, m.max_acceleration, mass=c.mass, drag=c.drag_max,
                            attainable=attainable(), t0=0.0, margin=m.margin, workspace=sc.workspace, sync=m.sync)
        check_trajectory(sc.chart, sc.hull.vertices, p.trajectory, bent=not m.sync)   # as Autopilot.plan does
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

    def __init__(self, scenarios: Iterable[Scenario], *, allocator: str | None = None,
                 criteria: SuccessCriteria | None = None, record: bool = False, max_iter: int = 50) -> None:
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
        self._ends = set(self.steps.tolist())   # the ticks where some run ends
        if R == 0:
            return

        def col(f: Callable[[_Run], ArrayLike], n: int = 3) -> np.ndarray:
            return np.ascontiguousarray(np.array([f(r) for r in runs], dtype=float).reshape(R, n).T)

        # Plant: the parameter tuple of engine.vessel.vessel_rates, one entry per run (zero current or wind terms
        # are skipped only where they are zero for the whole batch).
        mass = col(lambda r: r.sc.vessel.mass)
        drag = col(lambda r: r.sc.vessel.drag)
        cur = col(lambda r: r.sc.vessel.current, 2)
        wind = col(lambda r: r.sc.vessel.wind)
        self._vk = (*mass, *drag, *cur, *wind, bool(np.any(cur != 0.0)), bool(np.any(wind != 0.0)))
        st = col(lambda r: r.sc.mission.start)
        self.X = np.vstack([st, np.zeros((3, R))])  # (6, R): x, y, psi (unwrapped), u, v, r
        # Controller.
        self.cmass = tuple(col(lambda r: r.sc.controller.mass))
        self.kp = np.array([r.sc.controller.kp for r in runs])
        self.kr = np.array([r.sc.controller.kr for r in runs])
        self.gamma = tuple(col(lambda r: r.sc.controller.gamma))
        self.th = tuple(col(lambda r: r.sc.controller.drag_initial))
        self.th_max = tuple(col(lambda r: r.sc.controller.drag_max))
        # The load estimate (15b): runs with gamma_bias = 0 keep b_hat = 0 and add nothing (as the single run).
        self.gamma_b = tuple(col(lambda r: r.sc.controller.gamma_bias))
        self.b_max = tuple(col(lambda r: r.sc.bias_max))
        self._bias_on = np.array([any(r.sc.controller.gamma_bias) for r in runs])
        self._any_bias = bool(self._bias_on.any())
        self.b = (np.zeros(R), np.zeros(R), np.zeros(R))
        # Reference: per axis (3, P) arrays of the trapezoids' numbers (runs sharing a reference share it).
        ax = np.array([r.axes for r in runs], dtype=float)  # (R, 3, 6)
        flat, inv = np.unique(ax.reshape(R, 18), axis=0, return_inverse=True)
        self._plan_of = None if flat.shape[0] == R else inv.reshape(-1)
        ax = flat.reshape(-1, 3, 6) if self._plan_of is not None else ax
        self._tr = tuple(np.ascontiguousarray(ax[:, :, j].T) for j in range(6))  # q0, qf, v, a, tb, tf
        self._ref_k0 = -_REF_BLOCK  # the first tick of the block sampled in self._ref (none yet)
        self._ref: tuple[np.ndarray, ...] = ()
        self.goal = col(lambda r: r.sc.mission.goal)
        # Sensor and estimator.
        sens = [r.sc.sensor for r in runs]
        self.quant = np.array([s.quantization for s in sens])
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
        self._prev: np.ndarray | None = None
        self._vw = (np.zeros(R), np.zeros(R), np.zeros(R))
        # Allocation: tugs-major (N, R).
        Bs = np.array([r.B for r in runs])  # (R, 3, N)
        self.B = [np.ascontiguousarray(Bs[:, j, :].T) for j in range(3)]
        B3 = np.array(self.B)  # (3, N, R)
        self._BN = np.ascontiguousarray(B3.transpose(1, 0, 2))  # (N, 3, R): B u sums over axis 0
        self.u_max = np.ascontiguousarray(np.array([r.u_max for r in runs]).T)
        self.mask = np.ones((N, R), dtype=bool)
        self.h = self.u_max.copy()
        self._lsq = np.array([r.method == "lsq" for r in runs])
        self._lsq_cols = np.flatnonzero(self._lsq)
        self._com = np.flatnonzero(~self._lsq)
        self._alloc = BatchedDualNewton(B3, self.h, np.array([r.eps for r in runs]), self.max_iter)
        if self._com.size:
            coms = []
            for i in self._com.tolist():
                c = runs[i].commutation
                assert c is not None  # set for every run whose method is "commutation", which _com lists
                coms.append(c)
            self._P_inv = np.array([c.pair_inverse for c in coms])  # (C, 3, 3)
            self._pos = np.array([c.positive for c in coms]).T  # (3, C)
            self._neg = np.array([c.negative for c in coms]).T
        # Faults.
        self._fault_i = [0] * R
        self._next_fault = np.array([r.faults[0][0] if r.faults else math.inf for r in runs])
        self._first_fault = float(self._next_fault.min())   # one float compare per tick until then
        # Capability of the tugs available, per run.
        self._sets = AttainableStack(R)
        for j in range(R):
            self._sets.set(j, _facets(runs[j].B, runs[j].u_max, self.mask[:, j]))
        self.closure = self._sets.closure
        self._closure_lost_at = np.full(R, math.nan)
        # Metrics.
        self._acc = MetricsAccumulator(N, R, self.u_max, self.goal, self.criteria)
        self.diverged = np.zeros(R, dtype=bool)
        self.final = np.zeros((3, R))
        self.final_th = np.zeros((3, R))
        self.final_b = np.zeros((3, R))
        self.record = bool(record)
        if record:
            K = self.max_steps + 1
            self.log = {k: np.zeros((K, 3, R)) for k in ("pose", "pose_desired", "velocity", "velocity_used",
                                                          "wrench_command", "wrench_allocated", "drag_estimate",
                                                          "load_estimate")}
            self.log["thrust"] = np.zeros((K, N, R))
            self.log["available"] = np.ones((K, N, R), dtype=bool)

    # Faults -------------------------------------------------------------------------------------------------
    def _apply_faults(self, t: float) -> None:
        for j in np.flatnonzero(self._next_fault <= t + 1e-12).tolist():
            r = self.runs[j]
            while self._fault_i[j] < len(r.faults) and r.faults[self._fault_i[j]][0] <= t + 1e-12:
                self.mask[r.faults[self._fault_i[j]][1], j] = False
                self._fault_i[j] += 1
            self._next_fault[j] = r.faults[self._fault_i[j]][0] if self._fault_i[j] < len(r.faults) else math.inf
            self._first_fault = float(self._next_fault.min())
            self.h[:, j] = np.where(self.mask[:, j], self.u_max[:, j], 0.0)
            self._alloc.set_limits(j, self.h[:, j])
            was = self.closure[j]
            self._sets.set(j, _facets(r.B, r.u_max, self.mask[:, j]))
            if was and not self.closure[j] and math.isnan(self._closure_lost_at[j]):
                self._closure_lost_at[j] = t

    # The step -----------------------------------------------------------------------------------------------
    def _reference(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(P_d, dP_d, ddP_d), each (3, R), at tick k (t = k dt): the trapezoids (24) sampled once per distinct
        plan, for _REF_BLOCK ticks at a time (elementwise, so each tick's numbers are those of sampling it alone;
        one call of ~40 NumPy operations per block instead of per tick)."""
        k0 = self._ref_k0
        if not k0 <= k < k0 + _REF_BLOCK:
            k0 = self._ref_k0 = k
            t = np.arange(k0, k0 + _REF_BLOCK)[:, None, None] * self.dt   # as k * dt, tick by tick
            P, dP, ddP = sample_trapezoids(t, *self._tr)                   # (block, 3, P)
            if self._plan_of is not None:
                i = self._plan_of
                P, dP, ddP = P[:, :, i], dP[:, :, i], ddP[:, :, i]
            self._ref = (P, dP, ddP)
        P, dP, ddP = self._ref
        j = k - k0
        return P[j], dP[j], ddP[j]

    def _measure(self, pose: np.ndarray) -> np.ndarray:
        k = self.k
        if self._hist is not None:
            L = self._L
            if k == 0:
                self._hist[:] = pose
            self._hist[k % L] = pose
            idx = np.maximum(k - self.delay, 0) % L
            m = self._hist[idx, :, np.arange(self.R)].T
        else:
            m = pose
        noise = None
        if self._rng:
            b = k % _NOISE_BLOCK
            if b == 0:
                for j, g in self._rng.items():
                    self._noise[:, :, j] = g.standard_normal((_NOISE_BLOCK, 3))
            noise = self._noise[b]
        return np.array(measurement_law(m, noise, self.noise_std, self.quant, ARRAY))

    def _estimate(self, meas: np.ndarray) -> np.ndarray:
        self._vw, body = velocity_filter_law(self._prev, meas, self._vw, self._est_a, self.dt, ARRAY)
        self._prev = meas.copy()
        return np.array(body)

    def _control(self, pose: np.ndarray, nu: np.ndarray, pd: np.ndarray, dpd: np.ndarray,
                 ddpd: np.ndarray) -> np.ndarray:
        """u_net of (14), (3, R); also adapts Th_hat by (15)."""
        f, r, _ = control_law(pose, nu, pd, dpd, ddpd, self.cmass, self.kp, self.kr, self.th, ARRAY,
                              bias=self.b if self._any_bias else None)
        self.th = adaptation_law(self.th, nu, r, self.gamma, self.th_max, self.dt, ARRAY)
        if self._any_bias:
            self.b = bias_law(self.b, pose[2], r, self.gamma_b, self.b_max, self.dt, ARRAY)
        return np.array(f)

    def step(self) -> None:
        """Advance every run one tick (as Simulation.step: faults, measure, control, adapt, allocate, RK4)."""
        k, dt = self.k, self.dt
        if k > self.max_steps:
            raise RuntimeError(f"the batch has ended ({self.max_steps} steps)")
        t = k * dt
        if self._first_fault <= t + 1e-12:
            self._apply_faults(t)
        X = self.X
        pose = np.array([X[0], X[1], wrap_angles(X[2])])
        nu = X[3:]
        meas = self._measure(pose)
        vel = nu
        if self._any_est:
            ve = self._estimate(meas)
            vel = np.where(self.est, ve, nu) if not self.est.all() else ve
        pd, dpd, ddpd = self._reference(k)
        w = self._control(meas, vel, pd, dpd, ddpd)
        u = self._allocate(w)
        wa = fixed_order_sum(self._BN * u[:, None])  # B u, (3, R)
        live = None if self._uniform else k <= self.steps
        self._acc.tick(k, pose, pd, w, wa, u, self._sets.utilization(w), live)
        if self.record:
            L = self.log
            L["pose"][k], L["pose_desired"][k], L["velocity"][k], L["velocity_used"][k] = pose, pd, nu, vel
            L["wrench_command"][k], L["wrench_allocated"][k], L["thrust"][k] = w, wa, u
            L["drag_estimate"][k], L["available"][k] = self.th, self.mask
            L["load_estimate"][k] = self.b
        if k in self._ends:
            end = self.steps == k
            self.final[:, end] = pose[:, end]
            self.final_th[:, end] = np.array(self.th)[:, end]
            self.final_b[:, end] = np.array(self.b)[:, end]
        if k < self.max_steps:
            Xn = np.asarray(rk4_step(X, wa, dt, self._vk, ARRAY))
            if not self._uniform:
                Xn = np.where(k < self.steps, Xn, X)
            if not np.isfinite(Xn).all():
                bad = ~np.all(np.isfinite(Xn), axis=0)
                self._diverge(np.flatnonzero(bad & ~self.diverged), t, Xn)
            self.X = Xn
        self.k = k + 1

    def _diverge(self, js: np.ndarray, t: float, Xn: np.ndarray) -> None:
        for j in js:
            self.diverged[j] = True
            i = self.index[j]
            self.status[i], self.errors[i] = "error", f"the state became non-finite at t = {t:.3f} s"
        Xn[:, self.diverged] = 0.0

    # Allocation -------------------------------------------------------------------------------------------
    def _allocate(self, w: np.ndarray) -> np.ndarray:
        if self._com.size == 0:
            return self._alloc.solve(w)
        u = np.zeros((self.n_tugs, self.R))
        if self._lsq_cols.size:
            u[:, self._lsq_cols] = self._alloc.solve(w, self._lsq_cols)
        c = self._com
        wc = w[:, c]
        P = self._P_inv
        f = np.array([P[:, j, 0] * wc[0] + P[:, j, 1] * wc[1] + P[:, j, 2] * wc[2] for j in range(3)])
        uc = np.minimum(commutation_thrusts(f, self._pos, self._neg, self.n_tugs), self.u_max[:, c])
        uc[~self.mask[:, c]] = 0.0
        u[:, c] = uc
        return u

    # Running and results ------------------------------------------------------------------------------------
    def run(self, on_block: Callable[[int, int], object] | None = None, block: int = 500) -> list[dict]:
        """Run every run to its end; on_block(k, max_steps) after each `block` ticks. Returns `results()`."""
        while self.R and self.k <= self.max_steps:
            self.step()
            if on_block is not None and (self.k % block == 0 or self.k > self.max_steps):
                on_block(self.k, self.max_steps + 1)
        return self.results()

    def results(self) -> list[dict]:
        """Per scenario (input order): {"status", "error", **RUN_METRICS} (NaN / False if not "ok")."""
        out = [dict(status=s, error=e, **empty_metrics()) for s, e in zip(self.status, self.errors)]
        if self.R == 0:
            return out
        if self.k <= self.max_steps:
            raise RuntimeError("results: the batch has not finished")
        res = self._acc.results(self.dt, self.final, self.final_th, closure_lost_at=self._closure_lost_at,
                                plans=[r.plan for r in self.runs], steps=self.steps)
        for j, m in enumerate(res):
            i = self.index[j]
            if self.status[i] == "ok":
                out[i].update(m)
        return out

    def run_log(self, i: int) -> dict[str, np.ndarray]:
        """The recorded time series of scenario i (record=True): arrays (ticks, 3) / (ticks, N), like SimLog."""
        if not self.record:
            raise RuntimeError("run_log: the batch was not recorded (record=True)")
        j = self.index.index(i)
        n = int(self.steps[j]) + 1
        out: dict[str, np.ndarray] = {k: np.ascontiguousarray(v[:n, :, j]) for k, v in self.log.items()}
        out["t"] = np.arange(n) * self.dt
        return out


# ------------------------------------------------------------------------------------------------------------
# many scenarios of any rates and sizes


def simulate_batch(scenarios: Iterable[Scenario], *, allocator: str | None = None,
                   criteria: SuccessCriteria | None = None,
                   on_block: Callable[[int, int], object] | None = None) -> list[dict]:
    """Run scenarios (any mix of rates and tug counts) in batches of equal rate and tug count; results in
    input order (see BatchSimulation.results). on_block(done_ticks, total_ticks) reports progress."""
    scs = list(scenarios)
    groups: dict = {}
    for i, sc in enumerate(scs):
        groups.setdefault((float(sc.rate_hz), sc.layout.n), []).append(i)
    out: list = [None] * len(scs)
    total = sum(max(int(round(scs[i].mission.duration * key[0])) for i in ix) + 1 for key, ix in groups.items())
    done = 0
    for ix in groups.values():
        b = BatchSimulation([scs[i] for i in ix], allocator=allocator, criteria=criteria)
        # mypy cannot infer a lambda with a bound default (_d) against Callable[[int, int], object]
        res = b.run(on_block=None if on_block is None
                    else (lambda k, n, _d=done: on_block(_d + k, total)))  # type: ignore[misc]
        done += b.max_steps + 1
        for i, r in zip(ix, res):
            out[i] = r
    return out


# ------------------------------------------------------------------------------------------------------------
# the same metrics from one run of engine.sim.Simulation


def metrics_from_log(sim: Simulation, criteria: SuccessCriteria | None = None) -> dict:
    """RUN_METRICS of a finished `engine.sim.Simulation` (its log), by engine.metrics (the batch's definitions)."""
    m = sim.metrics(criteria)
    return {k: m[k] for k in RUN_METRICS}
