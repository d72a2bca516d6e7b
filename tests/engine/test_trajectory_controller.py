"""Trapezoid (24) against closed forms; the controller (14)-(15) against the Lyapunov argument (17)-(18)."""

import math

import numpy as np
import pytest

from engine import AdaptiveController, Trapezoid, Vessel, feedforward_wrench, wrap_angle
from engine.trajectory import synchronized_axes

pytestmark = pytest.mark.unit


def test_paper_trapezoid_times():
    ax = Trapezoid(0.0, 100.0, 1.0, 0.1)
    assert ax.tb == pytest.approx(10.0) and ax.tf == pytest.approx(110.0)  # docs/paper-notes.md: t_b = 10 s, t_f = 110 s
    # Eq (24) piecewise, written out independently.
    for t in np.linspace(0, 110, 221):
        if t <= 10:
            x = 0.05 * t * t
        elif t <= 100:
            x = (100 + 0 - 1.0 * 110) / 2 + 1.0 * t
        else:
            x = 100 - 0.1 * 110**2 / 2 + 0.1 * 110 * t - 0.05 * t * t
        assert ax.sample(t)[0] == pytest.approx(x, abs=1e-9)


def test_trapezoid_derivatives_are_consistent():
    for q0, qf, v, a in [(0, 100, 1, 0.1), (5, -3, 2, 0.5), (0, 0.5, 1, 0.1)]:
        ax = Trapezoid(q0, qf, v, a)
        t = np.linspace(-1, ax.tf + 1, 4001)
        q, dq, ddq = ax.sample_array(t)
        np.testing.assert_allclose(np.gradient(q, t)[5:-5], dq[5:-5], atol=2 * a * (t[1] - t[0]) + 1e-9)
        assert q[0] == q0 and q[-1] == pytest.approx(qf)
        assert np.max(np.abs(dq)) <= v + 1e-12 and np.max(np.abs(ddq)) <= a + 1e-12
        for tt in t[::97]:
            np.testing.assert_allclose(ax.sample(tt), [x[np.searchsorted(t, tt)] for x in (q, dq, ddq)], atol=1e-12)


def test_triangular_case():
    ax = Trapezoid(0.0, 2.0, 1.0, 0.1)  # d = 2 < V^2/a = 10: never reaches V
    assert ax.v == pytest.approx(math.sqrt(0.2))
    assert ax.tf == pytest.approx(2 * math.sqrt(2.0 / 0.1))
    assert ax.sample(ax.tf / 2)[0] == pytest.approx(1.0)


def test_axes_arrive_together_short_way_round():
    axes = synchronized_axes((0, 0, math.radians(170)), (10, 100, math.radians(-170)), (1, 1, 0.1), (0.1, 0.1, 0.0175))
    tf = [a.tf for a in axes]
    assert tf[0] == pytest.approx(tf[1]) == pytest.approx(tf[2]) == pytest.approx(110.0)
    assert axes[2].qf - axes[2].q0 == pytest.approx(math.radians(20))  # through 180 deg, not back round
    for a in axes:
        assert abs(a.sample(a.tf)[0] - a.qf) < 1e-12


def _closed_loop(kp, kr, gamma, th0, th_true, steps=4000, dt=0.005, track=True):
    """Continuous plant, controller sampled finely: V of (17) must (nearly) never increase."""
    M = (19.0, 35.2, 4.2)
    ves = Vessel(M, th_true)
    ctl = AdaptiveController(M, kp, kr, th0, (20, 40, 5), gamma)
    s = (1.0, -0.5, 0.4, 0.0, 0.0, 0.0)
    Vs = []
    for k in range(steps):
        t = k * dt
        if track:
            pd, dpd, ddpd = (0.5 * t, 0.2 * t, 0.05 * t), (0.5, 0.2, 0.05), (0, 0, 0)
        else:
            pd, dpd, ddpd = (0, 0, 0), (0, 0, 0), (0, 0, 0)
        w = ctl.control(s[:3], s[3:], pd, dpd, ddpd)
        ep, r = np.array(ctl.last_error), np.array(ctl._r)
        thtil = np.array(th_true) - np.array(ctl.th_hat)
        g = np.array(gamma)
        Vs.append(0.5 * ep @ ep + 0.5 * np.sum(thtil**2 / g) + 0.5 * r @ (np.array(M) * r))
        ctl.adapt(dt)
        s = ves.step_tuple(s, w, dt)
    return np.array(Vs), s, ctl


@pytest.mark.parametrize("gamma", [(1, 1, 1), (5, 3, 2)])
def test_lyapunov_function_decreases(gamma):
    V, _s, ctl = _closed_loop(10.0, 2.0, gamma, (0, 0, 0), (4, 10, 1), steps=20000)
    # (18): V never increases (discrete-time sampling allows tiny increases only) ...
    assert np.max(np.diff(V)) < 1e-3 * V[0]
    # ... and the tracking error and r go to zero (the estimate error need not: (15) does not identify).
    assert np.linalg.norm(ctl.last_error) < 0.02 * math.hypot(1.0, 0.5) and np.linalg.norm(ctl._r) < 0.2
    assert V[-1] < V[0]


def test_regulation_converges_with_unknown_drag():
    _V, s, _ctl = _closed_loop(0.3, 0.5, (1, 1, 1), (0.05, 1.5, 0.15), (4, 10, 1), steps=24000, track=False)
    assert math.hypot(s[0], s[1]) < 0.01 and abs(wrap_angle(s[2])) < 0.01


def test_control_with_exact_model_and_zero_error_is_feedforward():
    M, D = (19.0, 35.2, 4.2), (4.0, 10.0, 1.0)
    ctl = AdaptiveController(M, 10, 2, D, (10, 25, 3))
    rng = np.random.default_rng(0)
    for _ in range(20):
        psi = rng.uniform(-3, 3)
        dP, ddP = rng.normal(size=3), rng.normal(size=3)
        c, s = math.cos(psi), math.sin(psi)
        nu = (c * dP[0] + s * dP[1], -s * dP[0] + c * dP[1], dP[2])
        w = ctl.control((1, 2, psi), nu, (1, 2, psi), tuple(dP), tuple(ddP))
        np.testing.assert_allclose(w, feedforward_wrench(M, D, [psi], [dP], [ddP])[0], atol=1e-12)


def test_feedforward_matches_vessel_dynamics():
    """Following P_d(t) exactly needs the wrench that makes the vessel's own dynamics produce ddP_d."""
    M, D = (19.0, 35.2, 4.2), (4.0, 10.0, 1.0)
    ves = Vessel(M, D)
    rng = np.random.default_rng(1)
    for _ in range(10):
        psi, dP, ddP = rng.uniform(-3, 3), rng.normal(size=3), rng.normal(size=3)
        c, s = math.cos(psi), math.sin(psi)
        nu = np.array([c * dP[0] + s * dP[1], -s * dP[0] + c * dP[1], dP[2]])
        tau = feedforward_wrench(M, D, [psi], [dP], [ddP])[0]
        _dpose, dnu = ves.dynamics((0, 0, psi), nu, tau)
        # d/dt (R nu) = R (dnu + S(r) nu) must equal ddP.
        S = np.array([[0, -nu[2], 0], [nu[2], 0, 0], [0, 0, 0]])
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        np.testing.assert_allclose(R @ (dnu + S @ nu), ddP, atol=1e-12)


def test_projection_keeps_estimates_in_bounds():
    ctl = AdaptiveController((1, 1, 1), 1, 1, (0.5, 0.5, 0.5), (1, 1, 1), gamma=(100, 100, 100))
    for sgn in (1, -1):
        for _ in range(100):
            ctl.control((0, 0, 0), (sgn, sgn, sgn), (-sgn, -sgn, -sgn), (0, 0, 0), (0, 0, 0))
            ctl.adapt(0.1)
            assert all(0.0 <= a <= 1.0 for a in ctl.th_hat)
    assert ctl.th_hat == [1.0, 1.0, 1.0] or ctl.th_hat == [0.0, 0.0, 0.0]


def test_bad_gains_rejected_and_state_unchanged():
    ctl = AdaptiveController((1, 1, 1), 1, 2, (0, 0, 0), (1, 1, 1))
    for kw in (dict(kp=-1), dict(kr=float("nan")), dict(gamma=(1, -1, 1))):
        with pytest.raises(ValueError, match="controller"):
            ctl.set_gains(**kw)
        assert (ctl.kp, ctl.kr, ctl.gamma) == (1.0, 2.0, (1.0, 1.0, 1.0))


def test_projected_says_where_the_projection_held_the_estimate():
    """`projected` per component: +1 where eq (15)'s unclipped Euler step went above Th_bar, -1 below 0, 0 free;
    checked against that step computed here, over random states that land free, at and beyond both bounds."""
    rng = np.random.default_rng(7)
    M, top, gamma, dt = (19.0, 35.2, 4.2), (20.0, 40.0, 5.0), (3.0, 2.0, 1.5), 0.02
    seen = set()
    for _ in range(3000):
        th0 = tuple(float(v) for v in rng.choice([0.0, 1.0], 3) * rng.uniform(0, 1, 3) * top)
        ctl = AdaptiveController(M, 10.0, 2.0, th0, top, gamma)
        pose, nu = tuple(rng.normal(0, 2, 3)), tuple(rng.normal(0, 40, 3))
        ctl.control(pose, nu, (0, 0, 0), (0, 0, 0), (0, 0, 0))
        r = ctl._r
        raw = [th0[i] - dt * gamma[i] * nu[i] * r[i] for i in range(3)]
        ctl.adapt(dt)
        want = tuple(1 if raw[i] > top[i] else -1 if raw[i] < 0.0 else 0 for i in range(3))
        assert ctl.projected == want, (th0, nu, raw)
        assert ctl.th_hat == pytest.approx([min(max(v, 0.0), t) for v, t in zip(raw, top)], abs=1e-12)
        seen.update(want)
    assert seen == {-1, 0, 1}
