"""Planar 3-DOF low-speed vessel model, eq (1)-(3) of the paper.

    dP/dt = R(psi) nu,        M dnu/dt + D (nu - nu_c) = tau + R(psi)^T tau_wind

P = [x, y, psi] in the world (inertial) frame, nu = [u, v, r] in the body frame. M (rigid body plus added
mass) and D (linear drag) are diagonal as in the paper. The optional disturbances are a constant current
(world-frame water velocity, so drag acts on the velocity relative to the water) and a constant wind wrench
(world-frame force, moment about the centroid).

The law is written once (`vessel_rates`, `rk4_step`) over the components of the state: floats for a single run
(scalar Python on purpose: for three degrees of freedom it is several times faster than NumPy calls on length-3
arrays, and one control step must stay within tens of microseconds), ndarrays of runs for engine.batch (see
engine.ops).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from .ops import SCALAR, Num, Ops, Vec, wrap_angle

__all__ = ["Vessel", "rk4_step", "rotation", "vessel_rates", "wrap_angle"]

State = tuple[Num, Num, Num, Num, Num, Num]
"""Six components (x, y, psi, u, v, r): floats, or ndarrays of runs."""


def vessel_rates(x: Num, y: Num, psi: Num, u: Num, v: Num, r: Num, tx: Num, ty: Num, tn: Num, k: Sequence[Num],
                 ops: Ops = SCALAR) -> State:
    """Eq (1)-(3): (dx, dy, dpsi, du, dv, dr) for the state, the body wrench tau = (tx, ty, tn) and the
    parameters k = (m0, m1, m2, d0, d1, d2, cx, cy, wx, wy, wn, has_current, has_wind) (mass, drag, world
    current, world wind force and moment; the flags False when those are exactly zero, which skips adding exact
    zeros). Floats with `ops.SCALAR`, ndarrays (one entry per run) with `ops.ARRAY`."""
    m0, m1, m2, d0, d1, d2, cx, cy, wx, wy, wn, has_current, has_wind = k
    c, s = ops.cos(psi), ops.sin(psi)
    # Body-frame water velocity and wind force.
    if has_current:
        ur = u - (c * cx + s * cy)
        vr = v - (-s * cx + c * cy)
    else:
        ur, vr = u, v
    if has_wind:
        fx = tx + c * wx + s * wy
        fy = ty - s * wx + c * wy
        fn = tn + wn
    else:
        fx, fy, fn = tx, ty, tn
    return (
        c * u - s * v,
        s * u + c * v,
        r,
        (fx - d0 * ur) / m0,
        (fy - d1 * vr) / m1,
        (fn - d2 * r) / m2,
    )


def rk4_step(state: State | np.ndarray, tau: Vec, dt: float, k: Sequence[Num],
             ops: Ops = SCALAR) -> State:
    """One classical RK4 step of `vessel_rates` with tau held (zero-order hold): state and tau are sequences of
    6 and 3 components (floats, or ndarrays of runs), returns the new 6 components (a tuple of floats; with
    `ops.ARRAY`, a (6, R) array)."""
    f, each = vessel_rates, ops.each
    tx, ty, tn = tau
    h = 0.5 * dt
    w = dt / 6.0
    x, y, psi, u, v, r = state
    k1 = f(x, y, psi, u, v, r, tx, ty, tn, k, ops)
    s2: State = each(lambda a, b: a + h * b, state, k1)  # six components in, six out
    k2 = f(*s2, tx, ty, tn, k, ops)
    s3: State = each(lambda a, b: a + h * b, state, k2)
    k3 = f(*s3, tx, ty, tn, k, ops)
    s4: State = each(lambda a, b: a + dt * b, state, k3)
    k4 = f(*s4, tx, ty, tn, k, ops)
    return cast(State, each(lambda a, b1, b2, b3, b4: a + w * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
                            state, k1, k2, k3, k4))


def rotation(psi: float) -> np.ndarray:
    """R(psi) of eq (3): body frame -> world frame."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _vec(name: str, value: ArrayLike, n: int, *, positive: bool = False, nonneg: bool = False) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} numbers, got {value!r}") from None
    if arr.size != n:
        raise ValueError(f"{name}: expected {n} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name}: must be > 0, got {arr.tolist()}")
    if nonneg and np.any(arr < 0):
        raise ValueError(f"{name}: must be >= 0, got {arr.tolist()}")
    return tuple(float(a) for a in arr)


@dataclass(frozen=True)
class Vessel:
    """The barge: M = diag(mass) (kg, kg, kg m^2), D = diag(drag) (N s/m, N s/m, N m s)."""

    mass: tuple[float, float, float]
    drag: tuple[float, float, float]
    current: tuple[float, float] = (0.0, 0.0)
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _k: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _vec("vessel.mass", self.mass, 3, positive=True))
        object.__setattr__(self, "drag", _vec("vessel.drag", self.drag, 3, nonneg=True))
        object.__setattr__(self, "current", _vec("vessel.current", self.current, 2))
        object.__setattr__(self, "wind", _vec("vessel.wind", self.wind, 3))
        object.__setattr__(self, "_k", self.mass + self.drag + self.current + self.wind
                           + (any(self.current), any(self.wind)))

    @property
    def M(self) -> np.ndarray:
        return np.diag(self.mass)

    @property
    def D(self) -> np.ndarray:
        return np.diag(self.drag)

    def dynamics(self, pose: Iterable[float], nu: Iterable[float],
                 tau: Iterable[float]) -> tuple[np.ndarray, np.ndarray]:
        """(dP/dt, dnu/dt) for pose [x, y, psi], body velocity nu and body wrench tau = [Fx, Fy, Mz]."""
        x, y, psi = map(float, pose)
        u, v, r = map(float, nu)
        tx, ty, tn = map(float, tau)
        d = vessel_rates(x, y, psi, u, v, r, tx, ty, tn, self._k)
        return np.array(d[:3]), np.array(d[3:])

    def step(self, pose: Iterable[float], nu: Iterable[float], tau: Iterable[float],
             dt: float) -> tuple[np.ndarray, np.ndarray]:
        """One classical RK4 step of length dt (s) with tau held constant (zero-order hold)."""
        x = self.step_tuple(tuple(map(float, pose)) + tuple(map(float, nu)), tuple(map(float, tau)), dt)
        return np.array(x[:3]), np.array(x[3:])

    def step_tuple(self, state: tuple, tau: tuple, dt: float) -> tuple:
        """RK4 on a plain 6-tuple (x, y, psi, u, v, r): the allocation-free form the loops use."""
        return rk4_step(state, tau, dt, self._k)

    def load(self, psi: float) -> tuple[float, float, float]:
        """The world-frame load (Fx N, Fy N, Mz N m) the current and the wind put on the barge at rest at heading
        psi: R(psi) D [R(psi)^T c; 0] + tau_w (what the controller's b_hat of (15b) estimates)."""
        c, s = math.cos(psi), math.sin(psi)
        cx, cy = self.current
        bu = self.drag[0] * (c * cx + s * cy)
        bv = self.drag[1] * (-s * cx + c * cy)
        return (c * bu - s * bv + self.wind[0], s * bu + c * bv + self.wind[1], self.wind[2])

    @property
    def params(self) -> tuple:
        """The parameter tuple k of `vessel_rates`: mass, drag, current, wind."""
        return self._k
