"""GET /api/state's `environment` (issue 20 item 4) against a real uvicorn server and the real loop: the sim
plant in a current and a wind (tank-current), the estimate converging to the plant's load, its body frame and
equivalent current computed independently from the state's own pose and drag estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest
from serverutil import running_console, wait_until

from console.loop import LockstepClock
from engine import load_scenario

pytestmark = pytest.mark.process


def test_state_environment_converges_to_the_plant_load(tmp_path):
    sc = load_scenario("tank-current")
    with running_console(tmp_path, scenario="tank-current", rate_hz=50.0, record=False,
                         clock=LockstepClock()) as (_, c, _):   # the estimate settles in mission time
        s0 = c.get("/api/state").json()
        env0 = s0["environment"]
        assert set(env0) == {"force_n", "moment_nm", "body", "current_mps", "current_dir_deg", "estimate_on"}
        assert env0["estimate_on"] is True

        def close():
            s = c.get("/api/state").json()
            true = sc.vessel.load(s["pose"][2])
            f = s["environment"]["force_n"]
            return s if math.hypot(f[0] - true[0], f[1] - true[1]) <= 0.1 * math.hypot(*true[:2]) else None

        s = wait_until(close, timeout=180.0, interval=0.2, what="b_hat within 10 % of the plant's load")
        env, psi, D = s["environment"], s["pose"][2], s["drag_estimate"]
        co, si = math.cos(psi), math.sin(psi)
        fx, fy = env["force_n"]
        assert env["body"] == pytest.approx([co * fx + si * fy, -si * fx + co * fy, env["moment_nm"]], abs=1e-9)
        cu, cv = env["body"][0] / D[0], env["body"][1] / D[1]
        wx, wy = co * cu - si * cv, si * cu + co * cv
        assert env["current_mps"] == pytest.approx(math.hypot(wx, wy), rel=1e-6)
        compass = (90.0 - math.degrees(math.atan2(wy, wx))) % 360.0
        assert env["current_dir_deg"] == pytest.approx(compass, abs=1e-6)
        assert np.isfinite(env["current_mps"]) and env["current_mps"] > 0


def test_serve_recording_has_the_environment_channel(tmp_path):
    """The live loop records /environment at about 10 Hz, with the sim plant's true load."""
    from console.recording import Recording

    with running_console(tmp_path, scenario="tank-current", rate_hz=50.0, record=True,
                         clock=LockstepClock()) as (svc, c, _):
        wait_until(lambda: c.get("/api/state").json()["t"] > 3.0, timeout=60, what="3 s of loop time")
        path = svc.loop.recorder.path
    rec = Recording.open(path)
    e = rec.environment_arrays()
    assert e["t"].size >= 25 and np.median(np.diff(e["t"])) == pytest.approx(0.1, abs=0.021)
    sc = load_scenario("tank-current")
    true = sc.vessel.load(float(rec.control_arrays()["pose"][-1, 2]))
    assert e["true_force_n"][-1] == pytest.approx(true[:2], abs=0.01)
