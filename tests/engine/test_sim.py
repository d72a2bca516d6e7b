"""End-to-end runs of the paper's scenarios against the paper's and the figures of docs/paper-notes.md."""


import numpy as np
import pytest

from engine import Simulation, load_scenario

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def paper_sim():
    sim = Simulation(load_scenario("paper-sim"))
    sim.run()
    return sim


def test_paper_sim_tracks_within_1cm_and_ends_within_1mm(paper_sim):
    s = paper_sim.summary()
    assert s["peak_tracking_error_m"] < 0.01
    assert s["final_position_error_m"] < 1e-3 and s["final_heading_error_deg"] < 0.06
    assert s["plan"]["slowed"] is False and s["plan"]["duration_s"] == pytest.approx(110.0)
    # docs/paper-notes.md: peak |Fx| 5.9 N, |Fy| 13.5 N, peak thrust 13.5 N, no saturation.
    L = paper_sim.log
    assert np.max(np.abs(L.wrench_command[:, 0])) == pytest.approx(5.9, abs=0.1)
    assert np.max(np.abs(L.wrench_command[:, 1])) == pytest.approx(13.5, abs=0.1)
    assert s["peak_thrust_n"] == pytest.approx(13.5, abs=0.1)
    assert max(s["peak_thrust_per_tug_n"]) == s["peak_thrust_n"]
    assert s["saturation_time_s"] == 0.0 and sum(s["saturation_time_per_tug_s"]) == 0.0
    assert s["time_saturated_s"] == s["saturation_time_per_tug_s"]  # the deprecated alias, per tug as before


def test_paper_sim_thrust_bounds_and_residual(paper_sim):
    L = paper_sim.log
    assert L.thrust.min() >= 0.0 and L.thrust.max() <= 50.0
    s = paper_sim.summary()
    assert s["attainable_fraction"] == 1.0
    assert s["peak_residual_attainable"] < 1e-6


def test_commutation_gives_same_net_wrench():
    sc = load_scenario("paper-sim")
    a = Simulation(sc, allocator="daqp", duration=40.0)
    b = Simulation(sc, allocator="commutation", duration=40.0)
    a.run()
    b.run()
    np.testing.assert_allclose(a.log.wrench_allocated, b.log.wrench_allocated, atol=1e-6)
    # The optimization spends less effort: it need not use the opposing pair's both members.
    assert np.sum(a.log.thrust) <= np.sum(b.log.thrust) + 1e-6


def test_paper_sim_converges_with_zero_initial_estimate():
    sc = load_scenario("paper-sim")
    sc = sc.with_(controller=sc.controller.__class__(**{**sc.controller.__dict__, "drag_initial": (0.0, 0.0, 0.0)}))
    sim = Simulation(sc)
    sim.run()
    s = sim.summary()
    assert s["final_position_error_m"] < 0.01
    assert 0.05 < s["peak_tracking_error_m"] < 0.3  # docs/paper-notes.md: about 0.14 m
    assert s["final_drag_estimate"][0] == pytest.approx(4.0, abs=0.5)
    assert s["final_drag_estimate"][1] == pytest.approx(10.4, abs=1.0)
    assert sim.log.thrust.min() >= 0 and sim.log.thrust.max() <= 50


def test_paper_experiment_settles():
    sc = load_scenario("paper-experiment")
    sim = Simulation(sc)
    sim.run()
    L = sim.log
    g = np.array(sc.mission.goal)
    err = np.hypot(L.pose[: L.n, 0] - g[0], L.pose[: L.n, 1] - g[1])
    inside = err < 0.05
    # Settled: within 5 cm from some time before 60 s to the end.
    first_for_good = L.t[np.flatnonzero(~inside)[-1] + 1] if not inside.all() else 0.0
    assert first_for_good < 60.0
    assert L.thrust.max() <= 5.0 and L.thrust.min() >= 0.0
    dmax = np.array(sc.controller.drag_max)
    assert np.all(L.drag_estimate[: L.n] >= 0) and np.all(L.drag_estimate[: L.n] <= dmax)


def test_slow_plan_when_swarm_is_weak():
    sc = load_scenario("paper-sim")
    weak = sc.layout.__class__(sc.layout.points, sc.layout.alpha, np.full(6, 12.0))
    sim = Simulation(sc.with_(layout=weak), duration=5.0)
    p = sim.plan
    assert p.slowed and p.scale < 1.0 and p.peak_utilization <= 0.8 + 1e-9


def test_fault_masks_tug_and_reports_closure_loss():
    sc = load_scenario("paper-sim")
    from engine.scenario import Fault
    sim = Simulation(sc.with_(faults=(Fault(2, 1.0),)), duration=2.0)
    sim.run()
    L = sim.log
    k = int(round(1.0 * sim.rate_hz))
    assert np.all(L.thrust[k:, 2] == 0.0) and not L.available[k, 2]
    kinds = [e.kind for e in sim.events]
    assert "fault" in kinds and "closure" in kinds
