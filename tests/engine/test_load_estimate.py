"""The environment (load) estimate b_hat of engine.controller, eq (14')-(18b): derivation, convergence to the true
load (current through the drag law, plus wind) for the single run and the batch, the projection, the paper's
scenarios untouched, and the goal held in current and wind (issue 20 items 1-2)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from engine import load_scenario, parse_scenario
from engine.batch import BatchSimulation
from engine.metrics import SuccessCriteria
from engine.scenario import ScenarioError, default_bias_max
from engine.sim import Simulation
from engine.vessel import Vessel, wrap_angle

pytestmark = pytest.mark.unit


def with_env(sc, current=None, wind=None, **ctl):
    v = sc.vessel
    sc = sc.with_(vessel=Vessel(v.mass, v.drag, v.current if current is None else current,
                                v.wind if wind is None else wind))
    if ctl:
        sc = sc.with_(controller=dataclasses.replace(sc.controller, **ctl))
    return sc


def duration(sc, d):
    return sc.with_(mission=dataclasses.replace(sc.mission, duration=d))


def run(sc):
    sim = Simulation(sc)
    sim.run()
    return sim


def rel_err(est, true):
    """|b_hat - b| / |b| over the force components (N)."""
    est, true = np.asarray(est, float), np.asarray(true, float)
    return float(np.hypot(*(est[:2] - true[:2])) / np.hypot(*true[:2]))


@pytest.fixture(scope="module")
def tank():
    return run(load_scenario("tank-current"))


def test_vessel_load_is_the_plants_force_at_rest():
    """Vessel.load (what b_hat estimates) against the plant's own rates: at rest with zero thrust,
    M dnu = R^T b."""
    v = Vessel((15.5, 15.5, 1.5), (4.0, 10.0, 1.0), (0.05, 0.03), (0.2, -0.1, 0.02))
    for psi in (0.0, 0.7, math.pi, -2.0):
        _, dnu = v.dynamics((1.0, 2.0, psi), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        c, s = math.cos(psi), math.sin(psi)
        b = v.load(psi)
        body = np.array([c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2]])
        np.testing.assert_allclose(np.array(v.mass) * dnu, body, atol=1e-12)


def test_lyapunov_function_decreases_with_a_constant_load():
    """(17b) along a simulated run: true velocity, no sensor error, isotropic drag (so the world load is constant
    while the barge turns), daqp allocation (B u = u_net): V never grows beyond the explicit Euler step's
    O(dt^2), and its error part falls to nothing while b_hat reaches the load."""
    base = load_scenario("tank-current")
    sc = with_env(base, current=(0.05, 0.03), wind=(0.2, -0.1, 0.0))
    sc = sc.with_(vessel=Vessel(sc.vessel.mass, (6.0, 6.0, 1.0), sc.vessel.current, sc.vessel.wind),
                  sensor=dataclasses.replace(sc.sensor, velocity="true", quantization=0.0, noise_std=(0, 0, 0),
                                             latency_s=0.0),
                  allocator="daqp", rate_hz=200.0)
    sc = duration(sc, 60.0)
    sim = run(sc)
    L, c = sim.log, sc.controller
    n = L.n
    kp = c.kp
    b_true = np.array(sc.vessel.load(0.0))
    assert np.allclose(b_true, sc.vessel.load(2.0))  # isotropic: constant
    V = np.zeros(n)
    W = np.zeros(n)   # the error part 1/2 (e_p'e_p + r'Mr)
    M = np.array(c.mass)
    for k in range(n):
        x, y, psi = L.pose[k]
        xd, yd, psid = L.pose_desired[k]
        co, si = math.cos(psi), math.sin(psi)
        ep = np.array([co * (x - xd) + si * (y - yd), -si * (x - xd) + co * (y - yd), wrap_angle(psi - psid)])
        r = L.velocity[k] + kp * ep  # regulation: dP_d = 0
        th = L.drag_estimate[k] - np.array(sc.vessel.drag)
        bt = L.load_estimate[k] - b_true
        W[k] = 0.5 * (ep @ ep + r @ (M * r))
        V[k] = W[k] + 0.5 * (th @ (th / np.array(c.gamma)) + bt @ (bt / np.array(c.gamma_bias)))
    assert sim.summary()["saturation_time_s"] == 0.0  # the law's own loop, no allocation limit
    grow = np.diff(V).max()
    assert grow <= 1e-4 * V[0], (grow, V[0])
    assert W[-1] < 1e-4 * W[0]   # e_p, r -> 0 (Th~ need not: the drag is not excited enough to be identified)
    assert rel_err(L.load_estimate[n - 1], b_true) <= 0.02


def test_estimate_converges_to_the_true_load_single_and_batch():
    """tank-current (current through the drag law plus wind, camera noise and quantization) and
    paper-sim-current: b_hat within 2 % of the true load at the end, the batch the same run to 1e-6."""
    scs = [duration(load_scenario("tank-current"), 100.0), load_scenario("paper-sim-current")]
    for sc in scs:
        sim = run(sc)
        s = sim.summary()
        assert rel_err(s["final_load_estimate"], s["final_load_true"]) <= 0.02, (sc.name, s["final_load_estimate"])
        b = BatchSimulation([sc], record=True)
        b.run()
        log = b.run_log(0)
        np.testing.assert_allclose(log["load_estimate"], sim.log.load_estimate[: sim.log.n], atol=1e-6)
        np.testing.assert_allclose(log["pose"], sim.log.pose[: sim.log.n], atol=1e-6)
        assert rel_err(log["load_estimate"][-1], sc.vessel.load(float(log["pose"][-1, 2]))) <= 0.02


def test_projection_bound_respected_single_and_batch():
    sc = with_env(load_scenario("tank-current"), bias_max=(0.1, 0.15, 0.01))
    sim = run(sc)
    B = BatchSimulation([sc], record=True)
    B.run()
    for est in (sim.log.load_estimate[: sim.log.n], B.run_log(0)["load_estimate"]):
        top = np.abs(est).max(axis=0)
        assert np.all(top <= np.array([0.1, 0.15, 0.01]) + 1e-15)
        assert top[0] == 0.1 and top[1] == 0.15  # the true load (0.4, 0.2) N lies outside: held at the bound
    assert sim.summary()["final_position_error_m"] > 0.05  # what the bound could not balance stays an error


def test_gamma_bias_zero_is_the_paper_controller_bit_for_bit():
    """The shipped paper scenarios set gamma_bias = 0: b_hat stays exactly 0 and the run is the one without the
    term at all (the reference figures of tests/engine/test_sim.py)."""
    for name in ("paper-sim", "paper-experiment"):
        sc = load_scenario(name)
        assert sc.controller.gamma_bias == (0.0, 0.0, 0.0)
        sc = duration(sc, 20.0)
        sim = run(sc)
        assert not np.any(sim.log.load_estimate[: sim.log.n])
        on = run(with_env(sc, gamma_bias=(1.0, 1.0, 1.0)))   # on, the same run differs (the term is real)
        assert np.abs(on.log.pose[: on.log.n] - sim.log.pose[: sim.log.n]).max() > 1e-6


def test_scenario_fields_default_on_and_validated():
    sc = load_scenario("tank-current")
    d = sc.to_dict()
    d["controller"].pop("gamma_bias")
    d["controller"].pop("bias_max")
    raw = {"name": "x", "vessel": d["vessel"], "hull": {"kind": "yard-patrol"},
           "swarm": {"u_max": 5.0, "tugs": [{"r": 0.6, "theta_deg": 0.0, "alpha_deg": 180.0},
                                            {"r": 0.27, "theta_deg": 45.0, "alpha_deg": 270.0},
                                            {"r": 0.19, "theta_deg": 90.0, "alpha_deg": 270.0},
                                            {"r": 0.6, "theta_deg": 180.0, "alpha_deg": 0.0},
                                            {"r": 0.27, "theta_deg": 315.0, "alpha_deg": 90.0},
                                            {"r": 0.19, "theta_deg": 270.0, "alpha_deg": 90.0}]},
           "controller": {k: d["controller"][k] for k in ("kp", "kr", "drag_initial", "drag_max")},
           "mission": {"mode": "regulate", "goal": [1, 1, 0], "max_velocity": [1, 1, 1],
                       "max_acceleration": [1, 1, 1], "duration": 10}}
    new = parse_scenario(raw)
    assert new.controller.gamma_bias == (1.0, 1.0, 1.0)          # on by default
    B, u = new.layout.B, new.layout.u_max
    want = [sum(abs(B[j, i]) * u[i] for i in range(new.layout.n)) for j in range(3)]
    assert new.bias_max == pytest.approx(want) and new.bias_max == default_bias_max(new.layout)
    for key, bad, msg in (("gamma_bias", [1, -1, 1], "controller.gamma_bias"),
                          ("bias_max", [1, 1], "controller.bias_max"),
                          ("bias_max", [1, -2, 1], "controller.bias_max")):
        r2 = {**raw, "controller": {**raw["controller"], key: bad}}
        with pytest.raises(ScenarioError, match=msg.replace(".", r"\.")):
            parse_scenario(r2)


# Item 2: the goal held in current and wind -------------------------------------------------------------------


def test_tank_current_holds_its_goal(tank):
    s = tank.summary()
    assert s["final_position_error_m"] <= 0.01 and s["final_heading_error_deg"] <= 0.5
    assert s["success"]


def test_without_the_estimate_the_same_run_is_not_a_success():
    """The issue's measurement on main (31 cm off): with gamma_bias = 0 it misses, and `success` says so under the
    default criteria (5 cm), in the summary and the batch alike."""
    sc = with_env(load_scenario("tank-current"), gamma_bias=(0.0, 0.0, 0.0))
    s = run(sc).summary()
    assert s["final_position_error_m"] > 0.2 and not s["success"]
    r = BatchSimulation([sc]).run()[0]
    assert r["final_position_error_m"] == pytest.approx(s["final_position_error_m"], abs=1e-6)
    assert not r["success"]
    assert SuccessCriteria().goal_tolerance_m == 0.05


def test_paper_sim_current_tracks_and_ends_within_1cm():
    sim = run(load_scenario("paper-sim-current"))
    L = sim.log
    n = L.n
    e = np.hypot(*(L.pose[:n, :2] - L.pose_desired[:n, :2]).T)
    settle = L.t[:n] >= 20.0   # the estimate settles within the first 20 s (the trapezoid's acceleration)
    assert e[settle].max() <= 0.05
    assert e.max() <= 0.05
    assert sim.summary()["final_position_error_m"] <= 0.01


def test_strong_current_held_where_the_swarm_has_the_force():
    """Current (0.3, 0.2) m/s on the tank: 1.2 N, 2.0 N of load, within the six 5 N pumps: held within 1 cm."""
    sim = run(with_env(load_scenario("tank-current"), current=(0.3, 0.2), wind=(0.0, 0.0, 0.0)))
    s = sim.summary()
    assert s["final_position_error_m"] <= 0.01 and s["final_heading_error_deg"] <= 0.5
    assert rel_err(s["final_load_estimate"], s["final_load_true"]) <= 0.02


def test_goal_planning_counts_the_estimated_environment():
    """With a load estimate the planner counts -R^T b_hat in the demand: a moderate load slows the plan (the
    reason: capability), one the swarm cannot hold refuses the goal naming the environment; the regulate check
    likewise."""
    from engine.sim import build_autopilot
    from engine.trajectory import Unreachable

    sc = load_scenario("paper-sim-current")
    ap = build_autopilot(sc)
    start, goal = (0.0, 0.0, 0.0), (100.0, 100.0, 0.0)
    free = ap.plan(0.0, start, goal)
    cap = ap.attainable.max_along(np.array([1.0, 0.0, 0.0]))  # the largest +Fx the swarm can push
    ap.controller.b_hat[:] = [-0.6 * cap, 0.0, 0.0]            # a load pushing -x: the swarm pushes +x
    slowed = ap.plan(0.0, start, goal)
    assert slowed.slowed and not free.slowed and slowed.duration > free.duration
    assert slowed.peak_utilization <= 1.0 - ap.margin + 1e-9
    ap.controller.b_hat[:] = [-0.9 * cap, 0.0, 0.0]
    with pytest.raises(Unreachable, match="present environment"):
        ap.plan(0.0, start, goal)
    near = (0.5 * cap / (1.0 + sc.controller.kp * sc.controller.kr), 0.0, 0.0)  # demands 0.5 cap in Fx
    with pytest.raises(Unreachable, match="cannot regulate"):   # 0.5 cap + 0.9 cap: beyond capability
        ap.regulate(0.0, near, start=start)
    ap.controller.b_hat[:] = [0.0, 0.0, 0.0]
    ap.regulate(0.0, near, start=start)  # without the load: fine


def test_the_default_bound_follows_the_layout_and_a_set_bound_does_not():
    """With no controller.bias_max the bound is the layout's (default_bias_max): a layout change (here every
    tug's limit halved) brings the new layout's bound at once and clips the estimate into it; a bound the
    scenario sets stays."""
    from engine import Layout
    from engine.sim import build_autopilot

    sc = load_scenario("tank-current")
    free = sc.with_(controller=dataclasses.replace(sc.controller, bias_max=None))
    ap = build_autopilot(free)
    assert ap.controller.bias_max == pytest.approx(default_bias_max(free.layout))
    ap.controller.b_hat[:] = list(ap.controller.bias_max)                    # the estimate at its bound
    L = free.layout
    smaller = Layout(L.points, L.alpha, np.asarray(L.u_max) * 0.5)
    ap.set_layout(smaller, force=True)
    want = default_bias_max(smaller)
    assert ap.controller.bias_max == pytest.approx(want)
    assert all(abs(b) <= m + 1e-12 for b, m in zip(ap.controller.b_hat, want))
    assert ap.controller.b_hat == pytest.approx(list(want))                  # clipped, not reset
    fixed = sc.with_(controller=dataclasses.replace(sc.controller, bias_max=(0.1, 0.2, 0.03)))
    ap2 = build_autopilot(fixed)
    ap2.set_layout(smaller, force=True)
    assert ap2.controller.bias_max == (0.1, 0.2, 0.03)
