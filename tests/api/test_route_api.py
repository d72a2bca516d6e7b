"""POST /api/route/plan against a real console (uvicorn) on a scenario with an area and a quay (issue 21)."""

import math
from importlib import resources

import httpx
import pytest
from serverutil import running_console

from engine import load_scenario
from engine.trajectory import Trajectory, straight_axes
from engine.zones import check_trajectory

pytestmark = pytest.mark.process

CHART = """
[area]
polygon = [[-30.0, -30.0], [120.0, -30.0], [120.0, 120.0], [-30.0, 120.0]]

[[nogo]]
name = "quay"
polygon = [[10.0, -5.0], [20.0, -5.0], [20.0, 30.0], [10.0, 30.0]]
margin_m = 1.5
"""


def harbour(tmp_path):
    text = (resources.files("engine") / "scenarios" / "paper-sim.toml").read_text() + CHART
    p = tmp_path / "harbour.toml"
    p.write_text(text)
    return p


def test_route_plan_goes_round_the_quay_and_refuses_a_goal_on_it(tmp_path):
    path = harbour(tmp_path)
    sc = load_scenario(path)
    with running_console(tmp_path, scenario=str(path), record=False) as (svc, c, base):
        assert httpx.post(base + "/api/route/plan", json={"to": {"x": 40, "y": 0}}).status_code == 401
        r = c.post("/api/route/plan", json={"to": {"x": 40.0, "y": 0.0, "psi_deg": 30.0}})
        assert r.status_code == 200, r.text
        body = r.json()
        wps = body["waypoints"]
        assert len(wps) >= 2 and wps[-1] == pytest.approx({"x": 40.0, "y": 0.0, "psi_deg": 30.0})
        assert body["zones"] == ["quay"] and body["length_m"] > 40.0
        # Every leg, planned on the straight line, keeps the swept hull 1.5 m off the quay.
        pose = (body["from"]["x"], body["from"]["y"], math.radians(body["from"]["psi_deg"]))
        for w in wps:
            goal = (w["x"], w["y"], math.radians(w["psi_deg"]))
            check_trajectory(sc.chart, sc.hull.vertices,
                             Trajectory(0.0, pose, goal, straight_axes(pose, goal, (1, 1, 0.1), (0.1, 0.1, 0.0175))))
            pose = goal
        # Nothing moved, nothing planned.
        assert c.get("/api/state").json()["mode"] == "hold"
        r = c.post("/api/route/plan", json={"to": {"x": 15.0, "y": 10.0}})
        assert r.status_code == 422 and "quay" in r.json()["error"]
        r = c.post("/api/route/plan", json={"to": {"x": 15.0}})
        assert r.status_code == 422 and "to.y" in r.json()["error"]
        # The one-goal path is refused across the quay, naming it.
        r = c.post("/api/goal", json={"x": 40.0, "y": 0.0})
        assert r.status_code == 422 and "quay" in r.json()["error"]
