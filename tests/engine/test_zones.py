"""Operating area and no-go zones (issue 21 item 2): parsing with errors naming the field, goals refused naming
the zone or the area (checked against an independent dense sweep with shapely), and the loop's refusal and
area alarm."""

import math
import tomllib
from importlib import resources

import numpy as np
import pytest
import shapely
from loopstep import _do, _refused
from shapely.geometry import Polygon

from console.loop.commands import SetGoal
from console.loop.control import ControlLoop
from engine import ScenarioError, build_autopilot, parse_scenario
from engine.trajectory import Unreachable
from engine.zones import hull_polygons, hull_reach

pytestmark = pytest.mark.unit

BASE = tomllib.loads((resources.files("engine") / "scenarios" / "paper-sim.toml").read_text())
QUAY = [[10.0, 10.0], [20.0, 10.0], [20.0, 30.0], [10.0, 30.0]]
AREA = [[-30.0, -30.0], [120.0, -30.0], [120.0, 120.0], [-30.0, 120.0]]


def scenario(area=AREA, nogo=({"name": "quay", "polygon": QUAY, "margin_m": 1.0},), **mission):
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    if area is not None:
        d["area"] = {"polygon": area}
    if nogo is not None:
        d["nogo"] = [dict(z) for z in nogo]
    d["mission"] = {**d["mission"], **mission}
    return parse_scenario(d, "test.toml")


def _errs(**kw):
    with pytest.raises(ScenarioError) as e:
        scenario(**kw)
    return str(e.value)


def test_parsing_and_errors_naming_the_field():
    sc = scenario()
    assert sc.chart.area is not None and [z.name for z in sc.chart.nogo] == ["quay"]
    assert sc.chart.nogo[0].margin_m == 1.0
    assert sc.to_dict()["nogo"][0]["name"] == "quay"
    assert "area.polygon: expected a list of at least 3" in _errs(area=[[0, 0], [1, 1]])
    assert "area.polygon[1]: expected [x, y]" in _errs(area=[[0, 0], [1, "a"], [2, 2]])
    assert "not a simple polygon" in _errs(area=[[0, 0], [10, 10], [10, 0], [0, 10]])   # a bow tie
    assert "nogo[0].name: missing" in _errs(nogo=[{"polygon": QUAY}])
    assert "nogo[0].margin_m: must be >= 0" in _errs(nogo=[{"name": "q", "polygon": QUAY, "margin_m": -1}])
    assert "nogo[1].name" in _errs(nogo=[{"name": "q", "polygon": QUAY}, {"name": "q", "polygon": QUAY}])
    assert "nogo[0].depth: unknown field" in _errs(nogo=[{"name": "q", "polygon": QUAY, "depth": 3}])
    assert "nogo[0] ('q').polygon: expected a list" in _errs(nogo=[{"name": "q", "polygon": [[0, 0]]}])
    assert scenario(area=None, nogo=None).chart.empty


def _dense_clearance(sc, plan_traj, zone):
    """Independent: the hull at 3000 poses along the plan, unioned, its distance to the zone."""
    t = np.linspace(plan_traj.t0, plan_traj.t0 + plan_traj.duration, 3000)
    P, _, _ = plan_traj.sample_array(t)
    return float(shapely.union_all(hull_polygons(sc.hull.vertices, P)).distance(Polygon(zone)))


def test_goals_across_the_quay_are_refused_naming_it_and_clear_ones_pass():
    sc = scenario()
    ap = build_autopilot(sc)
    start = (0.0, 0.0, 0.0)
    with pytest.raises(Unreachable, match="no-go zone 'quay'"):
        ap.plan(0.0, start, (30.0, 40.0, 0.0))          # straight through the quay
    # Passing close: within the margin of 1 m (the hull is under 1 m across): refused; further off: accepted.
    reach = hull_reach(sc.hull.vertices)
    for x_line, ok in ((10.0 - reach - 0.5, False), (10.0 - reach - 1.2, True)):
        goal = (x_line, 40.0, 0.0)
        s = (x_line, 0.0, 0.0)
        if ok:
            p = ap.plan(0.0, s, goal)
            assert _dense_clearance(sc, p.trajectory, QUAY) >= 1.0
        else:
            with pytest.raises(Unreachable, match="quay"):
                ap.plan(0.0, s, goal)
    # Leaving the area: the centre must stay the reach inside.
    with pytest.raises(Unreachable, match="operating area"):
        ap.plan(0.0, start, (120.0 - reach / 2, 0.0, 0.0))
    ap.plan(0.0, start, (120.0 - reach - 0.05, 0.0, 0.0))
    # Regulate goals are checked on the straight way there too.
    with pytest.raises(Unreachable, match="quay"):
        ap.regulate(0.0, (15.0, 20.0, 0.0), start=start)


def test_the_loop_refuses_with_422_naming_the_zone_and_alarms_outside_the_area():
    loop = ControlLoop(scenario(), rate_hz=50)
    r = _refused(loop, SetGoal(x=30.0, y=40.0, psi=0.0, station="a"))
    assert r.status == 422 and "quay" in r.reason
    assert any(e["kind"] == "refusal" and "quay" in e["message"] for e in loop.snapshot.events)
    assert loop.snapshot.mode != "track"
    _do(loop, SetGoal(x=-5.0, y=5.0, psi=0.0, station="a"))
    assert not any("operating area" in a for a in loop.snapshot.alarms)
    # Start outside the area (an area beside the start): the alarm stands from the first tick.
    far = [[50.0, 50.0], [90.0, 50.0], [90.0, 90.0], [50.0, 90.0]]
    loop = ControlLoop(scenario(area=far, nogo=None), rate_hz=50)
    loop.step()
    s = loop.snapshot
    assert any("outside the operating area" in a for a in s.alarms)
    want = math.hypot(50.0 + hull_reach(loop.scenario.hull.vertices), 50.0 + hull_reach(loop.scenario.hull.vertices))
    text = next(a for a in s.alarms if "operating area" in a)
    assert f"{want:.2f} m beyond" in text
    assert any(a["key"] == "area" for a in s.alarm_list)


# Re-grasp transits (issue 21 item 3): a tug's path along the hull, swept by its reach, against the zones -------
PONTOON = [[-0.1, -0.29], [0.1, -0.29], [0.1, -1.0], [-0.1, -1.0]]   # 0.10 m below the hull's bottom edge


def _rect_distance(p, rect):
    """Distance from points p (k, 2) to an axis-aligned rectangle, written out (0 inside)."""
    r = np.asarray(rect)
    lo, hi = r.min(axis=0), r.max(axis=0)
    dx = np.maximum(np.maximum(lo[0] - p[:, 0], 0.0), p[:, 0] - hi[0])
    dy = np.maximum(np.maximum(lo[1] - p[:, 1], 0.0), p[:, 1] - hi[1])
    return np.hypot(dx, dy)


def test_transits_along_the_hull_against_a_zone_by_the_tugs_reach():
    from engine.placement import Perimeter
    from engine.zones import TUG_REACH_FRACTION, check_transits, tug_reach

    sc = scenario(area=None, nogo=({"name": "pontoon", "polygon": PONTOON},))
    per = Perimeter(sc.hull)
    reach = tug_reach(sc.hull.vertices)
    assert reach == pytest.approx(TUG_REACH_FRACTION * hull_reach(sc.hull.vertices))
    bottom = per.point(np.linspace(0.50, 0.80, 31))      # along the bottom edge (y = -0.19): 0.10 m from it
    top = per.point(np.linspace(1.80, 2.05, 26))         # along the top edge: 0.48 m from it
    assert _rect_distance(bottom, PONTOON).min() == pytest.approx(0.10, abs=1e-9)
    with pytest.raises(Unreachable) as e:
        check_transits(sc.chart, (0.0, 0.0, 0.0), [(4, bottom)], reach)
    assert "tug 4's transit along the hull passes 0.10 m from no-go zone 'pontoon'" in str(e.value)
    check_transits(sc.chart, (0.0, 0.0, 0.0), [(5, top)], reach)            # clear by more than the reach
    check_transits(sc.chart, (0.0, 0.0, 0.0), [(4, bottom)], 0.05)          # a shorter tug passes
    # The barge turned half round: the bottom edge now faces north, the top one the pontoon.
    with pytest.raises(Unreachable, match="tug 5's transit"):
        check_transits(sc.chart, (0.0, 0.0, math.pi), [(4, bottom), (5, top)], reach)
    # A zone's margin adds to the reach.
    far = scenario(area=None, nogo=({"name": "pontoon", "polygon": PONTOON, "margin_m": 0.4},))
    with pytest.raises(Unreachable, match=r"must stay 0.4 m clear"):
        check_transits(far.chart, (0.0, 0.0, 0.0), [(5, top)], reach)


def test_the_loop_refuses_a_regrasp_whose_transit_passes_the_zone_naming_tug_and_zone():
    from console.loop.commands import AcceptRegrasp

    loop = ControlLoop(scenario(area=None, nogo=({"name": "pontoon", "polygon": PONTOON},)), rate_hz=50)
    loop.step()
    rows = [{"id": t.id, "name": t.name, "moving": t.id == 2, "arrived": t.id != 2, "s0_m": 0.50,
             "d_m": 0.30 if t.id == 2 else 0.0} for t in loop.snapshot.tugs]
    loop.placement.rg = {"id": 7, "state": "proposed", "tugs": rows}    # a proposal as the loop makes one, by hand
    r = _refused(loop, AcceptRegrasp(plan=7, station="a"))
    assert r.status == 409
    assert r.reason.startswith("re-grasp 7: tug 2's transit along the hull passes 0.10 m from no-go zone 'pontoon'")
    assert loop.placement.rg["state"] == "proposed"                     # nothing moved
