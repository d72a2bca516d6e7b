"""POST /api/route/plan against a real console (uvicorn) on a scenario with an area and a quay (issue 21)."""

import math
from importlib import resources

import httpx
import pytest
from serverutil import running_console, wait_until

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
    with running_console(tmp_path, scenario=str(path), record=False) as (_svc, c, base):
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


def test_a_goal_is_a_one_leg_route(tmp_path):
    """POST /api/goal is a one-leg route named "goal": GET /api/route follows it, it pauses and resumes like any
    route, it ends done on station, all in the /route channel, without route events of its own beyond the
    operator's pause and resume (the goal and on-station events tell it)."""
    from console.loop import LockstepClock
    from console.recording import Recording

    with running_console(tmp_path, rate_hz=50.0, clock=LockstepClock()) as (svc, c, _base):
        assert c.post("/api/goal", json={"x": 30.0, "y": 5.0, "psi_deg": 0.0}).status_code == 200
        r = c.get("/api/route").json()
        assert (r["name"], r["state"], r["leg"], len(r["legs"])) == ("goal", "running", 1, 1), r
        assert r["legs"][0]["to"] == {"x": 30.0, "y": 5.0, "psi_deg": 0.0} and r["eta_s"] > 0
        assert c.post("/api/route/pause").json()["state"] == "paused"
        assert c.get("/api/state").json()["mode"] == "hold"
        assert c.post("/api/route/resume").json()["state"] == "running"
        wait_until(lambda: c.get("/api/route").json()["state"] == "done", timeout=60, what="the goal's route done")
        assert c.get("/api/state").json()["mode"] == "on_station"
        route_events = [e["message"] for e in c.get("/api/state").json()["events"] if e["kind"] == "route"]
        assert len(route_events) == 2 and "paused" in route_events[0] and "resumed" in route_events[1], route_events
        # A route replaces a goal quietly; a goal replaces a route and says so.
        assert c.post("/api/route", json={"waypoints": [{"x": 0.0, "y": 0.0, "psi_deg": 0.0}]}).status_code == 200
        assert c.post("/api/goal", json={"x": 5.0, "y": 0.0, "psi_deg": 0.0}).status_code == 200
        msgs = [e["message"] for e in c.get("/api/state").json()["events"] if e["kind"] == "route"]
        assert any("aborted on leg 1: a goal from" in m for m in msgs), msgs
        assert c.get("/api/route").json()["name"] == "goal"
        path = svc.loop.recorder.path
    changes = [m["change"] for _, m in Recording.open(path).messages("/route")]
    assert changes[:4] == ["loaded", "paused", "resumed", "done"], changes
