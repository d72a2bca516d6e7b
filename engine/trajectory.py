"""Reference trajectories: the trapezoidal velocity profile of eq (24), per axis, timed to arrive together,
and the capability check of Remark 3.2 against the exact attainable wrench set.

Units: x, y in m, psi in rad; velocities m/s and rad/s, accelerations m/s^2 and rad/s^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .controller import feedforward_wrench
from .vessel import wrap_angle

__all__ = ["Trapezoid", "Trajectory", "Plan", "Unreachable", "plan_trajectory", "synchronized_axes"]


class Unreachable(ValueError):
    """A goal that no profile can reach with this swarm; the message says why."""


@dataclass(frozen=True)
class Trapezoid:
    """One axis of eq (24): accelerate at `a`, cruise at `v`, decelerate; triangular when the distance is short."""

    q0: float
    qf: float
    v: float  # cruise speed actually used (<= the asked V)
    a: float
    tb: float = field(init=False)
    tf: float = field(init=False)

    def __post_init__(self) -> None:
        d = abs(self.qf - self.q0)
        if d == 0.0 or self.v <= 0 or self.a <= 0:
            object.__setattr__(self, "tb", 0.0)
            object.__setattr__(self, "tf", 0.0)
            return
        v = min(self.v, math.sqrt(self.a * d))  # triangular profile when d < V^2 / a
        object.__setattr__(self, "v", v)
        object.__setattr__(self, "tb", v / self.a)
        object.__setattr__(self, "tf", d / v + v / self.a)

    @classmethod
    def timed(cls, q0: float, qf: float, a: float, T: float) -> "Trapezoid":
        """The profile with acceleration a that takes exactly T (>= its minimum time) to cover qf - q0."""
        d = abs(qf - q0)
        if d == 0.0:
            return cls(q0, qf, 0.0, a)
        disc = max(a * a * T * T - 4.0 * a * d, 0.0)
        return cls(q0, qf, (a * T - math.sqrt(disc)) / 2.0, a)

    def sample(self, t: float) -> tuple[float, float, float]:
        """(q, dq, ddq) at time t (s) from the start of the profile."""
        q0, qf = self.q0, self.qf
        if self.tf == 0.0 or t >= self.tf:
            return (qf, 0.0, 0.0)
        if t <= 0.0:
            return (q0, 0.0, 0.0)
        sg = 1.0 if qf >= q0 else -1.0
        a, v, tb, tf = self.a, self.v, self.tb, self.tf
        if t < tb:
            return (q0 + sg * 0.5 * a * t * t, sg * a * t, sg * a)
        if t <= tf - tb:
            return (q0 + sg * (v * t - 0.5 * v * tb), sg * v, 0.0)
        T = tf - t
        return (qf - sg * 0.5 * a * T * T, sg * a * T, -sg * a)

    def sample_array(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        if self.tf == 0.0:
            return np.full_like(t, self.qf), np.zeros_like(t), np.zeros_like(t)
        sg = 1.0 if self.qf >= self.q0 else -1.0
        a, v, tb, tf = self.a, self.v, self.tb, self.tf
        tc = np.clip(t, 0.0, tf)
        T = tf - tc
        acc = tc < tb
        dec = tc > tf - tb
        q = np.where(acc, 0.5 * a * tc**2, np.where(dec, abs(self.qf - self.q0) - 0.5 * a * T**2, v * tc - 0.5 * v * tb))
        dq = np.where(acc, a * tc, np.where(dec, a * T, v))
        ddq = np.where(acc, a, np.where(dec, -a, 0.0))
        outside = (t <= 0) | (t >= tf)
        dq = np.where(outside, 0.0, dq)
        ddq = np.where(outside, 0.0, ddq)
        return self.q0 + sg * q, sg * dq, sg * ddq


def synchronized_axes(start, goal, vmax, amax) -> tuple[Trapezoid, Trapezoid, Trapezoid]:
    """Three trapezoids (x, y, psi) arriving together: the slowest axis sets the time, the others keep their
    acceleration and cruise slower. The heading goes the short way round."""
    p0 = [float(a) for a in start]
    pf = [float(goal[0]), float(goal[1]), p0[2] + wrap_angle(float(goal[2]) - p0[2])]
    own = [Trapezoid(p0[i], pf[i], float(vmax[i]), float(amax[i])) for i in range(3)]
    T = max(ax.tf for ax in own)
    return tuple(Trapezoid.timed(p0[i], pf[i], float(amax[i]), T) if own[i].tf < T else own[i] for i in range(3))


@dataclass(frozen=True)
class Trajectory:
    """P_d(t) for t from t0 (s, sim time): a synchronized trapezoid per axis, or a hold (regulation) at `goal`."""

    t0: float
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    axes: tuple[Trapezoid, Trapezoid, Trapezoid] | None = None  # None: regulate at goal (dP_d = ddP_d = 0)

    @classmethod
    def hold(cls, pose, t0: float = 0.0) -> "Trajectory":
        p = tuple(float(a) for a in pose)
        return cls(t0, p, p, None)

    @property
    def duration(self) -> float:
        return 0.0 if self.axes is None else max(ax.tf for ax in self.axes)

    @property
    def regulating(self) -> bool:
        return self.axes is None

    def sample(self, t: float) -> tuple[tuple, tuple, tuple]:
        """(P_d, dP_d, ddP_d) at sim time t."""
        if self.axes is None:
            return self.goal, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        tau = t - self.t0
        x, y, p = (ax.sample(tau) for ax in self.axes)
        return (x[0], y[0], p[0]), (x[1], y[1], p[1]), (x[2], y[2], p[2])

    def sample_array(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorized: arrays (K, 3) of P_d, dP_d, ddP_d at times t (K,)."""
        t = np.asarray(t, dtype=float)
        if self.axes is None:
            k = t.size
            return np.tile(self.goal, (k, 1)), np.zeros((k, 3)), np.zeros((k, 3))
        cols = [ax.sample_array(t - self.t0) for ax in self.axes]
        return tuple(np.column_stack([c[j] for c in cols]) for j in range(3))


@dataclass(frozen=True)
class Plan:
    """What the planner decided: the trajectory, the V and acceleration used, and whether it was slowed."""

    trajectory: Trajectory
    velocity: tuple[float, float, float]
    acceleration: tuple[float, float, float]
    scale: float          # time-scale factor k: V -> k V, a -> k^2 a (1 = as asked)
    slowed: bool
    peak_utilization: float  # max over the path of |u_ff| / capability in its direction (<= 1 - margin)

    @property
    def duration(self) -> float:
        return self.trajectory.duration

    def as_dict(self) -> dict:
        return {
            "duration_s": self.duration,
            "velocity": list(self.velocity),
            "acceleration": list(self.acceleration),
            "scale": self.scale,
            "slowed": self.slowed,
            "peak_utilization": self.peak_utilization,
            "start": list(self.trajectory.start),
            "goal": list(self.trajectory.goal),
        }


def _utilization(axes, mass, drag, attainable, n_samples: int) -> float:
    T = max(ax.tf for ax in axes)
    if T == 0.0:
        return 0.0
    # Samples on a uniform grid plus just inside every phase boundary, where |ddP_d| jumps.
    br = []
    for ax in axes:
        br += [ax.tb, ax.tf - ax.tb]
    eps = 1e-9 * T
    t = np.concatenate([np.linspace(0.0, T, n_samples), np.array(br) - eps, np.array(br) + eps])
    t = np.clip(t, 0.0, T)
    cols = [ax.sample_array(t) for ax in axes]
    P, dP, ddP = (np.column_stack([c[j] for c in cols]) for j in range(3))
    W = feedforward_wrench(mass, drag, P[:, 2], dP, ddP)
    lim = attainable.scale_limit(W)
    with np.errstate(divide="ignore"):
        return float(np.max(np.where(np.isinf(lim), 0.0, 1.0 / lim)))


def plan_trajectory(
    start,
    goal,
    vmax,
    amax,
    *,
    mass,
    drag,
    attainable,
    t0: float = 0.0,
    margin: float = 0.2,
    max_duration: float = 3600.0,
    workspace=None,
    n_samples: int = 200,
) -> Plan:
    """Plan start -> goal (poses [x, y, psi], psi in rad) with the trapezoid of eq (24).

    The wrench needed to follow the profile exactly (eq (19), `feedforward_wrench`, with the drag upper bound
    `drag` so the check is conservative) must stay inside the attainable set `attainable` (an
    `engine.grasp.AttainableSet`) with relative `margin` to spare for feedback. A feasible profile is returned as
    asked; an infeasible one is slowed by time scaling (V -> kV, a -> k^2 a, bisection on k); a goal that needs
    longer than `max_duration`, lies outside `workspace` ((xmin, xmax, ymin, ymax), m), or a swarm without force
    closure, raises Unreachable with the reason.
    """
    g = np.asarray(goal, dtype=float).reshape(-1)
    s = np.asarray(start, dtype=float).reshape(-1)
    if g.size != 3 or not np.all(np.isfinite(g)):
        raise Unreachable(f"goal: expected three finite numbers [x, y, psi], got {np.asarray(goal).tolist()}")
    if s.size != 3 or not np.all(np.isfinite(s)):
        raise Unreachable(f"start: expected three finite numbers [x, y, psi], got {np.asarray(start).tolist()}")
    vmax = tuple(float(a) for a in vmax)
    amax = tuple(float(a) for a in amax)
    if any(not (math.isfinite(a) and a > 0) for a in vmax + amax):
        raise Unreachable(f"velocity/acceleration limits must be positive: V = {list(vmax)}, a = {list(amax)}")
    if workspace is not None:
        xmin, xmax, ymin, ymax = workspace
        if not (xmin <= g[0] <= xmax and ymin <= g[1] <= ymax):
            raise Unreachable(
                f"goal ({g[0]:g}, {g[1]:g}) m is outside the workspace x in [{xmin:g}, {xmax:g}], y in [{ymin:g}, {ymax:g}]"
            )
    if not attainable.closure:
        raise Unreachable("the swarm has no force closure: some wrench directions cannot be produced at all")
    limit = 1.0 - margin

    def axes_for(k: float):
        return synchronized_axes(s, g, [k * v for v in vmax], [k * k * a for a in amax])

    axes = axes_for(1.0)
    util = _utilization(axes, mass, drag, attainable, n_samples)
    k = 1.0
    if util > limit:
        lo, hi = 0.0, 1.0  # feasible at lo (k -> 0 needs no wrench with closure), infeasible at hi
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if _utilization(axes_for(mid), mass, drag, attainable, n_samples) <= limit:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-4 * hi:
                break
        k = lo
        if k <= 0.0 or max(ax.tf for ax in axes_for(k)) > max_duration:
            raise Unreachable(
                f"the swarm cannot follow any profile to this goal within {max_duration:g} s "
                f"(needs {util:.0%} of capability at the asked speed)"
            )
        axes = axes_for(k)
        util = _utilization(axes, mass, drag, attainable, n_samples)
    if max(ax.tf for ax in axes) > max_duration:
        raise Unreachable(f"the profile takes {max(ax.tf for ax in axes):.0f} s, longer than {max_duration:g} s")
    traj = Trajectory(float(t0), tuple(s.tolist()), (float(g[0]), float(g[1]), axes[2].qf), axes)
    return Plan(traj, tuple(k * v for v in vmax), tuple(k * k * a for a in amax), k, k < 1.0, util)
