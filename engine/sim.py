"""Headless simulation of a scenario: the vessel model as the plant, the sensor model, and the autopilot.

Arrays for the whole run are allocated up front (one row per tick); `run` fills them and hands finished
blocks to an optional callback (the console records and draws progress from it). No I/O, no clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .autopilot import Autopilot
from .capability import environment_report
from .controller import AdaptiveController
from .estimation import PoseSensor, VelocityEstimator
from .grasp import AttainableSet
from .hull import Layout
from .metrics import SATURATION, SuccessCriteria, add_deprecated_aliases, series_metrics
from .placement import PlacementError, RegraspPlan, plan_regrasp
from .scenario import RegraspConfig, Scenario
from .trajectory import Trajectory, Unreachable
from .vessel import wrap_angle

__all__ = ["Event", "SimLog", "Simulation", "build_autopilot"]


def _ids(idx: Iterable[int]) -> str:
    """Tug ids (1..N, the scenario's order) of 0-based layout indices, as events name them: "2, 5"."""
    return ", ".join(str(int(i) + 1) for i in idx)


@dataclass(frozen=True)
class Event:
    t: float
    kind: str      # "goal", "refusal", "saturation", "closure", "fault", "regrasp", "info"
    level: int     # foxglove.Log levels: 1 debug, 2 info, 3 warning, 4 error
    message: str


@dataclass
class SimLog:
    """One row per tick k (t = k dt). Row k holds the pose at t_k and the command applied over [t_k, t_k+1)."""

    t: np.ndarray
    pose: np.ndarray              # (K, 3) true pose [x, y, psi]
    pose_desired: np.ndarray      # (K, 3)
    velocity: np.ndarray          # (K, 3) true body velocity [u, v, r]
    velocity_used: np.ndarray     # (K, 3) what the controller used (true or estimated)
    wrench_command: np.ndarray    # (K, 3) u_net of (14)
    wrench_allocated: np.ndarray  # (K, 3) B u
    thrust: np.ndarray            # (K, N)
    drag_estimate: np.ndarray     # (K, 3)
    available: np.ndarray         # (K, N) bool mask
    load_estimate: np.ndarray     # (K, 3) b_hat of (15b), world frame (Fx N, Fy N, Mz N m)
    n: int = 0                    # rows filled

    @classmethod
    def allocate(cls, k: int, n_tugs: int) -> SimLog:
        def z3() -> np.ndarray:
            return np.zeros((k, 3))

        return cls(np.zeros(k), z3(), z3(), z3(), z3(), z3(), z3(), np.zeros((k, n_tugs)), z3(),
                   np.ones((k, n_tugs), dtype=bool), z3())

    def view(self, a: int = 0, b: int | None = None) -> dict[str, np.ndarray]:
        b = self.n if b is None else b
        return {k: getattr(self, k)[a:b] for k in ("t", "pose", "pose_desired", "velocity", "velocity_used",
                                                     "wrench_command", "wrench_allocated", "thrust",
                                                     "drag_estimate", "available", "load_estimate")}


def build_autopilot(sc: Scenario, *, allocator: str | None = None, dt: float | None = None) -> Autopilot:
    """The autopilot a scenario describes (shared by the simulation and the console's loop)."""
    dt = 1.0 / sc.rate_hz if dt is None else dt
    c = sc.controller
    ctl = AdaptiveController(c.mass, c.kp, c.kr, c.drag_initial, c.drag_max, c.gamma, c.gamma_bias, sc.bias_max)
    est = VelocityEstimator(dt, sc.sensor.filter_tau) if sc.sensor.velocity == "estimated" else None
    return Autopilot(sc.layout, ctl, dt=dt, allocator=allocator or sc.allocator, vmax=sc.mission.max_velocity,
                     amax=sc.mission.max_acceleration, margin=sc.mission.margin, workspace=sc.workspace,
                     estimator=est, sync=sc.mission.sync, chart=sc.chart, hull=sc.hull.vertices,
                     bias_from_layout=sc.controller.bias_max is None)


class Simulation:
    def __init__(self, scenario: Scenario, *, allocator: str | None = None, rate_hz: float | None = None,
                 duration: float | None = None) -> None:
        sc = scenario
        self.scenario = sc
        self.rate_hz = float(rate_hz or sc.rate_hz)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate: must be a positive number of Hz, got {rate_hz!r}")
        self.dt = 1.0 / self.rate_hz
        self.duration = float(duration if duration is not None else sc.mission.duration)
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration: must be a positive number of seconds, got {duration!r}")
        self.steps = int(round(self.duration * self.rate_hz))
        self.autopilot = build_autopilot(sc, allocator=allocator, dt=self.dt)
        self.sensor = PoseSensor(self.dt, sc.sensor.quantization, sc.sensor.noise_std, sc.sensor.latency_s,
                                 sc.sensor.seed)
        self.log = SimLog.allocate(self.steps + 1, sc.layout.n)
        self.events: list[Event] = []
        self.state = (*tuple(sc.mission.start), 0.0, 0.0, 0.0)
        self.k = 0
        self.plan = None
        m = sc.mission
        if m.mode == "track":
            try:
                self.plan = self.autopilot.set_goal(0.0, m.start, m.goal)
            except Unreachable as e:
                self.events.append(Event(0.0, "refusal", 4, f"goal refused: {e}"))
                raise
            p = self.plan
            self.events.append(Event(0.0, "goal", 2, (
                f"goal ({m.goal[0]:g} m, {m.goal[1]:g} m, {math.degrees(m.goal[2]):g} deg): {p.describe()}")))
        else:
            self.autopilot.regulate(0.0, m.goal)
            self.events.append(Event(0.0, "goal", 2, (
                f"regulating at ({m.goal[0]:g} m, {m.goal[1]:g} m, {math.degrees(m.goal[2]):g} deg)")))
        self._faults = sorted(sc.faults, key=lambda f: f.at_s)
        self._saturated = np.zeros(sc.layout.n, dtype=bool)
        # The saturation threshold of the layout in force, kept until a re-grasp brings a new one.
        self._sat_layout = self.autopilot.layout
        self._sat_at = self._sat_layout.u_max * SATURATION
        self._lost = np.zeros(sc.layout.n, dtype=bool)
        self.layouts: list[tuple[int, Layout]] = [(0, sc.layout)]  # (first tick, layout) segments
        self.regrasps: list[RegraspPlan] = []  # every re-grasp planned, in order
        self.regrasp_done: list[float] = []    # when each finished (s)
        self._regrasp: RegraspPlan | None = None
        self._rg_arrived = np.zeros(0, dtype=bool)

    def step(self) -> None:
        """Advance one tick: measure, control, allocate, log row k, integrate to t_{k+1}."""
        k, dt, ap = self.k, self.dt, self.autopilot
        if k > self.steps:
            raise RuntimeError(f"the simulation has ended ({self.steps} steps, {self.duration:g} s)")
        t = k * dt
        st = self.state
        pose = (st[0], st[1], wrap_angle(st[2]))
        nu = st[3:]
        while self._faults and self._faults[0].at_s <= t + 1e-12:
            f = self._faults.pop(0)
            mask = ap.mask.copy()
            mask[f.tug] = False
            self._lost[f.tug] = True
            ap.set_mask(mask)
            self.events.append(Event(t, "fault", 4, f"tug {f.id} lost"))
            if not ap.closure:
                self.events.append(Event(t, "closure", 4, "force closure lost: some wrenches cannot be produced"))
                if self.scenario.regrasp is not None:
                    self._start_regrasp(t, pose, self.scenario.regrasp)
        if self._regrasp is not None:
            self._advance_regrasp(t, pose, self._regrasp)
        meas = self.sensor.measure(pose)
        tick = ap.tick(t, meas, None if ap.estimator is not None else nu)
        L = self.log
        L.t[k] = t
        L.pose[k] = pose
        L.pose_desired[k] = tick.pose_desired
        L.velocity[k] = nu
        L.velocity_used[k] = tick.velocity
        L.wrench_command[k] = tick.wrench_command
        L.wrench_allocated[k] = tick.wrench_allocated
        L.thrust[k] = tick.thrust
        L.drag_estimate[k] = ap.controller.th_hat
        L.available[k] = ap.mask
        L.load_estimate[k] = ap.controller.b_hat
        L.n = k + 1
        lay = ap.layout
        if lay is not self._sat_layout:
            self._sat_layout, self._sat_at = lay, lay.u_max * SATURATION
        sat = tick.thrust >= self._sat_at
        new = sat > self._saturated       # saturated now and not the tick before
        if new.any():
            self.events.append(Event(t, "saturation", 3, f"tug(s) {_ids(np.flatnonzero(new))} saturated at u_max"))
        self._saturated = sat
        if k < self.steps:
            self.state = self.scenario.vessel.step_tuple(st, tick.wrench_allocated, dt)
        self.k = k + 1

    # Re-grasp ------------------------------------------------------------------------------------------
    def _start_regrasp(self, t: float, pose: Sequence[float], rc: RegraspConfig) -> None:
        """Plan new stations for the surviving tugs (re-grasp settings rc); hold the barge where it is with what
        closure remains."""
        ap, sc = self.autopilot, self.scenario
        if self._regrasp is not None:  # a loss during a re-grasp: every tug stops where it is, then replan
            rg = self._regrasp
            s = rg.s_at(t)
            from .placement import Perimeter
            per = Perimeter(sc.hull)
            lay = ap.layout
            for j, i in enumerate(rg.tugs):
                if not self._rg_arrived[j]:
                    lo, hi = per.allowed(s[j], math.radians(rc.cone_deg))
                    lay = lay.replace(int(i), point=per.point(s[j]), alpha=0.5 * (lo + hi))
            ap.set_layout(lay, force=True)
            self._regrasp = None
        avail = ~self._lost
        try:
            plan = plan_regrasp(sc.hull, ap.layout, avail, t0=t, speed=rc.speed, spacing=rc.spacing,
                                cone_deg=rc.cone_deg, quality=rc.quality, seed=sc.sensor.seed)
        except PlacementError as e:
            self.events.append(Event(t, "regrasp", 4, f"no re-grasp: {e}"))
            return
        self._regrasp, self.regrasps = plan, [*self.regrasps, plan]
        self._rg_arrived = np.zeros(plan.tugs.size, dtype=bool)
        ap.trajectory = Trajectory.hold(pose, t)
        mask = avail.copy()
        mask[plan.tugs[plan.moving(t)]] = False
        ap.set_mask(mask)
        moving = plan.tugs[plan.moving(t)]
        self.events.append(Event(t, "regrasp", 3, (
            f"re-grasp: tug(s) {_ids(moving)} move {plan.transit_m:.2f} m in all along the hull (longest "
            f"{plan.duration:.1f} s at {plan.speed:g} m/s); capability {plan.capability_before:.1f} N -> "
            f"{plan.capability_after:.1f} N; holding with what closure remains")))

    def _advance_regrasp(self, t: float, pose: Sequence[float], rg: RegraspPlan) -> None:
        """Advance the re-grasp in progress, rg (self._regrasp)."""
        ap = self.autopilot
        arrived = ~rg.moving(t)
        new = arrived & ~self._rg_arrived
        if new.any():
            lay = rg.apply(ap.layout, arrived)
            ap.set_layout(lay, force=True)
            mask = ~self._lost
            mask[rg.tugs[~arrived]] = False
            ap.set_mask(mask)
            self._rg_arrived = arrived
            self.layouts.append((self.k, lay))
            if t > rg.t0 + 1e-12:
                self.events.append(Event(t, "regrasp", 2, f"tug(s) {_ids(rg.tugs[new])} on station"))
        if arrived.all():
            self._regrasp = None
            self.regrasp_done.append(t)
            m = self.scenario.mission
            msg = f"re-grasp complete after {t - rg.t0:.1f} s: capability {rg.capability_after:.1f} N; "
            try:
                if m.mode == "track":
                    p = ap.set_goal(t, pose, m.goal)
                    msg += f"mission resumed, {p.duration:.1f} s to the goal"
                else:
                    ap.regulate(t, m.goal)
                    msg += "regulating at the goal again"
                self.events.append(Event(t, "regrasp", 2, msg))
            except Unreachable as e:
                self.events.append(Event(t, "regrasp", 4, msg + f"the goal is refused ({e}); holding"))

    def run(self, on_block: Callable[[int, int], object] | None = None, block: int = 100) -> SimLog:
        """Run to the end; after each `block` ticks call on_block(a, b) with the filled row range [a, b)."""
        a = self.k
        while self.k <= self.steps:
            self.step()
            if on_block is not None and (self.k - a >= block or self.k > self.steps):
                on_block(a, self.k)
                a = self.k
        return self.log

    # Summary -------------------------------------------------------------------------------------------
    def utilization(self) -> np.ndarray:
        """Per logged tick, |u_net| / capability along it for the tugs then available, on the layout then in
        force (engine.grasp.AttainableSet.utilization; > 1: unattainable)."""
        L = self.log
        n = L.n
        util = np.zeros(n)
        seg = np.zeros(n, dtype=int)
        for j, (k0, _) in enumerate(self.layouts):
            seg[k0:] = j
        avail, W = L.available[:n], L.wrench_command[:n]
        for j, (_, lay) in enumerate(self.layouts):
            for m in np.unique(avail[seg == j], axis=0):
                rows = np.all(avail == m, axis=1) & (seg == j)
                util[rows] = AttainableSet(lay.B, self.scenario.layout.u_max, mask=m).utilization(W[rows])
        return util

    def closure_lost_at(self) -> float:
        """The first logged time (s) the tugs available had no force closure; NaN if never."""
        L = self.log
        n = L.n
        lost = math.nan
        for m in np.unique(L.available[:n], axis=0):
            if not AttainableSet(self.scenario.layout.B, self.scenario.layout.u_max, mask=m).closure:
                t0 = float(L.t[np.flatnonzero(np.all(L.available[:n] == m, axis=1))[0]])
                lost = t0 if math.isnan(lost) else min(lost, t0)
        return lost

    def metrics(self, criteria: SuccessCriteria | None = None) -> dict:
        """RUN_METRICS and SERIES_METRICS of the run so far (engine.metrics; criteria: a SuccessCriteria)."""
        L, sc = self.log, self.scenario
        n = L.n
        return series_metrics(self.dt, L.pose[:n], L.pose_desired[:n], L.wrench_command[:n], L.wrench_allocated[:n],
                              L.thrust[:n], L.drag_estimate[:n], sc.layout.u_max, sc.mission.goal,
                              utilization=self.utilization(), closure_lost_at=self.closure_lost_at(),
                              plan=self.plan, criteria=criteria)

    def summary(self) -> dict:
        """The run's figures (JSON-ready): engine.metrics' RUN_METRICS and SERIES_METRICS (errors in m and deg,
        thrusts in N, times in s; NaN for never / unknown), with the run's description, the plan and re-grasps,
        and the deprecated aliases (see engine.metrics)."""
        L, sc = self.log, self.scenario
        n = L.n
        out = {
            "scenario": sc.name,
            "allocator": self.autopilot.allocator_name,
            "duration_s": float(L.t[n - 1]) if n else 0.0,
            "rate_hz": self.rate_hz,
            "ticks": int(n),
            "final_pose": L.pose[n - 1].tolist(),
            "final_drag_estimate": L.drag_estimate[n - 1].tolist(),
            "final_load_estimate": L.load_estimate[n - 1].tolist(),
            "final_load_true": list(sc.vessel.load(float(L.pose[n - 1, 2]))) if n else [0.0, 0.0, 0.0],
            "final_environment": environment_report(L.load_estimate[n - 1], L.drag_estimate[n - 1],
                                                    float(L.pose[n - 1, 2])) if n else None,
        }
        out.update(self.metrics())
        out.update({
            "plan": None if self.plan is None else self.plan.as_dict(),
            "events": len(self.events),
            "regrasp": [p.as_dict() | {"ids": (p.tugs + 1).tolist(),
                                       "done_s": self.regrasp_done[i] if i < len(self.regrasp_done) else None}
                        for i, p in enumerate(self.regrasps)],
        })
        return add_deprecated_aliases(out)
