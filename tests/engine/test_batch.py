"""The batched simulator (engine.batch) against the single-run engine, case by case."""

import math

import numpy as np
import pytest

import engine.allocation.dual_newton as dn
from engine import Hull, Layout, Simulation, allocate, load_scenario
from engine.batch import RUN_METRICS, BatchSimulation, allocate_batch, metrics_from_log, simulate_batch
from engine.scenario import Fault, MissionConfig, SensorConfig
from engine.vessel import Vessel

pytestmark = pytest.mark.unit

PS = load_scenario("paper-sim")
EXP = load_scenario("paper-experiment")


def same(a: dict, b: dict) -> bool:
    """Equal results, NaN equal to NaN."""
    return a.keys() == b.keys() and all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def current(sc, speed, heading_deg):
    h = math.radians(heading_deg)
    return sc.with_(vessel=Vessel(sc.vessel.mass, sc.vessel.drag, (speed * math.cos(h), speed * math.sin(h))))


def duration(sc, s):
    return sc.with_(mission=MissionConfig(**{**sc.mission.__dict__, "duration": s}))


def redundant_layout():
    """The paper's six tugs plus six more, two per push direction (campaigns/paper-sim-current-redundant.toml)."""
    from engine import PAPER_LAYOUT
    h = Hull.paper_sim()
    pts = [(r * math.cos(math.radians(t)), r * math.sin(math.radians(t))) for r, t, _ in PAPER_LAYOUT]
    al = [math.radians(a) for _, _, a in PAPER_LAYOUT]
    for t in (15.0, 345.0, 165.0, 195.0):
        pts.append(tuple(h.boundary_point(math.radians(t))))
        al.append(h.inward_normal(math.radians(t)))
    for t, a in ((135.0, 270.0), (225.0, 90.0)):
        pts.append((0.27 * math.cos(math.radians(t)), 0.27 * math.sin(math.radians(t))))
        al.append(math.radians(a))
    return Layout(np.array(pts), np.array(al), 50.0)


CASES = {
    "no fault": duration(PS, 40.0),
    "current": duration(current(PS, 0.2, 200.0), 40.0),
    "tug fault mid-run": duration(PS.with_(faults=(Fault(2, 25.0),)), 40.0),
    # Closure lost against the current: an unattainable command, the saturated-face path of the allocation.
    "current and fault, closure lost": duration(current(PS, 0.2, 250.0).with_(faults=(Fault(5, 20.0),)), 40.0),
    "two faults": duration(current(PS, 0.1, 45.0).with_(faults=(Fault(1, 10.0), Fault(4, 20.0))), 40.0),
    "12 tugs, fault": duration(current(PS, 0.3, 120.0).with_(layout=redundant_layout(), faults=(Fault(3, 15.0),)),
                               50.0),
    "estimated velocity, noise, latency": duration(PS.with_(sensor=SensorConfig(
        "estimated", 0.01, (0.01, 0.01, 0.002), 0.03, 0.3, 7)), 40.0),
    "paper-experiment (commutation)": EXP,
    "paper-experiment, daqp, fault": EXP.with_(allocator="daqp", faults=(Fault(3, 20.0),)),
}


@pytest.fixture(scope="module")
def compared():
    """Every case in batches (grouped by rate and tug count, as simulate_batch does), and alone in Simulation."""
    names = list(CASES)
    groups = {}
    for n in names:
        sc = CASES[n]
        groups.setdefault((sc.rate_hz, sc.layout.n), []).append(n)
    calls = {"face": 0}
    orig = dn._face_eval

    def counting(geo, *a):
        calls["face"] += int(geo["kind"].size)
        return orig(geo, *a)

    dn._face_eval = counting
    try:
        out = {}
        for ns in groups.values():
            b = BatchSimulation([CASES[n] for n in ns], record=True)
            res = b.run()
            for j, n in enumerate(ns):
                out[n] = {"batch": res[j], "log": b.run_log(j)}
    finally:
        dn._face_eval = orig
    for n in names:
        sim = Simulation(CASES[n])
        sim.run()
        out[n]["sim"] = sim
    out["_calls"] = calls
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_batch_reproduces_the_single_run_engine(compared, name):
    c = compared[name]
    sim, L, res = c["sim"], c["log"], c["batch"]
    assert res["status"] == "ok", res["error"]
    S = sim.log
    assert L["pose"].shape == S.pose.shape
    np.testing.assert_allclose(L["pose"], S.pose, rtol=0, atol=1e-6)
    np.testing.assert_allclose(L["pose_desired"], S.pose_desired, rtol=0, atol=1e-9)
    np.testing.assert_allclose(L["velocity"], S.velocity, rtol=0, atol=1e-6)
    np.testing.assert_allclose(L["wrench_command"], S.wrench_command, rtol=0, atol=1e-5)
    np.testing.assert_allclose(L["thrust"], S.thrust, rtol=0, atol=1e-5)
    np.testing.assert_allclose(L["drag_estimate"], S.drag_estimate, rtol=0, atol=1e-6)
    assert np.array_equal(L["available"], S.available)
    m = metrics_from_log(sim)
    for k in RUN_METRICS:
        a, b = m[k], res[k]
        if isinstance(a, bool):
            assert a == b, k
        elif math.isnan(a):
            assert math.isnan(b), k
        else:
            assert b == pytest.approx(a, rel=1e-6, abs=1e-6), k


def test_the_saturated_face_path_was_exercised(compared):
    assert compared["_calls"]["face"] > 100
    r = compared["current and fault, closure lost"]["batch"]
    assert r["closure_lost"] and r["closure_lost_at_s"] == pytest.approx(20.0) and r["peak_residual"] > 1.0


def test_metrics_mean_what_they_say(compared):
    ok = compared["no fault"]["batch"]
    assert ok["closure_lost"] is False and math.isnan(ok["closure_lost_at_s"])
    assert ok["saturation_time_s"] == 0.0 and 0.5 < ok["min_capability_margin"] < 1.0
    assert ok["peak_tracking_error_m"] < 0.01 and ok["rms_tracking_error_m"] <= ok["peak_tracking_error_m"]
    assert ok["effort_ns"] > 0 and ok["peak_thrust_n"] <= 50.0
    lost = compared["tug fault mid-run"]["batch"]
    assert lost["closure_lost"] and lost["closure_lost_at_s"] == pytest.approx(25.0)
    worse = compared["current and fault, closure lost"]["batch"]
    assert worse["min_capability_margin"] < 0  # it was asked for wrenches it could no longer produce
    assert not worse["success"]
    twelve = compared["12 tugs, fault"]["batch"]
    assert twelve["closure_lost"] is False  # the redundant layout keeps closure after one loss


def test_reached_and_time_to_goal():
    near = PS.with_(mission=MissionConfig(**{**PS.mission.__dict__, "goal": (10.0, 10.0, 0.0), "duration": 25.0}))
    r = BatchSimulation([near, duration(near, 12.0)]).run()  # the trapezoid takes 20 s
    assert r[0]["reached"] and r[0]["success"] and 15.0 < r[0]["time_to_goal_s"] <= 20.5
    assert not r[1]["reached"] and not r[1]["success"] and math.isnan(r[1]["time_to_goal_s"])


def test_a_run_does_not_depend_on_its_batch():
    """Bit for bit: alone, in another order, among other runs of any kind."""
    scs = [duration(current(PS, s, h).with_(faults=(Fault(f, 8.0),)), 20.0)
           for s, h, f in ((0.1, 30.0, 2), (0.3, 250.0, 5), (0.05, 180.0, 0), (0.2, 90.0, 3))]
    full = BatchSimulation(scs).run()
    rev = BatchSimulation(scs[::-1]).run()[::-1]
    alone = [BatchSimulation([s]).run()[0] for s in scs[:2]]
    for a, b in zip(full, rev):
        assert same(a, b)
    for a, b in zip(full, alone):
        assert same(a, b)


def test_refused_and_impossible_runs_do_not_stop_the_batch():
    far = PS.with_(mission=MissionConfig(**{**PS.mission.__dict__, "goal": (1000.0, 0.0, 0.0), "duration": 5.0}))
    # Commutation needs opposing pairs; the 12-tug layout has them but the 4-tug one below does not.
    four = Layout(np.array([[0.6, 0.0], [0.0, 0.19], [-0.6, 0.0], [0.0, -0.19]]),
                  np.radians([180.0, 270.0, 10.0, 90.0]), 50.0)
    bad = duration(PS.with_(layout=four, allocator="commutation"), 5.0)
    fine = duration(PS, 5.0)
    r = simulate_batch([far, bad, fine])
    assert r[0]["status"] == "refused" and "goal refused" in r[0]["error"] and r[0]["success"] is False
    assert r[1]["status"] == "error" and "commutation" in r[1]["error"] and math.isnan(r[1]["peak_tracking_error_m"])
    assert r[2]["status"] == "ok" and r[2]["error"] == ""


def test_simulate_batch_mixes_rates_and_sizes_in_input_order():
    a = duration(PS, 5.0)
    b = EXP.with_(mission=MissionConfig(**{**EXP.mission.__dict__, "duration": 5.0}))
    c = duration(PS.with_(layout=redundant_layout()), 5.0)
    r = simulate_batch([a, b, c, a])
    alone = [BatchSimulation([x]).run()[0] for x in (a, b, c)]
    assert same(r[0], r[3]) and same(r[0], alone[0]) and same(r[1], alone[1]) and same(r[2], alone[2])


def test_allocate_batch_matches_the_single_allocator():
    rng = np.random.default_rng(3)
    for n in (4, 6, 12, 30):
        for _ in range(10):
            a = rng.uniform(0, 2 * np.pi, n)
            p = rng.uniform(-1, 1, (n, 2))
            B = np.vstack([np.cos(a), np.sin(a), -p[:, 1] * np.cos(a) + p[:, 0] * np.sin(a)])
            W = rng.normal(0, 30, (6, 3))  # many of them unattainable
            um = rng.uniform(5, 50, n)
            mask = rng.random((6, n)) > 0.2
            U = allocate_batch(B, W, um, mask)
            for r in range(6):
                u = allocate(B, W[r], um, mask[r])
                np.testing.assert_allclose(U[r], u, atol=1e-7 * um.max())
            assert np.all(U >= 0) and np.all(um >= U) and np.all(U[~mask] == 0)
