"""Campaigns as a user runs them: files, validation, local processes, a real Dask cluster, kill and resume,
failed runs, and replaying a row with `simulate`."""

import json
import logging
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import engine.batch as eb
from console.campaign.campaign import PARAMETERS, CampaignError, load_campaign, read_results, run_campaign, toml_dumps
from engine import Simulation, load_scenario
from engine.batch import RUN_METRICS, metrics_from_log

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[2]
ENV = os.environ | {"PYTHONPATH": str(ROOT)}

# A short path (the trapezoid to (10 m, 10 m) takes 20 s) so that campaigns of dozens of runs take seconds.
SMALL = """
name = "small"
base = "paper-sim"
seed = 11

[success]
goal_tolerance_m = 0.5
max_tracking_error_m = 1.0

[grid]
"fault.tug" = [-1, 2, 3]
"current.speed" = [0.1, 0.3]
"current.heading_deg" = {{ start = 0.0, step = 90.0, count = 4 }}

[fixed]
"fault.at_s" = 8.0
"mission.goal_x" = 10.0
"mission.goal_y" = 10.0
"mission.duration" = {duration}

[random]
"vessel.drag_factor" = {{ uniform = [0.7, 1.3] }}
"""


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def tables_equal(a, b) -> bool:
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return False
    for n in a.column_names:
        x, y = a.column(n).to_pylist(), b.column(n).to_pylist()
        for u, v in zip(x, y):
            if not (u == v or (isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v))):
                return False
    return True


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small campaign (24 runs) run in this process: the reference table."""
    d = tmp_path_factory.mktemp("small")
    f = write(d, SMALL.format(duration=25.0))
    c = load_campaign(f)
    rep = run_campaign(c, d / "out", workers=1, chunk_size=5, progress=False)
    return c, rep, read_results(d / "out"), d


# --------------------------------------------------------------------------------------------------------------
# the file


def test_runs_parameters_and_seeds(small):
    c, *_ = small
    assert c.n_runs == 24 and c.param_names[:3] == ["fault.tug", "current.speed", "current.heading_deg"]
    # The grid's last parameter varies fastest; fixed values everywhere; random draws per run index.
    assert [c.params(i)["current.heading_deg"] for i in range(5)] == [0.0, 90.0, 180.0, 270.0, 0.0]
    assert c.params(4)["current.speed"] == 0.3 and c.params(8)["fault.tug"] == 2
    again = load_campaign(small[3] / "c.toml")
    assert again.params(17) == c.params(17) and again.fingerprint() == c.fingerprint()
    drags = {c.params(i)["vessel.drag_factor"] for i in range(24)}
    assert len(drags) == 24 and all(0.7 <= x <= 1.3 for x in drags)
    sc = c.scenario(9)
    p = c.params(9)
    h = math.radians(p["current.heading_deg"])
    assert sc.vessel.current == pytest.approx((p["current.speed"] * math.cos(h), p["current.speed"] * math.sin(h)))
    assert sc.vessel.drag == pytest.approx(tuple(d * p["vessel.drag_factor"] for d in (4.0, 10.0, 1.0)))
    assert sc.controller.drag_initial == (4.0, 10.0, 1.0)  # the controller is not told
    assert sc.faults[0].tug == 2 and sc.faults[0].at_s == 8.0 and sc.mission.goal[:2] == (10.0, 10.0)
    assert c.scenario(0).faults == ()  # fault.tug = -1: no fault
    assert sc.sensor.seed == p["sensor.seed"]


@pytest.mark.parametrize(("snippet", "message"), [
    ('[grid]\n"current.sped" = [1.0]', "grid.\"current.sped\": unknown parameter 'current.sped'"),
    ('[grid]\n"current.speed" = [0.1, -1.0]', 'grid."current.speed"[1]: must be >= 0, got -1.0'),
    ('[grid]\ncurrent = { speed = "fast" }', "grid.current.speed: expected a list of values or a range"),
    ('[grid]\n"current.speed" = { start = 0.0, count = 3 }', "grid.\"current.speed\".step: missing"),
    ('[grid]\n"fault.tug" = [1, 6]\n[fixed]\n"fault.at_s" = 1.0', "fault.tug: tug 6 does not exist"),
    ('[grid]\n"fault.tug" = [1]', "fault.at_s: missing"),
    ('[fixed]\n"swarm.layout" = "big"', "no layout 'big'"),
    ('[random]\n"vessel.drag_factor" = { gauss = [1, 2] }', 'random."vessel.drag_factor": expected exactly one of'),
    ('[random]\n"vessel.drag_factor" = { uniform = [2.0, 1.0] }', "uniform: expected [lo, hi] with lo < hi"),
    ('[grid]\n"current.speed" = [0.1]\n[fixed]\n"current.speed" = 0.2', "current.speed is already given in [grid]"),
    ('[sucess]\ngoal_tolerance_m = 1.0', "sucess: unknown field"),
    ('[success]\ngoal_tolerance_m = 0.0', "success.goal_tolerance_m: must be > 0"),
    ('[layouts.tiny]\nu_max = 5.0\ntugs = [{ theta_deg = 0.0 }, { theta_deg = 90.0 }, { theta_deg = 180.0 }, '
     '{ theta_deg = 270.0 }]', "layouts.tiny: swarm.tugs: the layout has no force closure"),
])
def test_errors_name_the_file_and_the_field(tmp_path, snippet, message):
    f = write(tmp_path, f'name = "x"\nbase = "paper-sim"\n{snippet}\n')
    with pytest.raises(CampaignError) as e:
        load_campaign(f)
    assert str(e.value).startswith(str(f) + ": ") and message in str(e.value), str(e.value)


def test_base_can_be_a_scenario_file_next_to_the_campaign(tmp_path):
    import tomllib
    from importlib import resources
    d = tomllib.loads((resources.files("engine") / "scenarios" / "paper-experiment.toml").read_text())
    d["name"] = "mine"
    (tmp_path / "sub").mkdir()
    write(tmp_path / "sub", toml_dumps(d), "mine.toml")
    f = write(tmp_path, 'name = "x"\nbase = "sub/mine.toml"\n[grid]\n"controller.kp" = [0.2, 0.3]\n')
    c = load_campaign(f)
    assert c.n_runs == 2 and c.scenario(1).controller.kp == 0.3 and c.scenario(1).allocator == "commutation"
    with pytest.raises(CampaignError, match=r"base: 'nope.toml' is neither a built-in scenario"):
        load_campaign(write(tmp_path, 'name = "x"\nbase = "nope.toml"\n'))


def test_every_documented_parameter_is_listed_in_the_example():
    text = (ROOT / "campaigns" / "paper-sim-current.toml").read_text()
    assert all(name in text for name in PARAMETERS)


def test_the_done_means_campaign_has_1080_runs():
    c = load_campaign(ROOT / "campaigns" / "paper-sim-current.toml")
    assert c.n_runs == 1080 and dict(c.grid)["fault.id"] == [1, 2, 3, 4, 5, 6]
    assert len(dict(c.grid)["current.heading_deg"]) == 36 and len(dict(c.grid)["current.speed"]) == 5
    r = load_campaign(ROOT / "campaigns" / "paper-sim-current-redundant.toml")
    assert r.n_runs == 1080 and r.scenario(0).layout.n == 12
    u = load_campaign(ROOT / "campaigns" / "paper-sim-uncertain.toml")
    assert u.n_runs == 400 and u.scenario(399).sensor.velocity == "estimated"


# --------------------------------------------------------------------------------------------------------------
# running


def test_table_summary_and_plots(small):
    c, rep, t, d = small
    out = d / "out"
    assert rep["runs"] == 24 and rep["executed"] == 24 and rep["already_done"] == 0 and rep["failed"] == 0
    assert t.num_rows == 24 and t.column("run").to_pylist() == list(range(24))
    assert t.column_names == c.columns
    for name in (*c.param_names, "sensor.seed", "status", "error", *RUN_METRICS):
        assert name in t.column_names
    assert str(t.schema.field("success").type) == "bool" and str(t.schema.field("fault.tug").type) == "int64"
    rows = t.to_pylist()
    assert all(r["status"] == "ok" for r in rows)
    # No fault and a light current: the short path is followed; losing tug 3 (the only +x pusher) is not.
    assert all(r["success"] for r in rows if r["fault.tug"] == -1)
    assert not any(r["success"] for r in rows if r["fault.tug"] == 3)
    assert all(r["closure_lost"] for r in rows if r["fault.tug"] >= 0)
    s = json.loads((out / "summary.json").read_text())
    assert s["runs"] == 24 and {r["value"] for r in s["by_parameter"]["fault.tug"]} == {-1, 2, 3}
    assert s["worst"][0]["success"] is False
    md = (out / "summary.md").read_text()
    assert "## success by current.heading_deg" in md and "## worst runs" in md
    for png in ("polar_success.png", "polar_success_by_fault.tug.png", "tracking_error.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert (out / ".gitignore").read_text().strip().endswith("*")


def test_same_table_on_local_processes_and_on_a_real_dask_cluster(small, tmp_path):
    from distributed import LocalCluster
    c, _, ref, _ = small
    a = run_campaign(c, tmp_path / "pool", workers=2, chunk_size=7, progress=False)
    assert a["executed"] == 24 and a["workers"] == 2
    assert tables_equal(read_results(tmp_path / "pool"), ref)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        b = run_campaign(c, tmp_path / "dask", cluster=cluster.scheduler_address, chunk_size=4, progress=False)
    assert b["executed"] == 24 and b["workers"] == 2 and b["cluster"].startswith("tcp://")
    assert tables_equal(read_results(tmp_path / "dask"), ref)
    log = (tmp_path / "dask" / "progress.log").read_text()
    assert len({line.rsplit(" on ", 1)[1] for line in log.splitlines() if " chunk " in line}) == 2  # both worked


def _parts_rows(out: Path) -> int:
    import pyarrow.parquet as pq
    return sum(pq.read_metadata(p).num_rows for p in (out / "parts").glob("part-*.parquet"))


def _executed(out: Path) -> list[int]:
    """Runs executed per invocation, from progress.log."""
    runs = []
    for line in (out / "progress.log").read_text().splitlines():
        if " start: " in line:
            runs.append(0)
        elif " chunk runs " in line:
            runs[-1] += int(line.split(": ", 1)[1].split(" runs", 1)[0])
    return runs


def test_interrupt_kill_and_resume_redo_no_finished_run(small, tmp_path):
    """SIGINT after the first chunk, SIGKILL after the next, then finish: each invocation runs only what the
    previous ones had not finished, and the table is the uninterrupted one."""
    _c, _, ref, d = small
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "console.campaign", str(d / "c.toml"), "-o", str(out), "--workers", "1",
           "--chunk-size", "2", "--quiet", "--json"]

    def run_until(rows, sig):
        # SIGINT as a Ctrl-C gives it: a suite started in the background (no job control) hands its children
        # SIGINT ignored, and Python then installs no KeyboardInterrupt handler.
        p = subprocess.Popen(cmd, cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120 and p.poll() is None:
            if (out / "parts").exists() and _parts_rows(out) >= rows:
                break
            time.sleep(0.05)
        assert p.poll() is None, f"the campaign ended before it could be interrupted: {p.communicate()}"
        p.send_signal(sig)
        _outs, errs = p.communicate(timeout=60)
        return p.returncode, errs

    # Interrupted as soon as a chunk is in (two runs): 22 runs to go leave room for a slow machine to see it
    # before the campaign ends (at 8 rows a loaded machine saw the last parts only as the summary was made).
    code, err = run_until(2, signal.SIGINT)
    assert code == 130 and "rerun the same command to resume" in err
    first = _parts_rows(out)
    assert 2 <= first < 24
    code, _ = run_until(first + 2, signal.SIGKILL)
    assert code == -signal.SIGKILL
    second = _parts_rows(out)
    assert first < second < 24
    # The rest of the campaign (up to 20 runs in one worker): a deadline, generous for a loaded machine.
    p = subprocess.run(cmd, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["already_done"] == second and rep["executed"] == 24 - second
    ex = _executed(out)
    assert len(ex) == 3 and ex[2] == 24 - second
    # No run was computed twice: the part files (one per finished chunk, from all three invocations) are disjoint.
    import pyarrow.parquet as pq
    runs = [r for f in (out / "parts").glob("part-*.parquet") for r in pq.read_table(f).column("run").to_pylist()]
    assert sorted(runs) == list(range(24))
    assert tables_equal(read_results(out), ref)
    # Once finished, a rerun executes nothing.
    p = subprocess.run(cmd, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=120)
    assert json.loads(p.stdout)["executed"] == 0


def test_another_campaign_in_the_same_directory_is_refused(small, tmp_path):
    c, _, _, d = small
    f = write(tmp_path, SMALL.format(duration=12.0))
    other = load_campaign(f)
    run_campaign(other, tmp_path / "o", workers=1, chunk_size=24, progress=False)
    with pytest.raises(CampaignError, match="holds the results of another campaign"):
        run_campaign(c, tmp_path / "o", workers=1, progress=False)
    p = subprocess.run([sys.executable, "-m", "console.campaign", str(d / "c.toml"), "-o", str(tmp_path / "o"),
                        "--quiet"], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stderr.startswith("tugswarm: error: ") and p.stderr.count("\n") == 1


def test_a_run_that_raises_is_recorded_and_the_campaign_goes_on(tmp_path, monkeypatch):
    text = SMALL.format(duration=6.0).replace('"vessel.drag_factor" = { uniform = [0.7, 1.3] }',
                                              '"vessel.drag_factor" = { normal = [0.5, 0.6] }')
    text = text.replace('"mission.goal_x" = 10.0', "").replace("[grid]", '[grid]\n"mission.goal_x" = [10.0, 900.0]')
    c = load_campaign(write(tmp_path, text))
    # And one run that raises while stepping: the batch is re-run one run at a time to find it.
    bad = next(i for i in range(c.n_runs) if c.params(i)["mission.goal_x"] == 10.0
               and c.params(i)["vessel.drag_factor"] >= 0 and i % 16 != 0)
    orig = eb.BatchSimulation._control

    def flaky(self, pose, nu, pd, dpd, ddpd):
        if self.k == 50 and any(r.sc.name.endswith(f"run{bad:05d}") for r in self.runs):
            raise FloatingPointError("injected failure")
        return orig(self, pose, nu, pd, dpd, ddpd)

    monkeypatch.setattr(eb.BatchSimulation, "_control", flaky)
    rep = run_campaign(c, tmp_path / "out", workers=1, chunk_size=16, progress=False)
    rows = read_results(tmp_path / "out").to_pylist()
    assert len(rows) == c.n_runs == 48 and rep["executed"] == 48
    by = {r["run"]: r for r in rows}
    assert by[bad]["status"] == "error" and "FloatingPointError: injected failure" in by[bad]["error"]
    neg = [r for r in rows if r["vessel.drag_factor"] < 0]
    assert neg and all(r["status"] == "error" and "vessel.drag[0]: must be >= 0" in r["error"] for r in neg)
    far = [r for r in rows if r["mission.goal_x"] == 900.0 and r["vessel.drag_factor"] >= 0]
    assert far and all(r["status"] == "refused" and "outside the workspace" in r["error"] for r in far)
    fine = [r for r in rows if r["status"] == "ok"]
    assert len(fine) == 48 - 1 - len(neg) - len(far) and all(math.isfinite(r["peak_tracking_error_m"]) for r in fine)
    assert rep["failed"] == 1 + len(neg) and rep["refused"] == len(far)
    assert "## errors" in (tmp_path / "out" / "summary.md").read_text()


# --------------------------------------------------------------------------------------------------------------
# replaying a row


def test_an_exported_row_replays_in_simulate_with_the_same_metrics(small, tmp_path):
    c, _, t, d = small
    rows = t.to_pylist()
    k = next(r["run"] for r in rows if r["fault.tug"] == 2 and r["current.speed"] == 0.3)
    row = rows[k]
    f = tmp_path / "run.toml"
    p = subprocess.run([sys.executable, "-m", "console.campaign", str(d / "c.toml"), "--export-row", str(k), "-o",
                        str(f)], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert f"tugswarm simulate --scenario {f}" in p.stdout
    # The single-run engine on the exported file gives the row's metrics.
    sim = Simulation(load_scenario(f))
    sim.run()
    m = metrics_from_log(sim, c.criteria)
    for name in RUN_METRICS:
        if isinstance(m[name], bool):
            assert m[name] == row[name], name
        elif math.isnan(m[name]):
            assert math.isnan(row[name]), name
        else:
            assert row[name] == pytest.approx(m[name], rel=1e-6, abs=1e-6), name
    # And `tugswarm simulate`, recorded, replays it.
    rec = tmp_path / "run.mcap"
    p = subprocess.run([sys.executable, "-m", "console.cli", "simulate", "--scenario", str(f), "--json", "--quiet",
                        "--out", str(rec)], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["scenario"] == f"small-run{k:05d}" and Path(s["recording"]).stat().st_size > 0
    assert s["peak_tracking_error_m"] == pytest.approx(row["peak_tracking_error_m"], rel=1e-6, abs=1e-6)
    assert s["final_position_error_m"] == pytest.approx(row["final_position_error_m"], rel=1e-6, abs=1e-6)
    assert s["effort_ns"] == pytest.approx(row["effort_ns"], rel=1e-6)
    assert s["final_pose"][:2] == pytest.approx([row["final_x_m"], row["final_y_m"]], abs=1e-6)
    assert s["final_drag_estimate"] == pytest.approx([row["final_drag_xu"], row["final_drag_yv"],
                                                      row["final_drag_nr"]], abs=1e-6)


def test_cli_errors_are_one_line(tmp_path):
    bad = write(tmp_path, 'name = "x"\nbase = "paper-sim"\n[grid]\n"controller.kp" = [0.0]\n')
    for args in ([str(bad)], [str(tmp_path / "none.toml")], [str(bad), "--workers", "0"], []):
        p = subprocess.run([sys.executable, "-m", "console.campaign", *args], cwd=tmp_path, env=ENV,
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and p.stderr.startswith("tugswarm: error: ") and p.stderr.count("\n") == 1, args
    p = subprocess.run([sys.executable, "-m", "console.campaign", str(bad)], cwd=tmp_path, env=ENV,
                       capture_output=True, text=True, timeout=60)
    assert 'grid."controller.kp"[0]: must be > 0, got 0.0' in p.stderr
