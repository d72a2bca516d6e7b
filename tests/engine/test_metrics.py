"""engine.metrics: one definition of the run metrics, checked against closed forms, and the same names and
shapes in simulate, the batch, report and reallocate."""

import json
import math

import numpy as np
import pytest

from engine import Simulation, load_scenario
from engine.metrics import (
    ALLOCATION_METRICS,
    RUN_METRICS,
    SERIES_METRICS,
    MetricsAccumulator,
    SuccessCriteria,
    allocation_metrics,
    json_ready,
    series_metrics,
)
from engine.scenario import MissionConfig
from engine.trajectory import Trapezoid

pytestmark = pytest.mark.unit


def test_series_metrics_closed_forms():
    K, dt = 101, 0.1
    t = np.arange(K) * dt
    pd = np.zeros((K, 3))
    g = np.sin(3 * t) * np.exp(-0.5 * t)
    pose = np.column_stack([0.3 * g, 0.4 * g, np.full(K, math.radians(2.0))])  # error 0.5 |g|
    u = np.column_stack([np.full(K, 10.0), np.where(t >= 5.0, 20.0, 5.0)])
    W = np.column_stack([u.sum(axis=1), np.zeros(K), np.zeros(K)])
    Wa = W + np.column_stack([np.zeros(K), np.full(K, 0.5), np.zeros(K)])
    m = series_metrics(dt, pose, pd, W, Wa, u, np.ones((K, 3)), [50.0, 20.0], (0.0, 0.0, 0.0),
                       utilization=np.linspace(0, 2, K),
                       criteria=SuccessCriteria(goal_tolerance_m=1.0, goal_tolerance_deg=5.0))
    e = 0.5 * np.abs(g)
    assert m["peak_tracking_error_m"] == pytest.approx(e.max())
    assert m["rms_tracking_error_m"] == pytest.approx(math.sqrt(np.mean(e * e)))
    assert m["final_tracking_error_m"] == pytest.approx(e[-1])
    assert m["peak_heading_tracking_error_deg"] == pytest.approx(2.0)
    assert m["saturation_time_s"] == pytest.approx(51 * dt) and m["saturation_time_per_tug_s"] == pytest.approx([0.0, 51 * dt])
    assert m["effort_ns"] == pytest.approx(u.sum() * dt) and m["peak_thrust_n"] == 20.0
    assert m["peak_thrust_per_tug_n"] == [10.0, 20.0]
    assert m["peak_residual"] == pytest.approx(0.5) and m["rms_residual"] == pytest.approx(0.5)
    assert m["min_capability_margin"] == pytest.approx(-1.0)
    assert m["attainable_fraction"] == pytest.approx(51 / K)  # utilization <= 1 on the first half
    assert m["reached"] and m["time_to_goal_s"] == 0.0  # always within 1 m and 5 deg
    tight = series_metrics(dt, pose, pd, W, Wa, u, np.ones((K, 3)), [50.0, 20.0], (0.0, 0.0, 0.0),
                           criteria=SuccessCriteria(goal_tolerance_m=0.1, goal_tolerance_deg=5.0))
    last_out = int(np.flatnonzero(e > 0.1)[-1])
    assert tight["time_to_goal_s"] == pytest.approx((last_out + 1) * dt)
    assert math.isnan(tight["min_capability_margin"]) and tight["closure_lost"] is None
    assert json_ready(tight)["min_capability_margin"] is None


def test_accumulator_in_ticks_or_in_one_block_is_the_same():
    rng = np.random.default_rng(1)
    K, N, R = 50, 4, 3
    pose, pd, w, wa = (rng.normal(0, 1, (K, 3, R)) for _ in range(4))
    u = rng.uniform(0, 10, (K, N, R))
    util = rng.uniform(0, 2, (K, R))
    a = MetricsAccumulator(N, R, np.full((N, R), 9.0), np.zeros((3, R)))
    b = MetricsAccumulator(N, R, np.full((N, R), 9.0), np.zeros((3, R)))
    a.add(0, pose, pd, w, wa, u, util)
    for k in range(K):
        b.add(k, pose[k:k + 1], pd[k:k + 1], w[k:k + 1], wa[k:k + 1], u[k:k + 1], util[k:k + 1])
    ra = a.results(0.1, pose[-1], np.ones((3, R)), series=True)
    rb = b.results(0.1, pose[-1], np.ones((3, R)), series=True)
    for x, y in zip(ra, rb):
        for k in x:
            if x[k] is None or isinstance(x[k], bool):
                assert x[k] == y[k], k
            else:
                assert x[k] == pytest.approx(y[k], rel=1e-12, nan_ok=True), k


def test_buffered_ticks_give_the_same_bits_as_tick_by_tick_adds():
    """`tick` buffers and hands blocks to `add`: sums still add tick after tick, so the figures are bit for bit
    those of adding each tick alone (runs ending at different ticks: the `live` mask; blocks of 7 ticks)."""
    rng = np.random.default_rng(2)
    K, N, R = 40, 5, 3
    pose, pd, w, wa = (rng.normal(0, 1, (K, 3, R)) for _ in range(4))
    u = rng.uniform(0, 10, (K, N, R))
    util = rng.uniform(0, 2, (K, R))
    steps = np.array([39, 22, 30])
    a = MetricsAccumulator(N, R, np.full((N, R), 9.0), np.zeros((3, R)))
    b = MetricsAccumulator(N, R, np.full((N, R), 9.0), np.zeros((3, R)), block=7)
    for k in range(K):
        live = k <= steps
        a.add(k, pose[k:k + 1], pd[k:k + 1], w[k:k + 1], wa[k:k + 1], u[k:k + 1], util[k:k + 1], live[None])
        b.tick(k, pose[k], pd[k], w[k], wa[k], u[k], util[k], live)
    ra = a.results(0.1, pose[-1], np.ones((3, R)), steps=steps, series=True)
    rb = b.results(0.1, pose[-1], np.ones((3, R)), steps=steps, series=True)
    assert ra == rb


def test_every_output_has_the_same_names_and_shapes(tmp_path):
    sc = load_scenario("paper-sim")
    sc = sc.with_(mission=MissionConfig(**{**sc.mission.__dict__, "duration": 10.0}))
    sim = Simulation(sc)
    sim.run()
    s = sim.summary()
    for k in RUN_METRICS + SERIES_METRICS:
        assert k in s, k
    assert isinstance(s["peak_thrust_n"], float) and len(s["peak_thrust_per_tug_n"]) == 6
    assert isinstance(s["saturation_time_s"], float) and len(s["saturation_time_per_tug_s"]) == 6
    from engine.batch import BatchSimulation, metrics_from_log
    b = BatchSimulation([sc]).run()[0]
    m = metrics_from_log(sim)
    for k in RUN_METRICS:
        assert type(b[k]) is type(m[k]) is type(s[k]), k
    json.dumps(json_ready(s), allow_nan=False)
    a = allocation_metrics(sim.dt, sim.log.wrench_command, sim.log.wrench_allocated, sim.log.thrust, sc.layout.u_max)
    assert list(a) == list(ALLOCATION_METRICS)
    for k in ALLOCATION_METRICS:
        assert a[k] == pytest.approx(s[k], rel=1e-9), k


def test_plan_sync_false_is_eq_24_per_axis():
    sc = load_scenario("paper-sim")
    sc = sc.with_(mission=MissionConfig(**{**sc.mission.__dict__, "goal": (40.0, 10.0, 0.3)}))
    m = sc.mission
    sync = Simulation(sc).plan
    per = Simulation(sc.with_(mission=MissionConfig(**{**m.__dict__, "sync": False}))).plan
    assert sync.synchronized and not per.synchronized
    axes = per.trajectory.axes
    d = [abs(m.goal[i] - m.start[i]) for i in range(3)]
    for i, ax in enumerate(axes):  # each axis its own trapezoid with the asked V and a (eq 24)
        own = Trapezoid(m.start[i], m.goal[i], m.max_velocity[i] * per.scale, m.max_acceleration[i] * per.scale ** 2)
        assert (ax.v, ax.a, ax.tf) == pytest.approx((own.v, own.a, own.tf))
        v, a = own.v, own.a
        if d[i] > 0:
            assert ax.tf == pytest.approx(d[i] / v + v / a)  # closed form of the trapezoid's duration
    tfs = sorted(ax.tf for ax in axes if ax.tf > 0)
    assert tfs[0] < tfs[-1] and per.duration == pytest.approx(tfs[-1])  # they arrive at different times
    assert len({round(ax.tf, 9) for ax in sync.trajectory.axes if ax.tf > 0}) == 1  # synchronized: together
    # Each axis holds its goal from its own end on.
    first = min(axes, key=lambda ax: ax.tf if ax.tf > 0 else math.inf)
    P, dP, _ddP = per.trajectory.sample(first.tf + 1.0)
    i = axes.index(first)
    assert P[i] == first.qf and dP[i] == 0.0


def test_scenario_sync_flag_is_read_and_checked(tmp_path):
    import tomllib
    from importlib import resources

    from engine import ScenarioError, parse_scenario
    text = (resources.files("engine") / "scenarios" / "paper-sim.toml").read_text()
    assert "sync = true" in text
    assert parse_scenario(tomllib.loads(text), "x.toml").mission.sync is True
    bare = "\n".join(line for line in text.splitlines() if not line.startswith("sync ="))
    assert parse_scenario(tomllib.loads(bare), "x.toml").mission.sync is True  # the default
    sc = parse_scenario(tomllib.loads(text.replace("sync = true", "sync = false")), "x.toml")
    assert sc.mission.sync is False
    with pytest.raises(ScenarioError, match="sync"):
        parse_scenario(tomllib.loads(text.replace("sync = true", 'sync = "no"')), "x.toml")


def test_summary_text_says_when_the_goal_was_slowed(capsys):
    from console.cli.main import _print_summary
    sc = load_scenario("paper-sim")
    fast = sc.with_(mission=MissionConfig(**{**sc.mission.__dict__, "max_velocity": (5.0, 5.0, 0.5),
                                             "max_acceleration": (2.0, 2.0, 0.2), "duration": 2.0}))
    sim = Simulation(fast)
    sim.run()
    s = sim.summary()
    assert s["plan"]["slowed"] and s["plan"]["scale"] < 1
    _print_summary(s)
    out = capsys.readouterr().out
    k = s["plan"]["scale"]
    assert f"SLOWED for capability: scale {k:.3f}" in out and f"a x{k * k:.3f}" in out
    assert f"V = {s['plan']['velocity'][0]:.4g}" in out
    assert "slowed for capability: scale" in sim.events[0].message
    sim2 = Simulation(sc.with_(mission=MissionConfig(**{**sc.mission.__dict__, "duration": 2.0})))
    sim2.run()
    _print_summary(sim2.summary())
    assert "as asked" in capsys.readouterr().out
