"""The loop's cross-track and along-track (issue 21 item 1), on a loop stepped by hand: published while
tracking against the plan's straight track line, None when holding; checked against the geometry written out."""

import math

import pytest
from loopstep import _do

from console.loop.commands import Hold, SetGoal
from console.loop.control import ControlLoop
from engine import load_scenario

pytestmark = pytest.mark.unit


def test_cross_and_along_track_while_tracking_none_when_holding():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50)
    s = loop.snapshot
    assert s.cross_track_m is None and s.along_track_m is None
    plan = _do(loop, SetGoal(x=-8.0, y=6.0, psi=0.2, station="a"))
    (x0, y0, _), (xg, yg, _) = plan["start"], plan["goal"]
    d = math.hypot(xg - x0, yg - y0)
    worst = 0.0
    for _ in range(600):
        loop.step()
        s = loop.snapshot
        assert s.mode == "track"
        px, py = s.pose[0] - x0, s.pose[1] - y0
        ux, uy = (xg - x0) / d, (yg - y0) / d
        assert s.along_track_m == pytest.approx(px * ux + py * uy, abs=1e-12)
        assert s.cross_track_m == pytest.approx(ux * py - uy * px, abs=1e-12)   # left of travel positive
        worst = max(worst, abs(s.cross_track_m))
        d_state = s.as_dict()
        assert d_state["cross_track_m"] == s.cross_track_m and d_state["along_track_m"] == s.along_track_m
    assert s.along_track_m > 1.0 and worst < 0.01
    _do(loop, Hold(station="a"))
    s = loop.snapshot
    assert s.cross_track_m is None and s.along_track_m is None
