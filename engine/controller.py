"""The adaptive tracking controller of Section III, eq (7)-(16), with the sign corrections of docs/paper-notes.md.

    e_p  = R(psi)^T (P - P_d)              (heading error wrapped to (-pi, pi])
    e_nu = nu - R(psi)^T dP_d
    r    = e_nu + k_p e_p                                                       (8)
    u_net = Y(nu) Th_hat - M S(nu) (R^T dP_d - k_p e_p) + M R^T ddP_d - k_p M e_nu - e_p - k_r r   (14)
    dTh_hat = -Gamma Y(nu)^T r, projected onto [0, Th_bar] per component                        (15)

Y(nu) = diag(u, v, r), Th = [X_u, Y_v, N_r], S(nu) the skew matrix of the yaw rate. Gamma = I reproduces the
paper. With Gamma the Lyapunov function (17) becomes 1/2 e_p'e_p + 1/2 Th~' Gamma^-1 Th~ + 1/2 r'Mr and (18)
still holds. Regulation (Section VI) is tracking with dP_d = ddP_d = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .ops import SCALAR, Ops
from .vessel import _vec

__all__ = ["AdaptiveController", "ControllerOutput", "feedforward_wrench", "control_law", "adaptation_law"]


def control_law(pose, nu, pose_d, dpose_d, ddpose_d, mass, kp, kr, th, ops: Ops = SCALAR):
    """Eq (14): (u_net, r, e_p), each three components, for floats (`ops.SCALAR`) or ndarrays of runs
    (`ops.ARRAY`, any parameter a per-run array or a float)."""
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
    return (f0, f1, f2), (r0, r1, r2), (ep0, ep1, ep2)


def adaptation_law(th, nu, r, gamma, th_max, dt: float, ops: Ops = SCALAR) -> tuple:
    """Eq (15) over one control period (explicit Euler); clipping is the projection onto [0, Th_bar].
    Returns the new three components of Th_hat."""
    clip = ops.clip
    return (clip(th[0] - dt * gamma[0] * nu[0] * r[0], 0.0, th_max[0]),
            clip(th[1] - dt * gamma[1] * nu[1] * r[1], 0.0, th_max[1]),
            clip(th[2] - dt * gamma[2] * nu[2] * r[2], 0.0, th_max[2]))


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

    def __init__(self, mass, kp: float, kr: float, drag_initial, drag_max, gamma=(1.0, 1.0, 1.0)) -> None:
        self.mass = _vec("controller.mass", mass, 3, positive=True)
        self.set_gains(kp=kp, kr=kr, gamma=gamma)
        self.drag_max = _vec("controller.drag_max", drag_max, 3, nonneg=True)
        th0 = _vec("controller.drag_initial", drag_initial, 3, nonneg=True)
        if any(a > b for a, b in zip(th0, self.drag_max)):
            raise ValueError(f"controller.drag_initial: {list(th0)} must lie within [0, drag_max = {list(self.drag_max)}]")
        self.th_hat = list(th0)
        self._r = (0.0, 0.0, 0.0)
        self._nu = (0.0, 0.0, 0.0)
        self.projected: tuple[int, int, int] = (0, 0, 0)

    def set_gains(self, kp: float | None = None, kr: float | None = None, gamma=None) -> None:
        """Change gains (validated; nothing changes if any is bad)."""
        kp_ = self.kp if kp is None else float(kp)
        kr_ = self.kr if kr is None else float(kr)
        for name, g in (("controller.kp", kp_), ("controller.kr", kr_)):
            if not (math.isfinite(g) and g > 0):
                raise ValueError(f"{name}: must be a positive number, got {g!r}")
        gm = self.gamma if gamma is None else _vec("controller.gamma", gamma, 3, nonneg=True)
        self.kp, self.kr, self.gamma = kp_, kr_, gm

    def reset_estimate(self, drag_initial) -> None:
        th0 = _vec("controller.drag_initial", drag_initial, 3, nonneg=True)
        self.th_hat = [min(a, b) for a, b in zip(th0, self.drag_max)]
        self.projected = (0, 0, 0)

    def control(self, pose, nu, pose_d, dpose_d, ddpose_d) -> tuple[float, float, float]:
        """u_net of eq (14) (body-frame wrench [Fx, Fy, Mz]); remembers r and nu for `adapt`."""
        f, self._r, self._ep = control_law(pose, nu, pose_d, dpose_d, ddpose_d, self.mass, self.kp, self.kr,
                                           self.th_hat)
        self._nu = tuple(nu)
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

    @property
    def last_error(self) -> tuple[float, float, float]:
        """e_p of the last `control` call (body frame; heading wrapped)."""
        return getattr(self, "_ep", (0.0, 0.0, 0.0))


def feedforward_wrench(mass, drag, psi_d, dP_d, ddP_d) -> np.ndarray:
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
