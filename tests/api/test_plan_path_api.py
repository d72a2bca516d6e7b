"""GET /api/plan (the planned path the dashboard's position plot draws) and GET/DELETE /api/replay, against a real
console; the path is checked against the loop's own desired pose at the same instants."""

import math

import numpy as np
import pytest
from serverutil import running_console, wait_until

from console.loop import WallClock

pytestmark = pytest.mark.process


def test_plan_path_is_the_trajectory_the_loop_follows(tmp_path):
    # 4x real time: samples are still taken all along the plan, in a quarter of its duration.
    with running_console(tmp_path, rate_hz=50, record=False, clock=WallClock(speed=4.0)) as (_svc, c, _base):
        assert c.get("/api/plan").json() == {"plan": None, "regulate": False, "path": []}
        # Not synchronized per axis in shape: x and y trapezoids of different lengths make a bent path.
        r = c.post("/api/goal", json={"x": 2.0, "y": 0.5, "psi_deg": 20.0})
        assert r.status_code == 200, r.text
        plan = r.json()
        body = c.get("/api/plan").json()
        assert body["plan"]["goal"] == plan["goal"] and not body["regulate"]
        path = np.array(body["path"])
        assert path.shape == (121, 4)
        t = path[:, 0]
        assert np.all(np.diff(t) > 0) and math.isclose(t[-1] - t[0], plan["duration_s"], rel_tol=1e-9)
        assert np.allclose(path[0, 1:], plan["start"], atol=1e-9) and np.allclose(path[-1, 1:], plan["goal"], atol=1e-9)
        # While it runs, the loop's desired pose at time t (one snapshot) lies on the served path at t.
        seen = 0
        for k in range(1, 6):
            due = t[0] + k * (t[-1] - t[0]) / 6
            wait_until(lambda due=due: c.get("/api/state").json()["t"] > due, timeout=30)
            s = c.get("/api/state").json()
            if s["t"] >= t[-1]:
                break
            seen += 1
            want = [np.interp(s["t"], t, path[:, k]) for k in (1, 2)]
            # 121 samples over the plan: linear interpolation errs by at most a dt^2 / 8.
            dt = t[1] - t[0]
            tol = math.sqrt(2) * 0.1 * dt * dt / 8 + 1e-6   # |a| <= 0.1 m/s^2 per axis (paper-sim)
            assert math.hypot(s["pose_desired"][0] - want[0], s["pose_desired"][1] - want[1]) <= tol, (s, want)
        assert seen >= 3, seen
        # Hold and regulate: no path (the plan of the stream says why).
        assert c.post("/api/hold").status_code == 200
        wait_until(lambda: c.get("/api/plan").json()["path"] == [], timeout=5)
        assert c.post("/api/goal", json={"x": 0.5, "y": 0.0, "regulate": True}).status_code == 200
        wait_until(lambda: c.get("/api/plan").json()["regulate"], timeout=5)
        assert c.get("/api/plan").json()["path"] == []
        # The stream's state does not carry the path (it is served once, here).
        assert "plan_path" not in c.get("/api/state").json()


def test_replay_state_without_a_viewer(tmp_path):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        assert c.get("/api/replay").json() == {"replaying": None, "clients": [], "viewer": False}
        r = c.delete("/api/replay")
        assert r.status_code == 409 and "no viewer" in r.json()["error"]
        import httpx
        assert httpx.delete(base + "/api/replay").status_code == 401   # back to live needs the credential
