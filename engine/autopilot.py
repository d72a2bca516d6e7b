"""One control step, shared by the headless simulation and the console's live loop.

The autopilot holds the numerical state of the mission: the tug layout and availability mask, the attainable
set, the reference trajectory, the velocity estimator, the adaptive controller and the allocator. `tick`
turns one pose measurement into tug thrusts. It does no I/O and keeps no clock: time is an argument.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .allocation import Allocator, make_allocator
from .controller import AdaptiveController
from .estimation import VelocityEstimator
from .grasp import AttainableSet, closure_margin, force_closure
from .hull import Layout, default_bias_max
from .trajectory import Plan, Trajectory, Unreachable, check_workspace, plan_trajectory, straight_axes
from .zones import Chart, check_trajectory, hull_reach

__all__ = ["Autopilot", "ClosureLost", "Tick"]


class ClosureLost(ValueError):
    """A layout or mask change that would leave the swarm without force closure."""


@dataclass(frozen=True)
class Tick:
    """The outputs of one control step (body-frame wrenches in N, N, N m; thrusts in N)."""

    t: float
    pose_desired: tuple
    velocity: tuple          # the body velocity the controller used (true or estimated)
    wrench_command: tuple    # u_net of eq (14)
    wrench_allocated: tuple  # B u
    thrust: np.ndarray       # (N,)


class Autopilot:
    def __init__(
        self,
        layout: Layout,
        controller: AdaptiveController,
        *,
        dt: float,
        allocator: str = "daqp",
        vmax: Iterable[float] = (1.0, 1.0, 0.1),
        amax: Iterable[float] = (0.1, 0.1, 0.0175),
        margin: float = 0.2,
        workspace: Sequence[float] | None = None,
        estimator: VelocityEstimator | None = None,
        sync: bool = True,
        chart: Chart | None = None,
        hull: ArrayLike | None = None,
        bias_from_layout: bool = False,
    ) -> None:
        """`bias_from_layout`: the load estimate's bound is the layout's own (engine.hull.default_bias_max, the
        scenario set none), so it follows every layout change (a tug added, removed or moved)."""
        self.dt = float(dt)
        self.controller = controller
        self.vmax = tuple(float(a) for a in vmax)
        self.amax = tuple(float(a) for a in amax)
        self.margin = float(margin)
        self.workspace = workspace
        self.sync = bool(sync)  # a straight track line (False: eq (24) per axis)
        self.chart = chart if chart is not None else Chart()   # operating area and no-go zones (engine.zones)
        self.hull = None if hull is None else np.asarray(hull, dtype=float).reshape(-1, 2)  # body frame, m
        self.hull_reach = 0.0 if self.hull is None else hull_reach(self.hull)
        self.estimator = estimator
        self.bias_from_layout = bool(bias_from_layout)
        self.allocator_name = allocator
        self.layout = layout
        self.mask = np.ones(layout.n, dtype=bool)
        self.allocator: Allocator = make_allocator(allocator, layout.B, layout.u_max)
        self._B = layout.B
        self._refresh()
        self.trajectory: Trajectory | None = None

    # Layout and availability ------------------------------------------------------------------------
    def _refresh(self) -> None:
        self.attainable = AttainableSet(self._B, self.layout.u_max, mask=self.mask)
        self.closure = bool(self.attainable.closure)
        self.closure_margin = closure_margin(self._B[:, self.mask]) if self.mask.any() else 0.0

    def set_layout(self, layout: Layout, *, force: bool = False) -> None:
        """Replace the layout; refused with ClosureLost (state unchanged) if it has no force closure, unless forced."""
        mask = self.mask if layout.n == self.layout.n else np.ones(layout.n, dtype=bool)
        B = layout.B
        if not force and not force_closure(B[:, mask]):
            raise ClosureLost("the new layout has no force closure: some wrench directions could not be produced")
        alloc = make_allocator(self.allocator_name, B, layout.u_max)
        self.layout, self._B, self.mask, self.allocator = layout, B, mask, alloc
        if self.bias_from_layout:
            self.controller.set_bias_max(default_bias_max(layout))
        self._refresh()

    def set_mask(self, mask: ArrayLike, *, force: bool = True) -> None:
        """Set tug availability (True = available). A lost tug must leave the allocation even if closure goes,
        so force defaults to True here; the caller reads `closure` and decides on a safe state."""
        m = np.asarray(mask, dtype=bool).reshape(-1)
        if m.size != self.layout.n:
            raise ValueError(f"mask: expected {self.layout.n} entries, got {m.size}")
        if not force and not force_closure(self._B[:, m]):
            raise ClosureLost("without these tugs the swarm has no force closure")
        self.mask = m.copy()
        self._refresh()

    def set_allocator(self, name: str) -> None:
        alloc = make_allocator(name, self._B, self.layout.u_max)
        self.allocator, self.allocator_name = alloc, name

    # Missions ----------------------------------------------------------------------------------------
    def plan(self, t: float, pose: ArrayLike, goal: ArrayLike, max_speed: float | None = None) -> Plan:
        """Plan from `pose` (at rest) to `goal` [x, y, psi] without changing anything (raises Unreachable: also
        when the swept hull would leave the operating area or touch a no-go zone, naming it)."""
        plan = plan_trajectory(
            pose, goal, self.vmax, self.amax,
            mass=self.controller.mass, drag=self.controller.drag_max, attainable=self.attainable,
            t0=t, margin=self.margin, workspace=self.workspace, sync=self.sync, max_speed=max_speed,
            load=self.controller.load_estimate if self.controller.bias_on else None,
        )
        self.check_chart(plan.trajectory)
        return plan

    def check_chart(self, trajectory: Trajectory, what: str = "the path") -> None:
        """Raise Unreachable if the trajectory's swept hull leaves the operating area or touches a no-go zone
        (engine.zones.check_path on poses sampled along it); nothing without a chart or a hull."""
        if self.hull is not None:
            check_trajectory(self.chart, self.hull, trajectory, what, bent=not self.sync)

    def set_goal(self, t: float, pose: ArrayLike, goal: ArrayLike, max_speed: float | None = None) -> Plan:
        plan = self.plan(t, pose, goal, max_speed)
        self.trajectory = plan.trajectory
        return plan

    def regulate(self, t: float, goal: ArrayLike, *, start: Sequence[float] | np.ndarray | None = None) -> None:
        """Regulate at `goal` (Section VI: dP_d = ddP_d = 0).

        With `start` (the pose the barge is at, at rest) the goal is checked against the swarm's capability like
        a planned goal: the wrench the regulator demands at the start (eq (14) with the goal error,
        `regulation_demand`) must lie in the attainable set, else Unreachable with the reason. Without `start`
        (holding where the barge is) there is nothing to check."""
        g = np.asarray(goal, dtype=float).reshape(-1)
        if g.size != 3 or not np.all(np.isfinite(g)):
            raise Unreachable(f"goal: expected three finite numbers [x, y, psi], got {g.tolist()}")
        check_workspace(g, self.workspace)
        if start is not None:
            # The regulator's path is not planned: check the straight line to the goal (and the goal's hull).
            s0 = (float(start[0]), float(start[1]), float(start[2]))
            self.check_chart(Trajectory(t, s0, (float(g[0]), float(g[1]), float(g[2])),
                                        straight_axes(start, g, self.vmax, self.amax)), "the way to the goal")
            self.check_regulation(start, g)
        self.trajectory = Trajectory.hold(g, t)

    def regulation_demand(self, pose: ArrayLike, goal: ArrayLike) -> np.ndarray:
        """The body-frame wrench (14) asks for when regulating at `goal` from `pose` at rest:
        u_net = -(1 + k_r k_p) e_p - R(psi)^T b_hat (nu = 0, dP_d = ddP_d = 0; b_hat the estimated environmental
        load, counted in the demand). No controller state changes."""
        ctl = self.controller
        x, y, psi = (float(a) for a in np.asarray(pose, dtype=float).reshape(3))
        xd, yd, psid = (float(a) for a in np.asarray(goal, dtype=float).reshape(3))
        c, s = np.cos(psi), np.sin(psi)
        ex, ey = x - xd, y - yd
        ep = np.array([c * ex + s * ey, -s * ex + c * ey, float(np.angle(np.exp(1j * (psi - psid))))])
        b = ctl.load_estimate
        return -(1.0 + ctl.kr * ctl.kp) * ep - np.array([c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2]])

    def check_regulation(self, pose: ArrayLike, goal: ArrayLike) -> float:
        """Raise Unreachable unless the regulator's demand at the start lies in the attainable set; returns the
        fraction of capability it needs (1.0 = on the boundary)."""
        if not self.attainable.closure:
            raise Unreachable("the swarm has no force closure: some wrench directions cannot be produced at all")
        w = self.regulation_demand(pose, goal)
        lim = float(self.attainable.scale_limit(w))
        util = 0.0 if np.isinf(lim) else (np.inf if lim <= 0.0 else 1.0 / lim)
        if util > 1.0 + 1e-12:
            raise Unreachable(
                f"the swarm cannot regulate to this goal from here: the regulator would demand "
                f"{util:.0%} of capability at the start ({float(np.hypot(w[0], w[1])):.0f} N, {abs(w[2]):.0f} N m); "
                f"plan a trajectory (regulate false) or choose a nearer goal"
            )
        return util

    # The step -----------------------------------------------------------------------------------------
    def tick(self, t: float, pose: Sequence[float] | np.ndarray,
             velocity: Sequence[float] | np.ndarray | None = None) -> Tick:
        """One step: estimate (if no velocity is given), control (14), adapt (15), allocate (20)."""
        if velocity is None:
            if self.estimator is None:
                raise ValueError("tick: no velocity measurement and no estimator")
            velocity = self.estimator.update(pose)
        if self.trajectory is None:
            self.trajectory = Trajectory.hold(pose, t)
        pd, dpd, ddpd = self.trajectory.sample(t)
        ctl = self.controller
        w = ctl.control(pose, velocity, pd, dpd, ddpd)
        ctl.adapt(self.dt)
        u = self.allocator.solve(np.array(w), self.mask)
        wa = self._B @ u
        return Tick(t, pd, tuple(velocity), w, (float(wa[0]), float(wa[1]), float(wa[2])), u)
