"""The REST API against a real uvicorn server on a free port, with the real control loop behind it."""

import math
import threading
import time

import httpx
import numpy as np
import pytest
from serverutil import TOKEN, running_console, wait_until

from console.loop.clock import LockstepClock
from console.server import ApiThread, build, close_services
from engine import load_scenario

pytestmark = pytest.mark.process


@pytest.fixture
def console(tmp_path):
    with running_console(tmp_path, rate_hz=100.0) as c:
        yield c


def test_goal_accepted_and_reached(tmp_path):
    with running_console(tmp_path, rate_hz=100.0, clock=LockstepClock()) as (svc, c, _):
        _goal_accepted_and_reached(svc, c)


def _goal_accepted_and_reached(svc, c):
    r = c.post("/api/goal", json={"x": 3.0, "y": 2.0, "psi_deg": 10.0})
    assert r.status_code == 200, r.text
    plan = r.json()
    assert plan["slowed"] is False and plan["duration_s"] > 0
    # On the lockstep clock: wait for the arrival (mode on_station: no longer "track" forever), which must come
    # within a few seconds of mission time after the trapezoid ends.
    t_goal = c.get("/api/state").json()["t"]
    s = wait_until(lambda: (st := c.get("/api/state").json())["mode"] == "on_station" and st,
                   timeout=plan["duration_s"] + 30, what="on station")
    assert s["goal"][:2] == [3.0, 2.0]
    assert s["t"] - t_goal < plan["duration_s"] + 10.0, (s["t"], t_goal, plan["duration_s"])
    assert math.hypot(s["pose"][0] - 3.0, s["pose"][1] - 2.0) < 0.01
    assert abs(math.degrees(s["pose"][2]) - 10.0) < 0.5
    for t in s["tugs"]:
        assert 0.0 <= t["thrust"] <= t["u_max"]


@pytest.mark.parametrize(("body", "needle"), [
    ({"x": 1e6, "y": 0.0}, "outside the workspace"),
    ({"x": "far", "y": 0.0}, "x"),
    ({"x": 1.0}, "y"),
    ({"x": 1.0, "y": 2.0, "psi_deg": 1e400}, "psi_deg"),
    ({"x": 1.0, "y": 2.0, "speed": 3}, "speed"),
])
def test_invalid_goal_422_state_unchanged(console, body, needle):
    _svc, c, _ = console
    before = c.get("/api/state").json()
    r = c.post("/api/goal", json=body) if "psi_deg" not in body or body["psi_deg"] != 1e400 else \
        c.post("/api/goal", content=b'{"x": 1.0, "y": 2.0, "psi_deg": 1e400}', headers={"Content-Type": "application/json"})
    assert r.status_code == 422
    assert needle in r.json()["error"]
    after = c.get("/api/state").json()
    assert after["goal"] == before["goal"] and after["mode"] == before["mode"] and after["plan"] == before["plan"]


def test_nan_goal_422(console):
    _, c, _ = console
    r = c.post("/api/goal", content=b'{"x": NaN, "y": 2}', headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and "x" in r.json()["error"]


def test_closure_breaking_tug_edit_409_then_forced(console):
    _svc, c, _ = console
    before = c.get("/api/tugs").json()
    # Ids are 1-based in the scenario's order: tug 3 is the third (contact at 90 deg, pushing -y).
    r = c.put("/api/tugs/3", json={"alpha_deg": 0.0})
    assert r.status_code == 409 and "force closure" in r.json()["error"]
    assert c.get("/api/tugs").json() == [dict(t, thrust=t2["thrust"], saturated=t2["saturated"]) for t, t2 in
                                         zip(before, c.get("/api/tugs").json())]
    r = c.delete("/api/tugs/1")
    assert r.status_code == 409
    r = c.put("/api/tugs/3", json={"alpha_deg": 0.0, "force": True})
    assert r.status_code == 200 and r.json()["alpha_deg"] == pytest.approx(0.0)
    s = wait_until(lambda: (st := c.get("/api/state").json())["closure"]["ok"] is False and st)
    assert "no force closure" in s["alarms"]
    assert r.json()["id"] == 3 and r.json()["name"] == "tug-3"
    r = c.put("/api/tugs/3", json={"alpha_deg": 270.0})
    assert r.status_code == 200
    s = wait_until(lambda: (st := c.get("/api/state").json())["closure"]["ok"] and st)
    assert "no force closure" not in s["alarms"]


def test_add_move_disable_remove_tug(console):
    _, c, _ = console
    r = c.post("/api/tugs", json={"theta_deg": 150.0, "u_max": 20.0})
    assert r.status_code == 201
    t = r.json()
    assert t["id"] == 7 and t["name"] == "tug-7" and t["u_max"] == 20.0   # the next free id
    r = c.put(f"/api/tugs/{t['id']}", json={"theta_deg": 200.0})
    assert r.status_code == 200 and r.json()["theta_deg"] % 360 == pytest.approx(200.0)
    r = c.put(f"/api/tugs/{t['id']}", json={"enabled": False})
    assert r.status_code == 200 and r.json()["available"] is False
    assert c.delete(f"/api/tugs/{t['id']}").status_code == 200
    assert [x["id"] for x in c.get("/api/tugs").json()] == [1, 2, 3, 4, 5, 6]
    assert [x["name"] for x in c.get("/api/tugs").json()] == [f"tug-{i}" for i in range(1, 7)]
    assert c.get("/api/tugs/7").status_code == 404
    # Ids are never reused within a run: the next tug added is 8, not 7 again.
    r = c.post("/api/tugs", json={"theta_deg": 150.0, "u_max": 20.0})
    assert r.status_code == 201 and r.json()["id"] == 8
    assert c.get("/api/tugs/8").json()["name"] == "tug-8" and c.get("/api/tugs/1").json()["id"] == 1
    assert c.delete("/api/tugs/8").status_code == 200
    r = c.put("/api/tugs/42", json={"enabled": False})
    assert r.status_code == 404 and "1 (tug-1)" in r.json()["error"]
    assert c.put("/api/tugs/0", json={"enabled": False}).status_code == 404   # no tug 0: the index never counts


def test_estop_zeroes_thrust_within_one_tick(console):
    svc, c, _ = console
    assert c.post("/api/goal", json={"x": 20.0, "y": 0.0}).status_code == 200
    wait_until(lambda: sum(t["thrust"] for t in c.get("/api/state").json()["tugs"]) > 0.5)
    r = c.post("/api/estop")
    assert r.status_code == 200
    # The command resolves at the start of a tick; that same tick's thrust is zero.
    s = svc.loop.snapshot
    assert s.estop and all(t.thrust == 0.0 for t in s.tugs)
    time.sleep(0.2)
    s = c.get("/api/state").json()
    assert s["estop"] and s["mode"] == "estop" and all(t["thrust"] == 0.0 for t in s["tugs"])
    # Goals and holds while latched are refused with the reason (never planned and dropped at reset).
    for path, body in (("/api/goal", {"x": 5.0, "y": 0.0}), ("/api/hold", None)):
        r = c.post(path, json=body)
        assert r.status_code == 409 and r.json()["error"] == "e-stop latched: reset first", r.text
    time.sleep(0.1)
    assert all(t.thrust == 0.0 for t in svc.loop.snapshot.tugs)
    assert svc.loop.snapshot.goal[:2] == (20.0, 0.0)
    assert c.post("/api/estop/reset").status_code == 200
    s = c.get("/api/state").json()
    assert not s["estop"] and s["mode"] == "hold"


@pytest.mark.parametrize("headers", [{}, {"Authorization": "Bearer wrong-token"}, {"Authorization": "Basic abc"}])
def test_missing_or_wrong_token_401(console, headers):
    _, _, base = console
    with httpx.Client(base_url=base) as anon:
        for method, path, body in [("POST", "/api/goal", {"x": 1, "y": 1}), ("POST", "/api/estop", None),
                                   ("PUT", "/api/tugs/1", {"enabled": False}), ("DELETE", "/api/tugs/1", None),
                                   ("POST", "/api/sim/reset", None), ("POST", "/api/tugs", {"theta_deg": 1, "u_max": 1})]:
            r = anon.request(method, path, json=body, headers=headers)
            assert r.status_code == 401, (method, path)
            assert "error" in r.json()
        # Reads on loopback need no token.
        assert anon.get("/api/state").status_code == 200
    # ... and nothing changed.
    assert all(t["enabled"] for t in console[1].get("/api/tugs").json())


def test_reads_need_token_beyond_loopback(tmp_path):
    from console.api.app import create_app
    from console.loop.control import ControlLoop
    from console.server import ApiThread
    from engine import load_scenario
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=20).start()
    try:
        with ApiThread(create_app(loop, token=TOKEN, require_token_for_reads=True)) as api:
            assert httpx.get(f"{api.base}/api/state").status_code == 401
            assert httpx.get(f"{api.base}/api/state", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200
    finally:
        loop.stop()

def test_state_fields(console):
    _, c, _ = console
    s = c.get("/api/state").json()
    for k in ("t", "pose", "mode", "velocity", "pose_desired", "goal", "tugs", "wrench_command", "wrench_allocated",
              "drag_estimate", "closure", "loop", "alarms"):
        assert k in s
    assert set(s["loop"]) >= {"rate_hz", "late_ticks", "tick_ms_p50", "tick_ms_p99"}
    assert set(s["tugs"][0]) >= {"id", "theta_deg", "alpha_deg", "thrust", "saturated", "available", "u_max"}
    assert s["closure"]["ok"] is True and s["closure"]["margin"] > 0


def test_capability_endpoint_matches_engine(console):
    _, c, _ = console
    d = c.get("/api/capability").json()
    from engine import capability_curve, load_scenario
    sc = load_scenario("paper-sim")
    ref = capability_curve(sc.layout.B, sc.layout.u_max)
    np.testing.assert_allclose(d["intact"]["force"], ref.force, rtol=1e-9)
    assert d["redundant"] is False and len(d["losses"]) == 6 and d["worst_tug_id"] in range(1, 7)
    # losses by layout position (kept) and by id: the same curves
    assert d["tug_ids"] == [1, 2, 3, 4, 5, 6] and d["tug_names"] == [f"tug-{i}" for i in range(1, 7)]
    assert d["losses_by_id"] == {str(i + 1): d["losses"][str(i)] for i in range(6)}
    assert d["worst_tug_id"] == d["worst"] + 1


def test_gains_and_reset(console):
    _, c, _ = console
    r = c.post("/api/gains", json={"kp": 5.0, "kr": 1.0})
    assert r.status_code == 200 and r.json()["kp"] == 5.0
    assert c.post("/api/gains", json={"kp": -1}).status_code == 422
    assert c.get("/api/state").json()["gains"]["kp"] == 5.0
    c.post("/api/goal", json={"x": 10.0, "y": 0.0})
    time.sleep(0.3)
    assert c.post("/api/sim/reset").status_code == 200
    s = c.get("/api/state").json()
    assert s["t"] < 0.2 and s["goal"] is None and s["gains"]["kp"] == 10.0


def test_scenario_and_openapi(console):
    _, c, _ = console
    assert c.get("/api/scenario").json()["name"] == "paper-sim"
    spec = c.get("/openapi.json").json()
    assert "/api/goal" in spec["paths"] and "/api/tugs/{tug_id}" in spec["paths"]


def test_stopping_the_server_ends_its_open_state_streams(tmp_path):
    """A shutdown ends the open state streams (console.server.ConsoleServer, serve's and ApiThread's): each
    response ends as a stream should, rather than uvicorn waiting out its graceful timeout and then cancelling
    it mid-stream (the client saw a cut connection, the server logged an ASGI traceback). A server started
    again on the same app streams again."""
    svc = build(load_scenario("paper-sim"), rate_hz=50, host="127.0.0.1", viewer_port=0, recordings_dir=tmp_path,
                record=False, viewer=False, token=TOKEN)
    try:
        port = None
        for _ in range(2):
            api = ApiThread(svc.app, port=port)
            port = api.port
            events: list[str] = []
            outcome: list = []

            def read(base=api.base, events=events, outcome=outcome):
                try:
                    with httpx.stream("GET", base + "/api/stream", timeout=30) as r:
                        events.extend(line for line in r.iter_lines() if line.startswith("data:"))
                    outcome.append("ended")
                except httpx.HTTPError as e:
                    outcome.append(e)

            th = threading.Thread(target=read, daemon=True)
            th.start()
            wait_until(lambda events=events: len(events) >= 3, timeout=20, what="three state events")
            api.stop(30)
            th.join(30)
            assert outcome == ["ended"], outcome
    finally:
        close_services(svc)
