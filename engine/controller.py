"""The adaptive tracking controller of Section III, eq (7)-(16), with the sign corrections of docs/paper-notes.md,
extended by an estimate of a slowly varying environmental load (current, wind).

    e_p  = R(psi)^T (P - P_d)              (heading error wrapped to (-pi, pi])
    e_nu = nu - R(psi)^T dP_d
    r    = e_nu + k_p e_p                                                       (8)
    u_net = Y(nu) Th_hat - M S(nu) (R^T dP_d - k_p e_p) + M R^T ddP_d - k_p M e_nu - e_p - k_r r
            - R(psi)^T b_hat                                                    (14')
    dTh_hat = -Gamma Y(nu)^T r, projected onto [0, Th_bar] per component                        (15)
    db_hat  = Gamma_b R(psi) r, projected onto [-b_bar, b_bar] per component                   (15b)

Y(nu) = diag(u, v, r), Th = [X_u, Y_v, N_r], S(nu) the skew matrix of the yaw rate. Gamma = I reproduces the
paper. With Gamma the Lyapunov function (17) becomes 1/2 e_p'e_p + 1/2 Th~' Gamma^-1 Th~ + 1/2 r'Mr and (18)
still holds. Regulation (Section VI) is tracking with dP_d = ddP_d = 0.

The environment estimate b_hat (16b)-(18b). The plant (engine.vessel) is M dnu + D (nu - nu_c) = tau +
R^T tau_w with a world current c (nu_c = [R^T c; 0]) and a world wind wrench tau_w. Written as a load,
M dnu = tau - D nu + R(psi)^T b, with the world-frame load

    b = R(psi) D [R(psi)^T c; 0] + tau_w    (N, N, N m; world force, moment about the centroid)          (16b)

which is constant while the heading is (and slowly varying as it turns, or as current and wind change). Let
b~ = b_hat - b. With u_net of (14'), the closed loop of (17) gains the term -R^T b~ on the right of M dr/dt, and
the Lyapunov function

    V = 1/2 e_p'e_p + 1/2 Th~' Gamma^-1 Th~ + 1/2 b~' Gamma_b^-1 b~ + 1/2 r'Mr                       (17b)

has, for constant b, dV/dt = (18) + b~' Gamma_b^-1 db_hat - r' R^T b~ = (18) + b~' (Gamma_b^-1 db_hat - R r).
The update law (15b), db_hat = Gamma_b R(psi) r, cancels the new term, so dV/dt = -k_p e_p'e_p - k_r r'r as in
(18): e_p, r -> 0 and b_hat stays bounded; at rest with the errors gone, M dr/dt = 0 leaves R^T b~ = 0 up to
the drag error Y(nu) Th~ (which vanishes at rest too): b_hat -> b, the load that (15) alone could not see (its
regressor Y(nu) is zero at rest, so a steady load was balanced only by a standing position error e_p = -R^T b /
(1 + k_p k_r)). The projection onto the box |b_hat_i| <= b_bar_i (a diagonal Gamma_b: componentwise clipping) is
the standard parameter projection: it never increases V while the true load lies inside the box. Linearized
about rest (one axis, mass m, drag known) the loop is m s^3 + (m k_p + k_r) s^2 + (1 + k_p k_r + g) s + g k_p,
Hurwitz for every g = Gamma_b > 0 (Routh: (m k_p + k_r)(1 + k_p k_r + g) > m k_p g), so the gain sets only how
fast the load is learned, never stability of the nominal loop (kg/s^2 units; 1 suits the paper's scales).

Gamma_b = 0 switches the estimate off: b_hat stays 0 and (14') is (14) exactly, bit for bit (the shipped
paper-sim and paper-experiment scenarios set `gamma_bias = [0, 0, 0]` for that reason: the paper's tank had no
current or wind, and with the estimate on the transients would differ from the paper's figures, since b_hat is
driven by r during every transient, load or not, and returns to 0 only after it; scenarios that omit
`gamma_bias`, and live fleets, have it on).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from .ops import SCALAR, Num, Ops, Vec
from .vessel import _vec

__all__ = [
    "AdaptiveController",
    "ControllerOutput",
    "adaptation_law",
    "bias_law",
    "control_law",
    "feedforward_wrench",
    "load_to_body",
]


def control_law(
    pose: Vec,
    nu: Vec,
    pose_d: Vec,
    dpose_d: Vec,
    ddpose_d: Vec,
    mass: Vec,
    kp: Num,
    kr: Num,
    th: Vec,
    ops: Ops = SCALAR,
    bias: Vec | None = None,
) -> tuple[tuple[Num, Num, Num], tuple[Num, Num, Num], tuple[Num, Num, Num]]:
    """Eq (14'): (u_net, r, e_p), each three components, for floats (`ops.SCALAR`) or ndarrays of runs
    (`ops.ARRAY`, any parameter a per-run array or a float). `bias`: the world-frame load estimate b_hat
    (three components), subtracted as R(psi)^T b_hat; None: eq (14) of the paper, no term at all."""
    x, y, psi = pose
    u, v, w = nu
    xd, yd, psid = pose_d
    dxd, dyd, dpsid = dpose_d
    axd, ayd, apsid = ddpose_d
    m0, m1, m2 = mass
    c, s = ops.cos(psi), ops.sin(psi)
    ex, ey = x - xd, y - yd
    ep0, ep1, ep2 = c * ex + s * ey, -s * ex + c * ey, ops.wrap(psi - psid)
    vd0, vd1, vd2 = c * dxd + s * dyd, -s * dxd + c * dyd, dpsid   # R^T dP_d
    ad0, ad1, ad2 = c * axd + s * ayd, -s * axd + c * ayd, apsid   # R^T ddP_d
    en0, en1, en2 = u - vd0, v - vd1, w - vd2
    r0, r1, r2 = en0 + kp * ep0, en1 + kp * ep1, en2 + kp * ep2
    a0, a1 = vd0 - kp * ep0, vd1 - kp * ep1                          # S(nu) a = [-w a1, w a0, 0]
    f0 = u * th[0] + m0 * w * a1 + m0 * ad0 - kp * m0 * en0 - ep0 - kr * r0
    f1 = v * th[1] - m1 * w * a0 + m1 * ad1 - kp * m1 * en1 - ep1 - kr * r1
    f2 = w * th[2] + m2 * ad2 - kp * m2 * en2 - ep2 - kr * r2
    if bias is not None:
        bx, by, bn = bias
        f0 = f0 - (c * bx + s * by)
        f1 = f1 - (-s * bx + c * by)
        f2 = f2 - bn
    return (f0, f1, f2), (r0, r1, r2), (ep0, ep1, ep2)


def adaptation_law(th: Vec, nu: Vec, r: Vec,
                   gamma: Vec, th_max: Vec, dt: float,
                   ops: Ops = SCALAR) -> tuple:
    """Eq (15) over one control period (explicit Euler); clipping is the projection onto [0, Th_bar].
    Returns the new three components of Th_hat."""
    clip = ops.clip
    return (clip(th[0] - dt * gamma[0] * nu[0] * r[0], 0.0, th_max[0]),
            clip(th[1] - dt * gamma[1] * nu[1] * r[1], 0.0, th_max[1]),
            clip(th[2] - dt * gamma[2] * nu[2] * r[2], 0.0, th_max[2]))


def bias_law(b: Vec, psi: Num, r: Vec,
             gamma_b: Vec, b_max: Vec, dt: float,
             ops: Ops = SCALAR) -> tuple:
    """Eq (15b) over one control period (explicit Euler): b_hat += dt Gamma_b R(psi) r, clipped to the box
    [-b_bar, b_bar] (the projection). Returns the new three components of b_hat (world frame)."""
    c, s = ops.cos(psi), ops.sin(psi)
    clip = ops.clip
    return (clip(b[0] + dt * gamma_b[0] * (c * r[0] - s * r[1]), -b_max[0], b_max[0]),
            clip(b[1] + dt * gamma_b[1] * (s * r[0] + c * r[1]), -b_max[1], b_max[1]),
            clip(b[2] + dt * gamma_b[2] * r[2], -b_max[2], b_max[2]))


def load_to_body(load: Sequence[float] | np.ndarray, psi: float) -> tuple[float, float, float]:
    """A world-frame load (Fx, Fy, Mz) in the body frame: R(psi)^T load."""
    c, s = math.cos(psi), math.sin(psi)
    return (c * load[0] + s * load[1], -s * load[0] + c * load[1], float(load[2]))


@dataclass(frozen=True)
class ControllerOutput:
    u_net: tuple[float, float, float]
    e_p: tuple[float, float, float]
    r: tuple[float, float, float]


class AdaptiveController:
    """Eq (14)-(15) (`control_law`, `adaptation_law`) on floats: it runs once per tick in the loop's hot path."""

    kp: float
    kr: float
    gamma: tuple[float, ...]
    gamma_bias: tuple[float, ...]
    bias_on: bool

    def __init__(self, mass: ArrayLike, kp: float, kr: float, drag_initial: ArrayLike, drag_max: ArrayLike,
                 gamma: ArrayLike = (1.0, 1.0, 1.0), gamma_bias: ArrayLike = (0.0, 0.0, 0.0),
                 bias_max: ArrayLike = (math.inf, math.inf, math.inf)) -> None:
        self.mass = _vec("controller.mass", mass, 3, positive=True)
        self.set_gains(kp=kp, kr=kr, gamma=gamma, gamma_bias=gamma_bias)
        self.b_hat = [0.0, 0.0, 0.0]
        self.set_bias_max(bias_max)
        self._psi = 0.0
        self.drag_max = _vec("controller.drag_max", drag_max, 3, nonneg=True)
        th0 = _vec("controller.drag_initial", drag_initial, 3, nonneg=True)
        if any(a > b for a, b in zip(th0, self.drag_max)):
            raise ValueError(f"controller.drag_initial: {list(th0)} must lie within [0, drag_max = {list(self.drag_max)}]")
        self.th_hat = list(th0)
        self._r = (0.0, 0.0, 0.0)
        self._nu: tuple[float, ...] = (0.0, 0.0, 0.0)
        self.projected: tuple[int, int, int] = (0, 0, 0)


    def set_bias_max(self, bias_max: ArrayLike) -> None:
        """The projection bound of b_hat (N, N, N m); the estimate is clipped into a smaller one at once (the
        projection of (15b) keeps |b_hat_i| <= b_bar_i at all times)."""
        bm = np.asarray(bias_max, dtype=float).reshape(-1)
        if bm.size != 3 or np.any(np.isnan(bm)) or np.any(bm < 0):
            raise ValueError(f"controller.bias_max: expected 3 numbers >= 0, got {bm.tolist()}")
        self.bias_max = tuple(float(a) for a in bm)
        self.b_hat[:] = [min(max(b, -m), m) for b, m in zip(self.b_hat, self.bias_max)]
    def set_gains(self, kp: float | None = None, kr: float | None = None, gamma: ArrayLike | None = None,
                  gamma_bias: ArrayLike | None = None) -> None:
        """Change gains (validated; nothing changes if any is bad)."""
        kp_ = self.kp if kp is None else float(kp)
        kr_ = self.kr if kr is None else float(kr)
        for name, g in (("controller.kp", kp_), ("controller.kr", kr_)):
            if not (math.isfinite(g) and g > 0):
                raise ValueError(f"{name}: must be a positive number, got {g!r}")
        gm = self.gamma if gamma is None else _vec("controller.gamma", gamma, 3, nonneg=True)
        gb = self.gamma_bias if gamma_bias is None else _vec("controller.gamma_bias", gamma_bias, 3, nonneg=True)
        self.kp, self.kr, self.gamma, self.gamma_bias = kp_, kr_, gm, gb
        self.bias_on = any(gb)

    def reset_estimate(self, drag_initial: ArrayLike) -> None:
        th0 = _vec("controller.drag_initial", drag_initial, 3, nonneg=True)
        self.th_hat = [min(a, b) for a, b in zip(th0, self.drag_max)]
        self.projected = (0, 0, 0)
        self.b_hat = [0.0, 0.0, 0.0]

    def control(self, pose: Sequence[float] | np.ndarray, nu: Sequence[float] | np.ndarray,
                pose_d: Sequence[float] | np.ndarray, dpose_d: Sequence[float] | np.ndarray,
                ddpose_d: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
        """u_net of eq (14) (body-frame wrench [Fx, Fy, Mz]); remembers r and nu for `adapt`."""
        # On floats (ops.SCALAR) the law gives floats.
        f, self._r, self._ep = cast("tuple[tuple[float, float, float], ...]", control_law(
            pose, nu, pose_d, dpose_d, ddpose_d, self.mass, self.kp, self.kr, self.th_hat,
            bias=self.b_hat if self.bias_on else None))
        self._nu = tuple(nu)
        self._psi = pose[2]
        return f

    def adapt(self, dt: float) -> None:
        """Eq (15) over one control period (explicit Euler); clipping is the projection onto [0, Th_bar].
        `projected` says, per component, whether the projection held the estimate this period: +1 at Th_bar
        (the law wanted more), -1 at 0 (it wanted less), 0 free (the console's "estimate at its bound" alarm)."""
        th, nu, r, g, top = self.th_hat, self._nu, self._r, self.gamma, self.drag_max
        new = adaptation_law(th, nu, r, g, top, dt)
        if 0.0 < new[0] < top[0] and 0.0 < new[1] < top[1] and 0.0 < new[2] < top[2]:
            self.projected = (0, 0, 0)   # the usual tick: every estimate free (the hot path: no more work)
        else:                            # held only where the law's unclipped step left [0, Th_bar]
            raw = [th[i] - dt * g[i] * nu[i] * r[i] for i in range(3)]
            side = [1 if raw[i] > top[i] else -1 if raw[i] < 0.0 else 0 for i in range(3)]
            self.projected = (side[0], side[1], side[2])
        self.th_hat[:] = new
        if self.bias_on:
            self.b_hat[:] = bias_law(self.b_hat, self._psi, self._r, self.gamma_bias, self.bias_max, dt)

    @property
    def load_estimate(self) -> tuple[float, float, float]:
        """b_hat: the estimated world-frame environmental load on the barge (Fx N, Fy N, Mz N m)."""
        return (self.b_hat[0], self.b_hat[1], self.b_hat[2])

    @property
    def last_error(self) -> tuple[float, float, float]:
        """e_p of the last `control` call (body frame; heading wrapped)."""
        return getattr(self, "_ep", (0.0, 0.0, 0.0))


def feedforward_wrench(mass: ArrayLike, drag: ArrayLike, psi_d: ArrayLike, dP_d: ArrayLike,
                       ddP_d: ArrayLike) -> np.ndarray:
    """The wrench needed to follow a reference exactly (zero error), eq (19) without the bounds.

    u_ff = D nu_d - M S(nu_d) nu_d + M R(psi_d)^T ddP_d with nu_d = R(psi_d)^T dP_d. Vectorized over rows:
    psi_d (K,), dP_d and ddP_d (K, 3); returns (K, 3).
    """
    m = np.asarray(mass, dtype=float)
    d = np.asarray(drag, dtype=float)
    psi = np.asarray(psi_d, dtype=float)
    dP = np.atleast_2d(dP_d)
    ddP = np.atleast_2d(ddP_d)
    c, s = np.cos(psi), np.sin(psi)
    nu = np.column_stack([c * dP[:, 0] + s * dP[:, 1], -s * dP[:, 0] + c * dP[:, 1], dP[:, 2]])
    acc = np.column_stack([c * ddP[:, 0] + s * ddP[:, 1], -s * ddP[:, 0] + c * ddP[:, 1], ddP[:, 2]])
    snu = np.column_stack([-nu[:, 2] * nu[:, 1], nu[:, 2] * nu[:, 0], np.zeros(len(nu))])
    return d * nu - m * snu + m * acc
