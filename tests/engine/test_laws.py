"""Each law is written once (engine.ops): its array form, one column per run, agrees with its float form.

These are the laws engine.batch steps; test_batch.py checks whole runs, these check each law alone on random
inputs, against the float form and (where there is one) a closed form or scipy."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from engine import AdaptiveController, AttainableSet, PoseSensor, Trapezoid, VelocityEstimator, load_scenario
from engine.allocation import CommutationAllocator, allocate, commutation_thrusts
from engine.allocation.base import tikhonov_eps
from engine.allocation.dual_newton import BatchedDualNewton, solve_dual_newton
from engine.controller import adaptation_law, control_law
from engine.estimation import measurement_law, velocity_filter_law
from engine.grasp import AttainableStack
from engine.ops import ARRAY, wrap_angle, wrap_angles
from engine.trajectory import Unreachable, check_workspace, sample_trapezoids
from engine.vessel import Vessel, rk4_step, vessel_rates

pytestmark = pytest.mark.unit

RNG = np.random.default_rng(11)
R = 40


def test_wrap_angles_is_wrap_angle_elementwise():
    a = np.concatenate([RNG.uniform(-50, 50, 200), [math.pi, -math.pi, 0.0, 3 * math.pi]])
    assert np.array_equal(wrap_angles(a), np.array([wrap_angle(float(x)) for x in a]))


def test_vessel_rates_and_rk4_array_form_match_the_float_form_and_scipy():
    vs = [Vessel(tuple(RNG.uniform(50, 300, 3)), tuple(RNG.uniform(1, 50, 3)), tuple(RNG.normal(0, 0.2, 2)),
                 tuple(RNG.normal(0, 3, 3))) for _ in range(R)]
    X = RNG.normal(0, 1, (6, R))
    tau = RNG.normal(0, 20, (3, R))
    k = (*tuple(np.array([v.params[i] for v in vs]) for i in range(11)), True, True)
    d = np.array(vessel_rates(*X, *tau, k, ARRAY))
    Xn = np.array(rk4_step(X, tau, 0.05, k, ARRAY))
    for j, v in enumerate(vs):
        dj = vessel_rates(*X[:, j], *tau[:, j], v.params)
        np.testing.assert_allclose(d[:, j], dj, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(Xn[:, j], v.step_tuple(tuple(X[:, j]), tuple(tau[:, j]), 0.05), rtol=1e-13, atol=1e-13)
    # RK4 against scipy's integrator of the same ODE over one step.
    v = vs[0]
    ref = solve_ivp(lambda t, s: vessel_rates(*s, *tau[:, 0], v.params), (0, 0.05), X[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Xn[:, 0], ref.y[:, -1], atol=1e-8)


def test_zero_disturbances_are_skipped_exactly():
    v0 = Vessel((100.0, 120.0, 40.0), (10.0, 12.0, 4.0))
    assert v0.params[-2:] == (False, False)
    k = (*v0.params[:-2], True, True)  # the same zeros, added
    s = (1.0, 2.0, 0.3, 0.4, -0.2, 0.05)
    assert vessel_rates(*s, 3.0, -1.0, 0.5, k) == vessel_rates(*s, 3.0, -1.0, 0.5, v0.params)


def test_control_and_adaptation_array_form_match_the_controller():
    pose, nu, pd, dpd, ddpd = (RNG.normal(0, 1, (3, R)) for _ in range(5))
    mass = RNG.uniform(50, 300, (3, R))
    kp, kr = RNG.uniform(0.1, 2, R), RNG.uniform(0.1, 5, R)
    th, th_max, gamma = RNG.uniform(0, 5, (3, R)), RNG.uniform(5, 10, (3, R)), RNG.uniform(0, 100, (3, R))
    f, r, ep = control_law(pose, nu, pd, dpd, ddpd, tuple(mass), kp, kr, tuple(th), ARRAY)
    th_new = np.array(adaptation_law(tuple(th), nu, r, tuple(gamma), tuple(th_max), 0.1, ARRAY))
    assert (th_new == 0.0).any() and (th_new == th_max).any()  # the projection was exercised
    for j in range(R):
        c = AdaptiveController(mass[:, j], kp[j], kr[j], th[:, j], th_max[:, j], gamma[:, j])
        fj = c.control(pose[:, j], nu[:, j], pd[:, j], dpd[:, j], ddpd[:, j])
        np.testing.assert_allclose(np.array(f)[:, j], fj, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(np.array(ep)[:, j], c.last_error, rtol=1e-13, atol=1e-13)
        c.adapt(0.1)
        np.testing.assert_allclose(th_new[:, j], c.th_hat, rtol=1e-13, atol=1e-13)


def test_control_law_closed_form_at_rest():
    # nu = 0, dP_d = ddP_d = 0, Th arbitrary: (14) reduces to u_net = -(1 + k_r k_p) e_p.
    f, _, ep = control_law((1.0, -2.0, 0.3), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3,
                           (100.0, 100.0, 50.0), 0.5, 3.0, (1.0, 2.0, 3.0))
    np.testing.assert_allclose(f, -(1 + 3.0 * 0.5) * np.array(ep), rtol=1e-14)


def test_sensor_and_estimator_array_form_match_the_float_form():
    dt, K = 0.05, 60
    q = np.where(RNG.random(R) < 0.5, 0.02, 0.0)
    std = RNG.uniform(0, 0.01, (3, R))
    tau = RNG.uniform(0.0, 1.0, R)
    a = dt / (tau + dt)
    poses = np.cumsum(RNG.normal(0, 0.05, (K, 3, R)), axis=0)
    noise = RNG.normal(0, 1, (K, 3, R))
    prev, vw = None, (np.zeros(R),) * 3
    out_m, out_v = [], []
    for k in range(K):
        m = np.array(measurement_law(poses[k], noise[k], std, q, ARRAY))
        vw, body = velocity_filter_law(prev, m, vw, a, dt, ARRAY)
        prev = m
        out_m.append(m)
        out_v.append(np.array(body))
    for j in range(5):
        est = VelocityEstimator(dt, tau[j])
        for k in range(K):
            mj = measurement_law(tuple(poses[k, :, j]), noise[k, :, j], std[:, j], float(q[j]))
            np.testing.assert_allclose(out_m[k][:, j], mj, rtol=0, atol=1e-15)
            np.testing.assert_allclose(out_v[k][:, j], est.update(mj), rtol=1e-12, atol=1e-12)


def test_pose_sensor_quantizes_and_delays():
    s = PoseSensor(0.1, quantization=0.02, latency_s=0.2)
    got = [s.measure((0.013 * k, -0.031 * k, 0.0)) for k in range(6)]
    assert got[0] == got[1] == got[2] == (0.02 * round(0.0 / 0.02), 0.0, 0.0)
    assert got[5][0] == pytest.approx(0.02 * round(0.039 / 0.02)) and got[5][1] == pytest.approx(-0.1)


def test_sample_trapezoids_is_trapezoid_sample_bit_for_bit():
    axes = [Trapezoid(float(q0), float(qf), float(v), float(a))
            for q0, qf, v, a in zip(RNG.normal(0, 10, R), RNG.normal(0, 10, R), RNG.uniform(0.1, 2, R),
                                    RNG.uniform(0.01, 0.5, R))] + [Trapezoid(1.0, 1.0, 1.0, 1.0)]
    arr = [np.array([getattr(ax, f) for ax in axes]) for f in ("q0", "qf", "v", "a", "tb", "tf")]
    T = max(ax.tf for ax in axes)
    for t in np.concatenate([np.linspace(-1.0, T + 1.0, 97), [ax.tb for ax in axes[:5]], [axes[0].tf]]):
        q, dq, ddq = sample_trapezoids(float(t), *arr)
        ref = np.array([ax.sample(float(t)) for ax in axes])
        assert np.array_equal(np.column_stack([q, dq, ddq]), ref), t
    ax = axes[0]
    ts = np.linspace(-1, ax.tf + 1, 301)
    assert np.array_equal(np.column_stack(ax.sample_array(ts)), np.array([ax.sample(float(t)) for t in ts]))


def test_workspace_check():
    check_workspace((1.0, 2.0, 0.0), None)
    check_workspace((1.0, 2.0, 0.0), (0.0, 5.0, 0.0, 5.0))
    with pytest.raises(Unreachable, match="outside the workspace"):
        check_workspace((6.0, 2.0, 0.0), (0.0, 5.0, 0.0, 5.0))


def test_commutation_thrusts_batched_match_the_allocator():
    sc = load_scenario("paper-experiment")
    al = CommutationAllocator(sc.layout.B, sc.layout.u_max)
    W = RNG.normal(0, 10, (3, R))
    f = al.pair_inverse @ W
    pos = np.repeat(al.positive[:, None], R, axis=1)
    neg = np.repeat(al.negative[:, None], R, axis=1)
    U = np.minimum(commutation_thrusts(f, pos, neg, sc.layout.n), sc.layout.u_max[:, None])
    for j in range(R):
        np.testing.assert_allclose(U[:, j], al.solve(W[:, j]), rtol=1e-14, atol=1e-14)
    # The public pairs are the chosen ones, and P^-1 inverts their columns.
    np.testing.assert_allclose(al.pair_inverse @ sc.layout.B[:, al.positive], np.eye(3), atol=1e-12)
    assert [tuple(p) for p in zip(al.positive, al.negative)] == list(al.pairs)


def test_attainable_stack_matches_each_set():
    sc = load_scenario("paper-sim")
    B, um = sc.layout.B, sc.layout.u_max
    masks = [np.ones(6, bool)] + [np.arange(6) != i for i in range(6)] + [np.array([1, 1, 0, 0, 1, 1], bool),
                                                                          np.array([1, 0, 0, 0, 0, 0], bool)]
    st = AttainableStack(len(masks))
    sets = [AttainableSet(B, um, mask=m) for m in masks]
    for j, z in enumerate(sets):
        st.set(j, z.facets())
    assert list(st.closure) == [z.closure for z in sets]
    for _ in range(20):
        W = RNG.normal(0, 40, (3, len(masks)))
        got = st.utilization(W)
        ref = np.array([float(z.utilization(W[:, j])) for j, z in enumerate(sets)])
        np.testing.assert_allclose(got, ref, rtol=1e-9)
    # Against a closed form: with all tugs, utilization of w is 1 / max{s : s w in Z} by an LP.
    from scipy.optimize import linprog
    z = sets[0]
    for _ in range(5):
        w = RNG.normal(0, 1, 3)
        res = linprog(np.r_[np.zeros(6), -1.0], A_eq=np.c_[B, -w], b_eq=np.zeros(3),
                      bounds=[(0, u) for u in um] + [(0, None)])
        assert float(z.utilization(w)) == pytest.approx(1.0 / res.x[-1], rel=1e-7)


def test_batched_dual_newton_matches_the_single_method_tick_after_tick():
    N = 8
    a = RNG.uniform(0, 2 * np.pi, (R, N))
    p = RNG.uniform(-1, 1, (R, N, 2))
    Bs = np.stack([np.cos(a), np.sin(a), -p[..., 1] * np.cos(a) + p[..., 0] * np.sin(a)], axis=1)  # (R, 3, N)
    h = RNG.uniform(5, 50, (N, R))
    eps = np.array([tikhonov_eps(Bs[j]) for j in range(R)])
    bdn = BatchedDualNewton(np.transpose(Bs, (1, 2, 0)), h, eps)
    mus = [np.zeros(3) for _ in range(R)]
    W = RNG.normal(0, 20, (3, R))
    for tick in range(15):
        W = W + RNG.normal(0, 5, (3, R))
        if tick == 7:
            h2 = h[:, 3].copy()
            h2[2] = 0.0  # a tug lost in run 3
            bdn.set_limits(3, h2)
            h[:, 3] = h2
        U = bdn.solve(W)
        for j in range(R):
            u, mus[j] = solve_dual_newton(Bs[j], W[:, j], h[:, j], float(eps[j]), mus[j], 200)
            np.testing.assert_allclose(U[:, j], u, atol=1e-7 * h.max())
            np.testing.assert_allclose(U[:, j], allocate(Bs[j], W[:, j], h[:, j]), atol=1e-7 * h.max())
