"""The environment in `simulate --json` (`final_environment`), the recording's /environment channel read back,
and `report`'s environment figure with the true load of a simulated run (issue 20 item 4)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from console.recording import Recording
from console.recording.report import write_report
from engine import load_scenario
from engine.capability import math_to_compass

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("env")
    out = d / "tank.mcap"
    p = subprocess.run([sys.executable, "-m", "console.cli", "simulate", "--scenario", "tank-current", "--out",
                        str(out), "--json", "--quiet"], capture_output=True, text=True, cwd=ROOT,
                       env=os.environ | {"PYTHONPATH": str(ROOT)}, timeout=600)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout), out, d


def test_simulate_json_final_environment(run):
    s, _, _ = run
    env = s["final_environment"]
    assert set(env) == {"force_n", "moment_nm", "body", "current_mps", "current_dir_deg"}
    sc = load_scenario("tank-current")
    psi = s["final_pose"][2]
    true = sc.vessel.load(psi)
    assert np.hypot(env["force_n"][0] - true[0], env["force_n"][1] - true[1]) <= 0.02 * np.hypot(*true[:2])
    # body = R^T world
    c, sn = math.cos(psi), math.sin(psi)
    assert env["body"][:2] == pytest.approx([c * env["force_n"][0] + sn * env["force_n"][1],
                                             -sn * env["force_n"][0] + c * env["force_n"][1]])
    # The equivalent current, with the final drag estimate, against the scenario's current and wind: the
    # estimate holds both, so compare against the current that alone would give the same load (independently).
    D = s["final_drag_estimate"]
    fu, fv = env["body"][0], env["body"][1]
    cu, cv = fu / D[0], fv / D[1]
    wx, wy = c * cu - sn * cv, sn * cu + c * cv
    assert env["current_mps"] == pytest.approx(math.hypot(wx, wy), rel=1e-9)
    assert env["current_dir_deg"] == pytest.approx(float(math_to_compass(math.atan2(wy, wx))), abs=1e-9)


def test_recording_environment_channel_read_back(run):
    s, out, _ = run
    rec = Recording.open(out)
    assert "/environment" in rec.topics
    e = rec.environment_arrays()
    assert e["t"].size >= 690 and np.all(np.diff(e["t"]) == pytest.approx(0.1))  # 10 Hz over 70 s at 50 Hz
    assert "true_force_n" in e
    np.testing.assert_allclose(e["force_n"][-1], s["final_environment"]["force_n"], atol=0.01)
    np.testing.assert_allclose(e["true_force_n"][-1], s["final_load_true"][:2], atol=1e-3)
    assert np.hypot(*e["force_n"][0]) < 0.05  # the estimate starts at zero (row 0: after one update)
    raw = next(m for _, m in rec.messages("/environment"))
    assert set(raw) >= {"t", "force_n", "moment_nm", "body", "current_mps", "current_dir_deg"}


def test_report_draws_the_environment_figure(run):
    _, out, d = run
    summ = write_report(out, d / "report")
    assert "environment.png" in summ["figures"]
    assert (d / "report" / "environment.png").read_bytes()[:4] == b"\x89PNG"
    # The DP capability at the end, with the present estimated current on it, against the engine's own table.
    assert "capability.png" in summ["figures"]
    cap = summ["capability"]
    rec = Recording.open(out)
    e = rec.environment_arrays()
    assert cap["present"]["current_mps"] == pytest.approx(float(e["current_mps"][-1]))
    assert cap["present"]["current_dir_deg"] == pytest.approx(float(e["current_dir_deg"][-1]))
    from engine import effectiveness_matrix
    from engine.capability import current_capability
    a = rec.control_arrays()
    lay = rec.layouts()[-1][1]
    B = effectiveness_matrix([[t["x"], t["y"]] for t in lay], np.radians([t["alpha_deg"] for t in lay]))
    want = current_capability(B, [t["u_max"] for t in lay], a["drag_estimate"][-1],
                              float(math_to_compass(a["pose"][-1, 2])))
    assert cap["min_limit_mps"] == pytest.approx(float(np.min(want.limit_mps)), rel=1e-9)
    assert cap["heading_deg"] == pytest.approx(float(math_to_compass(a["pose"][-1, 2])))
