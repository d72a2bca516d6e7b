"""Measurement and estimation as in Section VI: an overhead camera gives the pose (quantized to about
0.02 m/pixel, noisy, late); velocities come from a backward difference and a first-order low-pass filter.

Everything here is deterministic given its seed, and steps at the control period `dt` (no clocks).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .ops import SCALAR, Num, Ops, Vec
from .vessel import _vec

__all__ = ["PoseSensor", "VelocityEstimator", "measurement_law", "velocity_filter_law"]


def measurement_law(pose: Vec, noise: Vec | None,
                    noise_std: Vec, quantization: Num, ops: Ops = SCALAR) -> tuple:
    """What the camera reports for the (delayed) true pose: plus noise_std * noise (noise ~ N(0, 1) per
    component, or None for none), x and y quantized to multiples of `quantization` (0: none), heading wrapped.
    Floats (`ops.SCALAR`) or ndarrays of runs (`ops.ARRAY`, quantization per run)."""
    x, y, p = pose
    if noise is not None:
        x = x + noise_std[0] * noise[0]
        y = y + noise_std[1] * noise[1]
        p = p + noise_std[2] * noise[2]
    q = quantization
    on = q > 0.0
    qd = ops.select(on, q, 1.0)
    x = ops.select(on, q * ops.round(x / qd), x)
    y = ops.select(on, q * ops.round(y / qd), y)
    return x, y, ops.wrap(p)


def velocity_filter_law(prev: Vec | None, pose: Vec,
                        vw: Vec, a: Num, dt: float, ops: Ops = SCALAR) -> tuple:
    """One step of Section VI's estimator from the previous and this measured pose: backward difference
    (heading unwrapped), first-order low-pass vw += a (raw - vw), a = dt / (tau + dt), rotated into the body frame
    by the measured heading. Returns (new world-frame vw, body velocity [u, v, r]); `prev` None: no difference
    yet (vw unchanged)."""
    x, y, p = pose
    if prev is not None:
        px, py, pp = prev
        r0, r1, r2 = (x - px) / dt, (y - py) / dt, ops.wrap(p - pp) / dt
        vw = (vw[0] + a * (r0 - vw[0]), vw[1] + a * (r1 - vw[1]), vw[2] + a * (r2 - vw[2]))
    c, s = ops.cos(p), ops.sin(p)
    vx, vy, r = vw
    return vw, (c * vx + s * vy, -s * vx + c * vy, r)


class PoseSensor:
    """Pose measurements [x, y, psi]: quantization (m), Gaussian noise (m, m, rad), latency (s, whole ticks)."""

    def __init__(self, dt: float, quantization: float = 0.0, noise_std: ArrayLike = (0.0, 0.0, 0.0),
                 latency_s: float = 0.0, seed: int = 0) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"sensor: dt must be positive, got {dt!r}")
        if not (quantization >= 0 and math.isfinite(quantization)):
            raise ValueError(f"sensor.quantization: must be >= 0, got {quantization!r}")
        if not (latency_s >= 0 and math.isfinite(latency_s)):
            raise ValueError(f"sensor.latency_s: must be >= 0, got {latency_s!r}")
        self.quantization = float(quantization)
        self.noise_std = _vec("sensor.noise_std", noise_std, 3, nonneg=True)
        self.delay = int(round(latency_s / dt))
        self._buf = np.zeros((self.delay + 1, 3))  # ring buffer of true poses, preallocated
        self._k = 0
        self._rng = np.random.default_rng(seed)
        self._noisy = any(self.noise_std)

    @property
    def ideal(self) -> bool:
        return self.delay == 0 and self.quantization == 0.0 and not self._noisy

    def measure(self, pose: ArrayLike) -> tuple[float, float, float]:
        """Feed the true pose of this tick; returns the measurement the controller sees this tick."""
        n = self._buf.shape[0]
        if self._k == 0:
            self._buf[:] = pose  # before any history exists, the sensor reports the first pose
        self._buf[self._k % n] = pose
        x, y, p = self._buf[(self._k - self.delay) % n] if self._k >= self.delay else self._buf[0]
        self._k += 1
        e = self._rng.standard_normal(3) if self._noisy else None
        x, y, p = measurement_law((float(x), float(y), float(p)), e, self.noise_std, self.quantization)
        return float(x), float(y), p


class VelocityEstimator:
    """Body velocity from measured poses: backward difference (heading unwrapped), then a first-order
    low-pass with time constant tau (s), then rotated into the body frame by the measured heading."""

    def __init__(self, dt: float, tau: float = 0.5) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"estimator: dt must be positive, got {dt!r}")
        if not (tau >= 0 and math.isfinite(tau)):
            raise ValueError(f"estimator.tau: must be >= 0, got {tau!r}")
        self.dt = float(dt)
        self.tau = float(tau)
        self._a = self.dt / (self.tau + self.dt)
        self.reset()

    def reset(self, pose: Iterable[float] | None = None) -> None:
        self._prev = None if pose is None else tuple(float(a) for a in pose)
        self._vw = [0.0, 0.0, 0.0]  # filtered world-frame velocity dP/dt

    def update(self, pose: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
        """Feed this tick's measured pose; returns the estimated body velocity [u, v, r]."""
        x, y, p = pose
        vw, body = velocity_filter_law(self._prev, (x, y, p), self._vw, self._a, self.dt)
        self._vw = list(vw)
        self._prev = (x, y, p)
        return body

    @property
    def world_velocity(self) -> tuple[float, float, float]:
        vx, vy, vpsi = self._vw
        return (vx, vy, vpsi)
