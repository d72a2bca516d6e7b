"""`tugswarm report`'s figures (issue 13 item 7): the heading is unwrapped (a goal at 180 deg is a line, not a square
wave), the path has the desired line, start and goal, the drag plot the true drag of a simulated run, the events
are marked; the default output is reports/<name>/ in the current directory, never inside recordings/."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from console.recording import Recorder, Recording
from console.recording.report import default_out_dir, figure_data, unwrap_heading, write_report
from engine import Simulation, load_scenario

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def turn_to_180(tmp_path_factory):
    """A simulated paper-sim run to (1, 0.5) heading 180 deg, recorded into a recordings/ folder, with events."""
    d = tmp_path_factory.mktemp("run") / "recordings"
    d.mkdir()
    p = d / "turn.mcap"
    sc = load_scenario("paper-sim")
    sc = sc.with_(mission=replace(sc.mission, goal=(1.0, 0.5, math.pi)))
    sim = Simulation(sc, duration=80.0)
    rec = Recorder(p, sc.to_dict())
    L = sim.log
    sim.run(on_block=lambda a, b: rec.control_block(L.t[a:b], L.pose[a:b], L.pose_desired[a:b], L.velocity[a:b],
                                                    L.wrench_command[a:b], L.wrench_allocated[a:b], L.thrust[a:b],
                                                    L.drag_estimate[a:b]))
    rec.event(0.0, "goal (1, 0.5, 180 deg)", kind="goal")
    rec.event(30.0, "tug 2 saturated", kind="saturation", level=3)
    rec.event(31.0, "chatter", kind="info")
    rec.close()
    return p, sc, sim


@pytest.mark.unit
def test_heading_is_unwrapped_for_a_goal_at_180_deg(turn_to_180):
    p, _sc, _sim = turn_to_180
    rec = Recording.open(p)
    a = rec.control_arrays()
    raw = np.degrees(a["pose"][:, 2])
    assert np.max(np.abs(np.diff(raw))) > 300  # as recorded: wrapped to +-180, the square wave
    fd = figure_data(a, rec.config, rec.events())
    for key in ("psi_deg", "psi_desired_deg"):
        assert np.max(np.abs(np.diff(fd[key]))) < 90.0, key  # no jump: one continuous line
    assert fd["psi_deg"][-1] == pytest.approx(180.0, abs=1.0)   # ends at the goal's heading, not -180
    assert fd["psi_desired_deg"][-1] == pytest.approx(180.0, abs=1e-6)
    # Same angles, only whole turns added.
    turns = (fd["psi_deg"] - raw) / 360.0
    assert np.allclose(turns, np.round(turns), atol=1e-9)


@pytest.mark.unit
def test_unwrap_puts_desired_on_the_actual_branch():
    psi = np.radians([179.0, -179.0, -178.0])                # through +180
    desired = np.radians([-180.0, -179.5, -178.5])           # the same headings, started on the other branch
    a, d = unwrap_heading(psi, desired)
    assert np.degrees(a) == pytest.approx([179.0, 181.0, 182.0])
    assert np.degrees(d) == pytest.approx([180.0, 180.5, 181.5])


@pytest.mark.unit
def test_path_markers_true_drag_and_events(turn_to_180):
    p, sc, _sim = turn_to_180
    rec = Recording.open(p)
    fd = figure_data(rec.control_arrays(), rec.config, rec.events())
    assert fd["start"] == pytest.approx(sc.mission.start[:2])
    assert fd["goal"] == pytest.approx((1.0, 0.5, 180.0))
    assert fd["x_desired"][-1] == pytest.approx(1.0) and fd["y_desired"][-1] == pytest.approx(0.5)
    assert fd["true_drag"] == pytest.approx(list(sc.vessel.drag))
    assert [(t, k) for t, k, _ in fd["events"]] == [(0.0, "goal"), (30.0, "saturation")]  # info is chatter
    # A real plant's config: its drag is the model's, not the truth.
    assert figure_data(rec.control_arrays(), rec.config | {"mode": "serve-live"}, [])["true_drag"] is None


@pytest.mark.unit
def test_default_output_is_outside_recordings(turn_to_180, tmp_path, monkeypatch):
    p, sc, _sim = turn_to_180
    monkeypatch.chdir(tmp_path)
    assert default_out_dir(p) == tmp_path / "reports" / "turn"
    s = write_report(p)
    out = Path(s["out_dir"])
    assert out == tmp_path / "reports" / "turn"
    assert p.parent not in out.parents and out != p.parent and not (p.parent / "turn").exists()
    for f in ("pose.png", "path.png", "wrench.png", "drag.png", "thrust.png", "summary.md", "summary.json"):
        assert (out / f).is_file(), f
    summ = json.loads((out / "summary.json").read_text())
    assert summ["events_marked"] == 2 and summ["true_drag"] == pytest.approx(list(sc.vessel.drag))


@pytest.mark.process
def test_cli_report_default_output(turn_to_180, tmp_path):
    p, _sc, _sim = turn_to_180
    env = os.environ | {"PYTHONPATH": str(REPO)}
    r = subprocess.run([sys.executable, "-m", "console.cli", "report", str(p), "--json"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = Path(json.loads(r.stdout)["out_dir"])
    assert out.resolve() == (tmp_path / "reports" / "turn").resolve() and (out / "path.png").is_file()
    h = subprocess.run([sys.executable, "-m", "console.cli", "report", "--help"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert "reports/" in h.stdout
