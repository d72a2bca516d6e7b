"""engine.placement, `tugswarm place` and re-grasp in simulation, checked against independent computations: the
attainable set's facets from qhull on its 2^N corner points and its support values by LP (scipy linprog)."""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

from engine import PAPER_LAYOUT, Hull, Layout, Simulation, load_scenario
from engine.placement import (
    Perimeter,
    PlacementError,
    default_length,
    demand_factor,
    design_wrenches,
    inradius,
    layout_quality,
    place,
    plan_regrasp,
    transit_done,
    transit_target,
)

ROOT = Path(__file__).resolve().parents[2]
HULL = Hull.paper_sim()
L = 0.6  # half the paper hull's largest dimension


def paper_layout() -> Layout:
    r, th, al = np.array(PAPER_LAYOUT).T
    return Layout.polar(r, np.radians(th), np.radians(al), 50.0)


# ---------------------------------------------------------------------------------------------------------
# the independent check: facets by qhull, support values by LP


def lp_support(S, u, n) -> float:
    """max n . S x over 0 <= x <= u, by linprog."""
    r = linprog(-(n @ S), bounds=[(0.0, float(ui)) for ui in u], method="highs")
    assert r.status == 0, r.message
    return -r.fun


def lp_inradius(B, u_max, length=L) -> float:
    """Radius of the largest ball about 0 inside diag(1, 1, 1/L) B [0, u]^N: qhull's facets of the corner points,
    each facet's offset by LP. 0 when the set is flat (no closure) or 0 is on its boundary."""
    B = np.asarray(B, float)
    u = np.broadcast_to(np.asarray(u_max, float), (B.shape[1],))
    S = B * np.array([[1.0], [1.0], [1.0 / length]])
    corners = np.array(list(itertools.product([0.0, 1.0], repeat=B.shape[1]))) * u
    try:
        hull = ConvexHull(corners @ S.T)
    except QhullError:
        return 0.0
    normals = np.unique(np.round(hull.equations[:, :3], 12), axis=0)
    return max(0.0, min(lp_support(S, u, n) for n in normals))


def lp_scale(B, u_max, w) -> float:
    """Largest s with s w attainable, by LP."""
    n = B.shape[1]
    r = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([B, -np.asarray(w, float)[:, None]]), b_eq=np.zeros(3),
                bounds=[(0, float(ui)) for ui in np.broadcast_to(u_max, (n,))] + [(0, None)], method="highs")
    assert r.status == 0, r.message
    return float(r.x[-1])


def lp_closure(B) -> bool:
    if np.linalg.matrix_rank(B) < 3:
        return False
    r = linprog(np.zeros(B.shape[1]), A_eq=B, b_eq=np.zeros(3), bounds=(1, None), method="highs")
    return r.status == 0


# ---------------------------------------------------------------------------------------------------------
# the objective


@pytest.mark.unit
def test_paper_layout_figure():
    lay = paper_layout()
    q = layout_quality(lay, L)
    assert q.capability == pytest.approx(lp_inradius(lay.B, 50.0), rel=1e-9)
    assert q.capability == pytest.approx(15.16, abs=0.01)
    assert q.eq6 == pytest.approx(9.38, abs=0.01)
    assert default_length(HULL) == pytest.approx(L)
    # no redundancy: every single loss breaks closure
    assert q.loss_closure == (False,) * 6 and q.loss_capability == (0.0,) * 6
    assert all(not lp_closure(np.delete(lay.B, i, axis=1)) for i in range(6))


@pytest.mark.unit
def test_objective_against_lp_on_random_layouts():
    rng = np.random.default_rng(3)
    per = Perimeter(HULL)
    for _ in range(8):
        n = int(rng.integers(4, 8))
        s = rng.uniform(0, per.length, n)
        a = rng.uniform(0, 2 * np.pi, n)
        u = rng.uniform(10, 60, n)
        B = Layout(per.point(s), a, u).B
        assert inradius(B, u, L) == pytest.approx(lp_inradius(B, u), rel=1e-8, abs=1e-9)
        losses = [lp_inradius(np.delete(B, i, axis=1), np.delete(u, i)) for i in range(n)]
        assert inradius(B, u, L, tolerate=1) == pytest.approx(min(losses), rel=1e-8, abs=1e-9)
        W = rng.normal(size=(5, 3)) * [10, 10, 2]
        if inradius(B, u, L) > 0:
            assert demand_factor(B, u, W, L) == pytest.approx(min(lp_scale(B, u, w) for w in W), rel=1e-7)


@pytest.mark.unit
def test_placement_beats_paper_and_matches_lp():
    pl = place(HULL, [50.0] * 6, seed=0)
    lay = pl.layout
    assert pl.value == pytest.approx(lp_inradius(lay.B, 50.0), rel=1e-9)
    assert pl.value >= 3 * 15.16  # the paper's layout (23): 15.16 N on the same objective
    assert pl.quality.eq6 > 9.38
    # every contact on the hull, pushing within the allowed directions, spaced
    per = Perimeter(HULL)
    np.testing.assert_allclose(per.point(per.project(lay.points)), lay.points, atol=1e-12)
    for s, al in zip(pl.s, lay.alpha):
        lo, hi = per.allowed(s, 0.0)
        assert lo - 1e-9 <= al <= hi + 1e-9 or lo - 1e-9 <= al + 2 * np.pi <= hi + 1e-9 \
            or lo - 1e-9 <= al - 2 * np.pi <= hi + 1e-9
    d = per.arc_distance(pl.s[:, None], pl.s[None, :]) + np.eye(6) * 10
    assert d.min() >= pl.spacing - 1e-9


@pytest.mark.unit
def test_placement_started_from_the_paper_never_worse():
    pl = place(HULL, [50.0] * 6, seed=1, initial=[paper_layout()], starts=0, kicks=0)
    assert pl.value >= 15.16


@pytest.mark.unit
def test_tolerate_one_every_single_loss_keeps_closure_lp():
    pl = place(HULL, [50.0] * 6, tolerate=1, seed=0)
    B = pl.layout.B
    losses = [lp_inradius(np.delete(B, i, axis=1), 50.0) for i in range(6)]
    assert all(lp_closure(np.delete(B, i, axis=1)) for i in range(6))
    assert pl.value == pytest.approx(min(losses), rel=1e-8)
    assert pl.value > 10.0  # N = 6 is the smallest swarm that tolerates a single loss on this hull
    assert pl.quality.redundant and pl.quality.worst == int(np.argmin(losses))


@pytest.mark.unit
def test_five_tugs_cannot_tolerate_a_loss():
    pl = place(HULL, [50.0] * 5, tolerate=1, seed=0, starts=4, kicks=2)
    assert pl.value == 0.0
    assert not pl.quality.redundant


@pytest.mark.unit
def test_deterministic_under_seed_and_unequal_limits():
    u = [50.0, 50.0, 30.0, 30.0, 80.0, 80.0, 50.0]
    a = place(HULL, u, seed=7, starts=3, kicks=2)
    b = place(HULL, u, seed=7, starts=3, kicks=2)
    np.testing.assert_array_equal(a.s, b.s)
    np.testing.assert_array_equal(a.layout.alpha, b.layout.alpha)
    np.testing.assert_array_equal(a.layout.u_max, u)
    assert a.value == pytest.approx(lp_inradius(a.layout.B, u), rel=1e-9)


@pytest.mark.unit
def test_demand_objective_against_lp():
    W = design_wrenches([[5.9, 13.5, 0.0], [-5.9, -13.5, 0.0]], drag=(4, 10, 1), current=1.0)
    pl = place(HULL, [50.0] * 6, objective="demand", demand=W, seed=0, starts=4, kicks=2)
    B = pl.layout.B
    assert pl.value == pytest.approx(min(lp_scale(B, 50.0, w) for w in W), rel=1e-6)
    assert pl.value > demand_factor(paper_layout().B, 50.0, W, L)


@pytest.mark.unit
def test_bad_inputs():
    with pytest.raises(PlacementError, match="at least 4"):
        place(HULL, [50.0] * 3)
    with pytest.raises(PlacementError, match="does not fit"):
        place(HULL, [50.0] * 6, spacing=1.0)
    with pytest.raises(PlacementError, match="demand"):
        place(HULL, [50.0] * 6, objective="demand")


# ---------------------------------------------------------------------------------------------------------
# re-grasp


@pytest.mark.unit
@pytest.mark.parametrize("frac", [0.3, 0.45, 0.55, 0.7, 0.95, -0.55, -0.8])
def test_a_longer_way_round_transit_is_steered_by_waypoints(frac):
    """A tug goes to any station by the shorter way (tugsim's rule, as a real tug's); sent transit_target's
    points every step, it follows the plan's way round, never backwards, and ends on its station; transit_done
    measures what it covered."""
    per = Perimeter(HULL)
    P = per.length
    for s0 in (0.0, 0.37 * P, 0.81 * P):
        d = frac * P
        s, moved, step = s0, 0.0, P / 200      # the tug's arc position and signed distance covered
        for _ in range(2000):
            tgt = transit_target(per, s0, d, s)
            short = (tgt - s + P / 2) % P - P / 2   # the shorter way to what it was sent
            if abs(short) < 1e-12:
                break
            dv = math.copysign(min(step, abs(short)), short)
            assert dv * d > 0, (s0, frac, moved)    # never the other way round
            s, moved = float(per.wrap(s + dv)), moved + dv
            # transit_done (the re-grasp's progress) is the arc covered, in the plan's direction
            assert transit_done(per, s0, d, s) == pytest.approx(abs(moved), abs=1e-9)
        assert moved == pytest.approx(d, abs=1e-9) and abs(((s - (s0 + d)) + P / 2) % P - P / 2) < 1e-9
        # Waypoints only when needed: a transit under 0.4 P is sent its station at once.
        if abs(frac) <= 0.4:
            assert transit_target(per, s0, d, s0) == pytest.approx(float(per.wrap(s0 + d)))
    # Just behind its start (a report's noise) counts as not yet left, not as most of the way round.
    assert transit_target(per, 0.0, 0.7 * P, per.wrap(-1e-6)) == pytest.approx(float(per.wrap(0.25 * P - 1e-6)))


@pytest.mark.unit
def test_regrasp_plan_least_transit_no_passing():
    mask = np.ones(6, bool)
    mask[3] = False
    plan = plan_regrasp(HULL, paper_layout(), mask, t0=40.0, speed=0.5)
    B = plan.apply(paper_layout(), np.ones(plan.tugs.size, bool)).B[:, plan.tugs]
    assert plan.capability_before == 0.0
    assert plan.capability_after == pytest.approx(lp_inradius(B, 50.0), rel=1e-9) and plan.capability_after > 10
    assert plan.transit_m == pytest.approx(plan.assignment_m, abs=1e-9)  # the LSA optimum, executed order-preserving
    per = Perimeter(HULL)
    P = per.length
    # the survivors' cyclic order never changes and no two tugs meet
    ts = np.linspace(40.0, 40.0 + plan.duration, 400)
    order0 = None
    for t in ts:
        s = plan.s_at(t)
        o = np.argsort(s)
        rot = np.roll(o, -int(np.argmin(o)))
        order0 = rot if order0 is None else order0
        np.testing.assert_array_equal(rot, order0)
        gaps = np.diff(np.r_[np.sort(s), np.sort(s)[0] + P])
        assert gaps.min() > 0.05
    assert np.all(~plan.moving(40.0 + plan.duration + 1e-9))


@pytest.fixture(scope="module")
def lost_tug_runs(tmp_path_factory):
    """paper-sim with tug 3 (id 3 = layout index 2, the issue's) or tug 4 (index 3: the worst loss) lost at 40 s,
    with and without re-grasp."""
    base = (ROOT / "engine" / "scenarios" / "paper-sim.toml").read_text().replace(
        "duration = 130.0", "duration = 250.0")
    out = {}
    d = tmp_path_factory.mktemp("regrasp")
    for tid in (3, 4):
        for rg in (True, False):
            p = d / f"rg-{tid}-{rg}.toml"
            p.write_text(base + f"\n[faults]\nregrasp = {'true' if rg else 'false'}\ntug_speed = 0.5\n"
                                f"lost = [{{ id = {tid}, at_s = 40.0 }}]\n")
            sim = Simulation(load_scenario(p))
            sim.run()
            out[tid, rg] = sim
    return out


@pytest.mark.unit
@pytest.mark.parametrize("tid", [3, 4])
def test_regrasp_mission_reaches_goal(lost_tug_runs, tid):
    sim = lost_tug_runs[tid, True]
    s = sim.summary()
    assert s["final_position_error_m"] < 0.05
    assert len(s["regrasp"]) == 1 and s["regrasp"][0]["done_s"] is not None
    plan = sim.regrasps[0]
    # moving tugs push nothing; the lost tug never pushes again
    L_ = sim.log
    t = L_.t[: L_.n]
    for j, i in enumerate(plan.tugs):
        during = (t > plan.t0 + 1e-9) & (t < plan.arrival[j] - 1e-9)
        assert np.all(L_.thrust[: L_.n][during, i] == 0.0)
    assert np.all(L_.thrust[: L_.n][t >= 40.0, tid - 1] == 0.0)
    kinds = [e.kind for e in sim.events]
    assert "regrasp" in kinds and any("mission resumed" in e.message for e in sim.events)
    # events name tugs by id (1..N in the scenario's order), like the console's
    msgs = [e.message for e in sim.events]
    assert f"tug {tid} lost" in msgs, msgs
    moved = [i + 1 for i in plan.tugs[np.abs(plan.d) > 1e-9]]
    assert any(m.startswith(f"re-grasp: tug(s) {', '.join(map(str, moved))} move") for m in msgs), msgs
    assert s["regrasp"][0]["ids"] == [i + 1 for i in plan.tugs] and tid not in s["regrasp"][0]["ids"]


@pytest.mark.unit
@pytest.mark.parametrize(("tid", "off_m"), [(3, 0.1), (4, 10.0)])
def test_without_regrasp_the_goal_is_not_reached(lost_tug_runs, tid, off_m):
    s = lost_tug_runs[tid, False].summary()
    assert s["final_position_error_m"] > off_m and s["regrasp"] == []


# ---------------------------------------------------------------------------------------------------------
# the command


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, env=os.environ | {"PYTHONPATH": str(ROOT)}, timeout=300)


@pytest.mark.parametrize(("args", "words"), [
    (["--tugs", "3"], "at least 4"),
    (["--tugs", "5", "--tolerate", "2"], "survive losing 2"),
    (["--tugs", "6", "--spacing", "1.0"], "does not fit"),
    (["--tugs", "6", "--scenario", "no-such-scenario"], "no such built-in scenario"),
])
@pytest.mark.process  # runs `tugswarm place` as a process
def test_place_cli_errors(args, words):
    p = run("place", *args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], p.stderr


@pytest.mark.process  # runs `tugswarm place` as a process
def test_place_cli_writes_a_loadable_scenario(tmp_path):
    out = tmp_path / "placed.toml"
    p = run("place", "--tugs", "6", "--tolerate", "1", "--out", str(out), "--json")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["before"]["redundant"] is False and r["after"]["redundant"] is True
    assert r["before"]["capability_n"] == pytest.approx(15.16, abs=0.01)
    sc = load_scenario(out)
    assert sc.layout.n == 6 and sc.hull.name == "paper-sim hexagon"
    np.testing.assert_allclose(sc.layout.points, r["layout"]["points"], atol=1e-12)
    B = sc.layout.B
    assert r["after"]["value"] == pytest.approx(min(lp_inradius(np.delete(B, i, axis=1), 50.0) for i in range(6)),
                                                rel=1e-7)
    h = run("place", "--tugs", "8")
    assert h.returncode == 0 and "eq (6)" in h.stdout and "worst tug" in h.stdout and "before" in h.stdout


# ---------------------------------------------------------------------------------------------------------
# the heat map: one more tug


@pytest.mark.unit
@pytest.mark.parametrize(("lost", "tolerate"), [(None, 0), (2, 0), (None, 1)])
def test_heat_map_against_lp(lost, tolerate):
    from engine.placement import heat_map
    lay = paper_layout()
    avail = np.ones(6, bool)
    if lost is not None:
        avail[lost] = False
    hm = heat_map(HULL, lay, avail, tolerate=tolerate)
    assert hm.s.size >= 200 and np.all(np.diff(hm.s) > 0) and hm.u_add == 50.0
    B0 = lay.B[:, avail]

    def lp_value(B):
        if tolerate == 0:
            return lp_inradius(B, 50.0)
        return min(lp_inradius(np.delete(B, i, axis=1), 50.0) for i in range(B.shape[1]))

    assert hm.base == pytest.approx(lp_value(B0), abs=1e-9)
    per = Perimeter(HULL)
    rng = np.random.default_rng(1)
    picks = {hm.best, int(np.argmin(hm.gain)), *rng.choice(hm.s.size, 5, replace=False).tolist()}
    for j in picks:
        col = Layout(hm.points[j:j + 1], hm.alpha[j:j + 1], 50.0).B
        assert hm.value[j] == pytest.approx(lp_value(np.hstack([B0, col])), rel=1e-7, abs=1e-7)
        assert hm.gain[j] == pytest.approx(max(0.0, hm.value[j] - hm.base), abs=1e-12)
    # at a corner the best of its normal cone is taken: no direction there does better (LP over a fan)
    k = next(j for j in range(hm.s.size) if per.vertex_at(hm.s[j]) >= 0)
    lo, hi = per.allowed(hm.s[k], 0.0)
    fan = [lp_value(np.hstack([B0, Layout(hm.points[k:k + 1], [a], 50.0).B])) for a in np.linspace(lo, hi, 7)]
    assert hm.value[k] >= max(fan) - 1e-7
    if lost is None:
        # the paper's layout is point-symmetric (h(n) = h(-n) on its binding directions): one more tug anywhere
        # adds exactly nothing to the capability (checked by LP above); the soft gain still ranks the stations
        assert hm.gain.max() < 1e-9 and hm.soft_gain.max() > 2 * hm.soft_gain.min() > 0
    else:
        assert hm.gain.max() > 10.0 and hm.gain[hm.best] == hm.gain.max()
    assert np.all(hm.soft_gain >= 0)


@pytest.mark.unit
def test_heat_map_bad_input():
    from engine.placement import heat_map
    with pytest.raises(PlacementError, match="available"):
        heat_map(HULL, paper_layout(), [True] * 5)
    with pytest.raises(PlacementError, match="u_add"):
        heat_map(HULL, paper_layout(), u_add=-1.0)
