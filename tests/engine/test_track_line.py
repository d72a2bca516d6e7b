"""Straight track lines (issue 21 item 1): the plan against the closed form of one trapezoid along the segment,
cross/along-track, the paper's mission unchanged, and the cross-track flown in simulation."""

import math

import numpy as np
import pytest

from engine import load_scenario
from engine.batch import BatchSimulation
from engine.scenario import MissionConfig
from engine.trajectory import independent_axes, mission_axes, straight_axes, track_offsets

pytestmark = pytest.mark.unit

RNG = np.random.default_rng(21)
V, A = (1.0, 1.0, 0.1), (0.1, 0.1, 0.0175)


def _closed_form_s(t, d, v, a):
    """Distance along the track of eq (24)'s trapezoid (triangular when short), written out independently."""
    v = min(v, math.sqrt(a * d))
    tb, tf = v / a, d / v + v / a
    t = np.clip(t, 0.0, tf)
    return np.where(t < tb, 0.5 * a * t ** 2, np.where(t <= tf - tb, v * t - 0.5 * v * tb,
                                                        d - 0.5 * a * (tf - t) ** 2)), tf


@pytest.mark.parametrize("k", range(8))
def test_plan_is_the_straight_segment_on_the_closed_form_trapezoid(k):
    s = RNG.uniform(-50, 50, 2)
    ang = RNG.uniform(-math.pi, math.pi)
    d = RNG.uniform(0.5, 150.0)
    g = s + d * np.array([math.cos(ang), math.sin(ang)])
    start, goal = (s[0], s[1], 0.3), (g[0], g[1], 0.3)  # no turn: the track sets the time
    axes = straight_axes(start, goal, V, A)
    # The along-track speed and acceleration: the largest whose components stay within the per-axis limits.
    cx, cy = abs(math.cos(ang)), abs(math.sin(ang))
    vs, as_ = min(V[0] / cx, V[1] / cy), min(A[0] / cx, A[1] / cy)
    t = np.linspace(-1.0, 200.0, 4001)
    ref_s, tf = _closed_form_s(t, d, vs, as_)
    x, y = axes[0].sample_array(t)[0], axes[1].sample_array(t)[0]
    along, cross = np.array([track_offsets(start, goal, (xi, yi)) for xi, yi in zip(x, y)]).T
    assert np.max(np.abs(cross)) < 1e-9 * max(d, 1.0)
    np.testing.assert_allclose(along, ref_s, atol=1e-9 * d)
    assert axes[0].tf == axes[1].tf == pytest.approx(tf, rel=1e-12)
    # Neither axis beyond its own limits.
    dx, dy = axes[0].sample_array(t)[1], axes[1].sample_array(t)[1]
    assert np.max(np.abs(dx)) <= V[0] * (1 + 1e-12) and np.max(np.abs(dy)) <= V[1] * (1 + 1e-12)


def test_heading_arrives_with_the_track_and_the_slower_one_sets_the_time():
    # Long move, small turn: the heading is timed to the track.
    axes = straight_axes((0, 0, 0.0), (60, -30, 0.4), V, A)
    assert axes[2].tf == pytest.approx(axes[0].tf) and axes[0].tf == axes[1].tf
    # The short way round through 180 deg.
    axes = straight_axes((0, 0, math.radians(170)), (30, 40, math.radians(-170)), V, A)
    assert axes[2].qf - axes[2].q0 == pytest.approx(math.radians(20))
    # Short move, a big turn: the track is timed to the heading, still straight.
    start, goal = (0, 0, 0.0), (3, 4, math.radians(-160))
    axes = straight_axes(start, goal, V, A)
    own = mission_axes(start, goal, V, A, sync=False)
    assert axes[0].tf == pytest.approx(own[2].tf) and axes[0].tf > own[0].tf
    t = np.linspace(0, axes[0].tf, 500)
    x, y = axes[0].sample_array(t)[0], axes[1].sample_array(t)[0]
    assert max(abs(track_offsets(start, goal, p)[1]) for p in zip(x, y)) < 1e-12
    assert (x[-1], y[-1]) == pytest.approx((3, 4))


def test_per_axis_plan_bends_and_the_straight_one_does_not():
    """The issue's example: (0, 0) -> (10, 5) bent by per-axis trapezoids of different shapes."""
    start, goal = (0, 0, 0), (10, 5, 0)
    t = np.linspace(0, 40, 2000)
    bent = independent_axes(start, goal, V, A)
    xb, yb = bent[0].sample_array(t)[0], bent[1].sample_array(t)[0]
    assert max(abs(track_offsets(start, goal, p)[1]) for p in zip(xb, yb)) > 0.3
    st = straight_axes(start, goal, V, A)
    xs, ys = st[0].sample_array(t)[0], st[1].sample_array(t)[0]
    assert max(abs(track_offsets(start, goal, p)[1]) for p in zip(xs, ys)) < 1e-12


def test_track_offsets_sign_and_zero_length():
    assert track_offsets((0, 0), (10, 0), (3, 2)) == pytest.approx((3.0, 2.0))   # left of an eastward track
    assert track_offsets((0, 0), (10, 0), (3, -2)) == pytest.approx((3.0, -2.0))
    assert track_offsets((0, 0), (0, 10), (1, 4)) == pytest.approx((4.0, -1.0))  # east of a northward track: right
    assert track_offsets((1, 1), (1, 1), (4, 5)) == pytest.approx((0.0, 5.0))


def test_paper_mission_keeps_the_per_axis_trapezoids_of_eq_24():
    """(0, 0) -> (100, 100) with equal x and y limits: the straight line IS the paper's per-axis trapezoids."""
    m = load_scenario("paper-sim").mission
    st = straight_axes(m.start, m.goal, m.max_velocity, m.max_acceleration)
    own = independent_axes(m.start, m.goal, m.max_velocity, m.max_acceleration)
    t = np.linspace(0, 130, 1301)
    for a, b in zip(st[:2], own[:2]):
        np.testing.assert_allclose(a.sample_array(t)[0], b.sample_array(t)[0], atol=1e-9)
        assert a.tf == pytest.approx(110.0)


@pytest.fixture(scope="module")
def ten_moves():
    """paper-sim's 10 moves of 5-100 m in random directions (and turns up to 60 deg), in still water and in
    paper-sim-current's current of (0.1, 0.05) m/s with the load estimate on: one batch of the 20 runs (the
    batch costs what one run of it does). Returns {scenario: [(start, goal, pose (K, 3)), ...]}."""
    rng = np.random.default_rng(2112)
    moves = []
    for _ in range(10):
        d, ang = rng.uniform(5.0, 100.0), rng.uniform(-math.pi, math.pi)
        start = (100.0, 100.0, 0.0)
        moves.append((start, (100.0 + d * math.cos(ang), 100.0 + d * math.sin(ang), rng.uniform(-1.0, 1.0))))
    runs, keys = [], []
    for name in ("paper-sim", "paper-sim-current"):
        sc = load_scenario(name)
        for start, goal in moves:
            m = MissionConfig(**{**sc.mission.__dict__, "start": start, "goal": goal, "duration": 150.0})
            runs.append(sc.with_(mission=m))
            keys.append((name, start, goal))
    b = BatchSimulation(runs, record=True)
    b.run()
    out: dict = {}
    for i, (name, start, goal) in enumerate(keys):
        out.setdefault(name, []).append((start, goal, b.run_log(i)["pose"]))
    return out


def _peaks(flown):
    peaks = []
    for start, goal, pose in flown:
        along, cross = (np.array(v) for v in zip(*(track_offsets(start, goal, p) for p in pose)))
        assert along[-1] == pytest.approx(math.dist(start[:2], goal[:2]), abs=0.01)   # it got there
        peaks.append(float(np.max(np.abs(cross))))
    return peaks


def test_cross_track_in_simulation_ten_random_moves_within_1cm(ten_moves):
    """No current: the flown cross-track (true pose against the straight track line) stays within 1 cm."""
    peaks = _peaks(ten_moves["paper-sim"])
    assert max(peaks) <= 0.01, peaks


def test_cross_track_in_the_current_within_5cm(ten_moves):
    """The same moves in a current of (0.1, 0.05) m/s (issue 20's), the load estimate b_hat on from rest: the
    cross-track stays within 5 cm (measured: 6 mm at most, in the first seconds while the estimate settles)."""
    sc = load_scenario("paper-sim-current")
    assert sc.vessel.current == (0.1, 0.05) and any(sc.controller.gamma_bias)
    peaks = _peaks(ten_moves["paper-sim-current"])
    assert max(peaks) <= 0.05, peaks
