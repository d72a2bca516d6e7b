"""The loop's re-grasp stations for a transit the longer way round (console.loop.placement): a tug takes the
shorter way to any station, so while more than 0.4 perimeter of a transit is left the loop sends it a waypoint on
the plan's way (engine.placement.transit_target), then its station."""

import pytest

from console.loop.control import ControlLoop
from engine import Hull, load_scenario
from engine.placement import Perimeter

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def loop_and_perimeter():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50)   # not started: its methods only
    hull = loop.scenario.hull
    return loop, Perimeter(Hull(hull.vertices, "hull", recenter=False))


def _row(per, s0, d, s_at):
    end = per.point([per.wrap(s0 + d)])[0]
    at = per.point([per.wrap(s_at)])[0]
    return {"s0_m": s0, "d_m": d, "x": float(end[0]), "y": float(end[1]), "at_x": float(at[0]),
            "at_y": float(at[1])}


def test_longer_way_gets_a_waypoint_on_the_plans_way_then_the_station(loop_and_perimeter):
    loop, per = loop_and_perimeter
    P = per.length
    s0, d = 0.1 * P, -0.7 * P                      # backwards round, 0.7 of the hull
    g = _row(per, s0, d, s0)
    x, y = loop.placement.transit_point(g, P)               # not left yet: a quarter perimeter back
    want = per.point([per.wrap(s0 - 0.25 * P)])[0]
    assert (x, y) == pytest.approx(tuple(want), abs=1e-9)
    g = _row(per, s0, d, s0 - 0.35 * P)            # 0.35 P left: its station itself
    assert loop.placement.transit_point(g, P) == (g["x"], g["y"])
    g = _row(per, s0, 0.3 * P, s0)                 # a short transit: the station at once
    assert loop.placement.transit_point(g, P) == (g["x"], g["y"])
