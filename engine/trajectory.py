"""Reference trajectories: the trapezoidal velocity profile of eq (24) per axis, and the capability check of
Remark 3.2 against the exact attainable wrench set.

Two ways to combine the axes (a scenario's `[mission] sync`):

- a straight track line (`sync = true`, the default; `straight_axes`): the barge's centre moves along the
  straight segment start -> goal, on one trapezoid of eq (24) in the distance s along it; its speed and
  acceleration are the largest whose x and y components stay within the per-axis V and a (so an axis-aligned
  move, and the paper's 45-degree mission with equal x and y limits, get exactly the per-axis trapezoids of
  eq (24)). x(t) and y(t) are that trapezoid scaled by the segment's direction cosines (the same tb, tf), so
  the plan's cross-track is zero to rounding. The heading has its own trapezoid, timed to arrive with the
  track (or, when it is the slower one, the track is timed to arrive with it).
- per axis, as the paper writes eq (24) (`sync = false`): every axis is its own trapezoid with the asked V and a
  (triangular when short), so the axes arrive at different times and the path in the plane bends; the plan's
  duration is the latest arrival.

`synchronized_axes` (every axis its own acceleration, timed to the slowest) is kept for comparison: its path is
the straight line in (x, y, psi) only when the axes' profiles have the same shape, an S-curve in the plane
otherwise. `track_offsets` gives a pose's along-track and signed cross-track distance (left of track positive).

Either way a profile the swarm cannot follow (its feedforward wrench leaves the attainable set with the margin)
is slowed by time scaling V -> kV, a -> k^2 a (the same k on every axis), and the Plan says so (scale, V, a).

Units: x, y in m, psi in rad; velocities m/s and rad/s, accelerations m/s^2 and rad/s^2.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike

from .controller import feedforward_wrench
from .ops import Num
from .vessel import wrap_angle

if TYPE_CHECKING:
    from .grasp import AttainableSet

__all__ = [
    "Plan",
    "Trajectory",
    "Trapezoid",
    "Unreachable",
    "check_workspace",
    "independent_axes",
    "mission_axes",
    "plan_trajectory",
    "sample_trapezoids",
    "straight_axes",
    "synchronized_axes",
    "track_offsets",
]


class Unreachable(ValueError):
    """A goal that no profile can reach with this swarm; the message says why."""


def check_workspace(goal: Sequence[float] | np.ndarray, workspace: Sequence[float] | None) -> None:
    """Raise Unreachable if goal (x, y, ...) lies outside workspace (xmin, xmax, ymin, ymax) (m); None: no limit."""
    if workspace is None:
        return
    xmin, xmax, ymin, ymax = workspace
    x, y = float(goal[0]), float(goal[1])
    if not (xmin <= x <= xmax and ymin <= y <= ymax):
        raise Unreachable(
            f"goal ({x:g}, {y:g}) m is outside the workspace x in [{xmin:g}, {xmax:g}], y in [{ymin:g}, {ymax:g}]"
        )


def sample_trapezoids(t: ArrayLike, q0: Num, qf: Num, v: Num, a: Num, tb: Num,
                      tf: Num) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`Trapezoid.sample` in array form, broadcasting over t and the trapezoids' numbers (engine.batch samples
    one time on many trapezoids, `Trapezoid.sample_array` many times on one): (q, dq, ddq), with the scalar
    form's arithmetic in the same order, so both agree bit for bit."""
    t = np.asarray(t, dtype=float)
    sg = np.where(qf >= q0, 1.0, -1.0)
    T = tf - t
    acc = t < tb
    cru = t <= tf - tb
    q = np.where(acc, q0 + sg * 0.5 * a * t * t,
                 np.where(cru, q0 + sg * (v * t - 0.5 * v * tb), qf - sg * 0.5 * a * T * T))
    dq = np.where(acc, sg * a * t, np.where(cru, sg * v, sg * a * T))
    ddq = np.where(acc, sg * a, np.where(cru, 0.0, -sg * a))
    done = (tf == 0.0) | (t >= tf)
    rest = done | (t <= 0.0)
    q = np.where(done, qf, np.where(rest, q0, q))
    return q, np.where(rest, 0.0, dq), np.where(rest, 0.0, ddq)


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
    def timed(cls, q0: float, qf: float, a: float, T: float) -> Trapezoid:
        """The profile with acceleration a that takes exactly T (>= its minimum time) to cover qf - q0."""
        d = abs(qf - q0)
        if d == 0.0:
            return cls(q0, qf, 0.0, a)
        disc = max(a * a * T * T - 4.0 * a * d, 0.0)
        return cls(q0, qf, (a * T - math.sqrt(disc)) / 2.0, a)

    def scaled(self, q0: float, qf: float) -> Trapezoid:
        """This profile carried onto another axis: q(t) = q0 + c (self's q(t) - self.q0) with
        c = |qf - q0| / |self.qf - self.q0|, the same tb and tf exactly (v and a scaled by c)."""
        d = abs(self.qf - self.q0)
        c = abs(qf - q0) / d if d > 0.0 else 0.0
        out = Trapezoid.__new__(Trapezoid)
        for k, v in (("q0", float(q0)), ("qf", float(qf)), ("v", self.v * c), ("a", self.a * c)):
            object.__setattr__(out, k, v)
        zero = c == 0.0 or self.tf == 0.0
        object.__setattr__(out, "tb", 0.0 if zero else self.tb)
        object.__setattr__(out, "tf", 0.0 if zero else self.tf)
        return out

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
        """`sample` at many times t (array): the same numbers, by `sample_trapezoids`."""
        return sample_trapezoids(t, self.q0, self.qf, self.v, self.a, self.tb, self.tf)


def synchronized_axes(start: Iterable[float], goal: Sequence[float] | np.ndarray, vmax: Sequence[float] | np.ndarray,
                      amax: Sequence[float] | np.ndarray) -> tuple[Trapezoid, Trapezoid, Trapezoid]:
    """Three trapezoids (x, y, psi) arriving together: the slowest axis sets the time, the others keep their
    acceleration and cruise slower. The heading goes the short way round."""
    p0 = [float(a) for a in start]
    pf = [float(goal[0]), float(goal[1]), p0[2] + wrap_angle(float(goal[2]) - p0[2])]
    own = [Trapezoid(p0[i], pf[i], float(vmax[i]), float(amax[i])) for i in range(3)]
    T = max(ax.tf for ax in own)
    x, y, p = (Trapezoid.timed(p0[i], pf[i], float(amax[i]), T) if own[i].tf < T else own[i] for i in range(3))
    return x, y, p


def independent_axes(start: Iterable[float], goal: Sequence[float] | np.ndarray, vmax: Sequence[float] | np.ndarray,
                     amax: Sequence[float] | np.ndarray) -> tuple[Trapezoid, Trapezoid, Trapezoid]:
    """Three trapezoids (x, y, psi), each with its own V and a as eq (24) writes them: each axis arrives when
    its own profile ends. The heading goes the short way round."""
    p0 = [float(a) for a in start]
    pf = [float(goal[0]), float(goal[1]), p0[2] + wrap_angle(float(goal[2]) - p0[2])]
    x, y, p = (Trapezoid(p0[i], pf[i], float(vmax[i]), float(amax[i])) for i in range(3))
    return x, y, p


def straight_axes(start: Iterable[float], goal: Sequence[float] | np.ndarray, vmax: Sequence[float] | np.ndarray,
                  amax: Sequence[float] | np.ndarray, max_speed: float | None = None
                  ) -> tuple[Trapezoid, Trapezoid, Trapezoid]:
    """Three trapezoids (x, y, psi) putting the barge's centre on the straight segment start -> goal (see the
    module): one trapezoid in the distance along it, with the largest speed and acceleration whose x and y
    components stay within vmax[0:2], amax[0:2], carried onto x and y by the direction cosines; the heading on
    its own trapezoid, timed to arrive together with the track (the short way round). `max_speed` (m/s) caps
    the speed along the track (a route leg's speed limit)."""
    p0 = [float(a) for a in start]
    pf = [float(goal[0]), float(goal[1]), p0[2] + wrap_angle(float(goal[2]) - p0[2])]
    dx, dy = pf[0] - p0[0], pf[1] - p0[1]
    d = math.hypot(dx, dy)
    heading = Trapezoid(p0[2], pf[2], float(vmax[2]), float(amax[2]))
    if d == 0.0:
        return Trapezoid(p0[0], pf[0], 0.0, 1.0), Trapezoid(p0[1], pf[1], 0.0, 1.0), heading
    cx, cy = abs(dx) / d, abs(dy) / d
    v = min(float(vmax[0]) / cx if cx > 0 else math.inf, float(vmax[1]) / cy if cy > 0 else math.inf)
    if max_speed is not None:
        v = min(v, float(max_speed))
    a = min(float(amax[0]) / cx if cx > 0 else math.inf, float(amax[1]) / cy if cy > 0 else math.inf)
    track = Trapezoid(0.0, d, v, a)
    if heading.tf > track.tf:
        track = Trapezoid.timed(0.0, d, a, heading.tf)
    elif 0.0 < heading.tf < track.tf:
        heading = Trapezoid.timed(p0[2], pf[2], float(amax[2]), track.tf)
    return track.scaled(p0[0], pf[0]), track.scaled(p0[1], pf[1]), heading


def mission_axes(start: Iterable[float], goal: Sequence[float] | np.ndarray, vmax: Sequence[float] | np.ndarray,
                 amax: Sequence[float] | np.ndarray, sync: bool = True,
                 max_speed: float | None = None) -> tuple[Trapezoid, Trapezoid, Trapezoid]:
    """The axes of a plan as `plan_trajectory` builds them: the straight track line (sync) or eq (24) per axis;
    what a drawing of a plan's dict (start, goal, velocity, acceleration, synchronized, max_speed_mps) rebuilds
    it with."""
    if sync:
        return straight_axes(start, goal, vmax, amax, max_speed)
    return independent_axes(start, goal, vmax, amax)


def track_offsets(start: Sequence[float] | np.ndarray, goal: Sequence[float] | np.ndarray,
                  pose: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """(along, cross) of pose's (x, y) relative to the track line start -> goal (m): the distance along the
    line from start, and the signed distance off it, positive to the left of the direction of travel. A track
    of zero length (a turn on the spot) has no direction: (0, distance from start)."""
    sx, sy = float(start[0]), float(start[1])
    ex, ey = float(pose[0]) - sx, float(pose[1]) - sy
    dx, dy = float(goal[0]) - sx, float(goal[1]) - sy
    d = math.hypot(dx, dy)
    if d == 0.0:
        return 0.0, math.hypot(ex, ey)
    ux, uy = dx / d, dy / d
    return ex * ux + ey * uy, ux * ey - uy * ex


@dataclass(frozen=True)
class Trajectory:
    """P_d(t) for t from t0 (s, sim time): a trapezoid per axis (synchronized or not, see the module), or a hold
    (regulation) at `goal`. Each axis holds its goal from its own end on."""

    t0: float
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    axes: tuple[Trapezoid, Trapezoid, Trapezoid] | None = None  # None: regulate at goal (dP_d = ddP_d = 0)

    @classmethod
    def hold(cls, pose: Iterable[float], t0: float = 0.0) -> Trajectory:
        x, y, psi = (float(a) for a in pose)
        p = (x, y, psi)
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

    def sample_array(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorized: arrays (K, 3) of P_d, dP_d, ddP_d at times t (K,)."""
        t = np.asarray(t, dtype=float)
        if self.axes is None:
            k = t.size
            return np.tile(self.goal, (k, 1)), np.zeros((k, 3)), np.zeros((k, 3))
        cols = [ax.sample_array(t - self.t0) for ax in self.axes]
        P, dP, ddP = (np.column_stack([c[j] for c in cols]) for j in range(3))
        return P, dP, ddP


@dataclass(frozen=True)
class Plan:
    """What the planner decided: the trajectory, the V and acceleration used, and whether it was slowed."""

    trajectory: Trajectory
    velocity: tuple[float, float, float]
    acceleration: tuple[float, float, float]
    scale: float          # time-scale factor k: V -> k V, a -> k^2 a (1 = as asked)
    slowed: bool
    peak_utilization: float  # max over the path of |u_ff| / capability in its direction (<= 1 - margin)
    synchronized: bool = True  # the straight track line (False: eq (24) per axis)
    max_speed: float | None = None  # m/s along the track, as used (k times the asked cap); None: no cap

    def describe(self) -> str:
        """One line: duration, axes, and whether the goal was slowed and to what (scale, V and a used)."""
        v, a = self.velocity, self.acceleration
        how = "straight track line" if self.synchronized else "axes on their own (eq 24 per axis)"
        used = (f"V = {v[0]:.4g}/{v[1]:.4g} m/s, {v[2]:.4g} rad/s; a = {a[0]:.4g}/{a[1]:.4g} m/s^2, "
                f"{a[2]:.4g} rad/s^2")
        if self.slowed:
            return (f"trapezoid of {self.duration:.1f} s ({how}), slowed for capability: scale {self.scale:.3f} "
                    f"(V x{self.scale:.3f}, a x{self.scale * self.scale:.3f}), {used}, peak "
                    f"{self.peak_utilization:.0%} of capability")
        return f"trapezoid of {self.duration:.1f} s ({how}), as asked: {used}, peak {self.peak_utilization:.0%} of capability"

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
            "synchronized": self.synchronized,
            "max_speed_mps": self.max_speed,
            "start": list(self.trajectory.start),
            "goal": list(self.trajectory.goal),
        }


def _load_body(load: Sequence[float] | np.ndarray, psi: np.ndarray) -> np.ndarray:
    """The body-frame wrench (K, 3) that balances a world-frame load (Fx, Fy, Mz) at headings psi (K,):
    -R(psi)^T load."""
    c, s = np.cos(psi), np.sin(psi)
    return -np.column_stack([c * load[0] + s * load[1], -s * load[0] + c * load[1], np.full(len(psi), load[2])])


def _utilization(axes: Sequence[Trapezoid], mass: ArrayLike, drag: ArrayLike, attainable: AttainableSet,
                 n_samples: int, load: np.ndarray | None = None) -> float:
    T = max(ax.tf for ax in axes)
    if T == 0.0:
        if load is None:
            return 0.0
        lim0 = attainable.scale_limit(_load_body(load, np.array([axes[2].q0, axes[2].qf])))
        with np.errstate(divide="ignore"):
            return float(np.max(np.where(np.isinf(lim0), 0.0, 1.0 / lim0)))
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
    if load is not None:
        W = W + _load_body(load, P[:, 2])
    lim = attainable.scale_limit(W)
    with np.errstate(divide="ignore"):
        return float(np.max(np.where(np.isinf(lim), 0.0, 1.0 / lim)))


def plan_trajectory(
    start: ArrayLike,
    goal: ArrayLike,
    vmax: Iterable[float],
    amax: Iterable[float],
    *,
    mass: ArrayLike,
    drag: ArrayLike,
    attainable: AttainableSet,
    t0: float = 0.0,
    margin: float = 0.2,
    max_duration: float = 3600.0,
    workspace: Sequence[float] | None = None,
    n_samples: int = 200,
    sync: bool = True,
    load: ArrayLike | None = None,
    max_speed: float | None = None,
) -> Plan:
    """Plan start -> goal (poses [x, y, psi], psi in rad) with the trapezoid of eq (24).

    The wrench needed to follow the profile exactly (eq (19), `feedforward_wrench`, with the drag upper bound
    `drag` so the check is conservative) must stay inside the attainable set `attainable` (an
    `engine.grasp.AttainableSet`) with relative `margin` to spare for feedback. A feasible profile is returned as
    asked; an infeasible one is slowed by time scaling (V -> kV, a -> k^2 a, bisection on k); a goal that needs
    longer than `max_duration`, lies outside `workspace` ((xmin, xmax, ymin, ymax), m), or a swarm without force
    closure, raises Unreachable with the reason. `sync` True puts the barge's centre on the straight track line
    (heading timed to arrive with it), False plans each axis on its own as eq (24) writes it (see the module).
    `load`: the estimated world-frame environmental load (Fx N, Fy N, Mz N m; engine.controller's b_hat), counted
    in the demand along the path: a goal whose path cannot be held against it even at rest is refused with that
    reason.
    `max_speed` (m/s, straight track line only) caps the speed along the track; time scaling applies to it too.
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
    check_workspace(g, workspace)
    if not attainable.closure:
        raise Unreachable("the swarm has no force closure: some wrench directions cannot be produced at all")
    limit = 1.0 - margin

    if max_speed is not None and not (math.isfinite(max_speed) and max_speed > 0):
        raise Unreachable(f"speed limit must be a positive number of m/s, got {max_speed!r}")

    def axes_for(k: float) -> tuple[Trapezoid, Trapezoid, Trapezoid]:
        if sync:
            return straight_axes(s, g, [k * v for v in vmax], [k * k * a for a in amax],
                                 None if max_speed is None else k * max_speed)
        return independent_axes(s, g, [k * v for v in vmax], [k * k * a for a in amax])

    ld = None
    if load is not None:
        ld = np.asarray(load, dtype=float).reshape(3)
        if not np.any(ld):
            ld = None
    if ld is not None:
        hold = _utilization(axes_for(1e-9), mass, drag, attainable, n_samples, ld)
        if hold > limit:
            raise Unreachable(
                f"the swarm cannot hold this path against the present environment ({ld[0]:.2f} N, {ld[1]:.2f} N, "
                f"{ld[2]:.2f} N m, world frame): holding at rest needs {hold:.0%} of capability, above the "
                f"{limit:.0%} allowed")
    axes = axes_for(1.0)
    util = _utilization(axes, mass, drag, attainable, n_samples, ld)
    k = 1.0
    if util > limit:
        lo, hi = 0.0, 1.0  # feasible at lo (k -> 0 needs no wrench with closure), infeasible at hi
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if _utilization(axes_for(mid), mass, drag, attainable, n_samples, ld) <= limit:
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
        util = _utilization(axes, mass, drag, attainable, n_samples, ld)
    if max(ax.tf for ax in axes) > max_duration:
        raise Unreachable(f"the profile takes {max(ax.tf for ax in axes):.0f} s, longer than {max_duration:g} s")
    traj = Trajectory(float(t0), tuple(s.tolist()), (float(g[0]), float(g[1]), axes[2].qf), axes)
    # vmax and amax: three axes' limits (the axes above read three)
    return Plan(traj, cast("tuple[float, float, float]", tuple(k * v for v in vmax)),
                cast("tuple[float, float, float]", tuple(k * k * a for a in amax)), k, k < 1.0, util, bool(sync),
                None if max_speed is None else k * float(max_speed))
