"""A re-grasp run's recording holds every layout change: replay and report show the tugs moving to their new
stations (simulate through the real command line, read back with the reader, the replay source and the report)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from console.recording import Recording
from console.recording.report import write_report
from console.viewer.replay import ReplaySource
from engine import Simulation, load_scenario

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def regrasp_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("rgrec")
    scn = d / "rg.toml"
    scn.write_text((ROOT / "engine" / "scenarios" / "paper-sim.toml").read_text().replace(
        "duration = 130.0", "duration = 60.0")
        + "\n[faults]\nregrasp = true\ntug_speed = 0.5\nlost = [{ id = 4, at_s = 40.0 }]\n")
    out = d / "rg.mcap"
    p = subprocess.run([sys.executable, "-m", "console.cli", "simulate", "--scenario", str(scn), "--out", str(out), "--json",
                        "--quiet"], capture_output=True, text=True, cwd=ROOT,
                       env=os.environ | {"PYTHONPATH": str(ROOT)}, timeout=300)
    assert p.returncode == 0, p.stderr
    sim = Simulation(load_scenario(scn))   # the same run in-process: the independent reference
    sim.run()
    return out, json.loads(p.stdout), sim


def test_every_layout_change_is_recorded(regrasp_run):
    out, summ, sim = regrasp_run
    rec = Recording.open(out)
    lays = rec.layouts()
    assert len(lays) == len(sim.layouts) >= 3   # the start, then one per arrival (tugs 3, 5, 6 arrive apart)
    for (tl, tugs), (k0, lay) in zip(lays, sim.layouts):
        assert tl == pytest.approx(sim.log.t[k0], abs=1e-9)
        assert [tg["id"] for tg in tugs] == list(range(1, 7))
        np.testing.assert_allclose([[tg["x"], tg["y"]] for tg in tugs], lay.points, atol=1e-9)
        np.testing.assert_allclose([tg["alpha_deg"] for tg in tugs], np.degrees(lay.alpha), atol=1e-9)
    # the last layout is the re-grasp plan's stations, the lost tug 4 not pushing
    plan = sim.regrasps[0]
    last = lays[-1][1]
    for j, i in enumerate(plan.tugs):
        assert (last[i]["x"], last[i]["y"]) == pytest.approx(tuple(plan.points[j]), abs=1e-9)
    assert last[3]["enabled"] is False and all(tg["enabled"] for k, tg in enumerate(last) if k != 3)
    assert summ["regrasp"][0]["ids"] == [1, 2, 3, 5, 6]


def test_replay_and_report_show_the_regrasp(regrasp_run, tmp_path):
    out, _, sim = regrasp_run
    plan = sim.regrasps[0]
    src = ReplaySource(out)
    before = src.state_at(39.0)
    np.testing.assert_allclose([[t.x, t.y] for t in before.tugs], sim.scenario.layout.points, atol=1e-9)
    j = int(np.argmax(np.abs(plan.d)))           # the tug with the longest transit, mid-way
    mid = src.state_at(float(plan.t0 + 0.5 * abs(plan.d[j]) / plan.speed))
    assert mid.tugs[plan.tugs[j]].available is False and mid.tugs[3].available is False
    after = src.state_at(55.0)
    np.testing.assert_allclose([[after.tugs[i].x, after.tugs[i].y] for i in plan.tugs], plan.points, atol=1e-9)
    assert all(after.tugs[i].available for i in plan.tugs)
    r = write_report(out, tmp_path / "rep")
    assert "layouts.png" in r["figures"] and (tmp_path / "rep" / "layouts.png").stat().st_size > 1000
    assert len(r["layouts"]) == len(sim.layouts) and r["layouts"][-1]["pushing"] == [1, 2, 3, 5, 6]
    assert "layout changes" in (tmp_path / "rep" / "summary.md").read_text()
