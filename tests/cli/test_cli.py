"""The `tugswarm` command as a user runs it: a real subprocess, real files."""

import json
import os
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from console.recording import Recording

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[2]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, env=os.environ | {"PYTHONPATH": str(ROOT)}, timeout=300)


def test_simulate_json_and_recording(tmp_path):
    out = tmp_path / "run.mcap"
    p = run("simulate", "--duration", "20", "--out", str(out), "--json", "--quiet")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["scenario"] == "paper-sim" and s["recording"] == str(out)
    assert s["peak_tracking_error_m"] < 0.01
    rec = Recording.open(out)
    assert not rec.damaged
    a = rec.control_arrays()
    assert a["t"].shape == (2001,) and a["thrust"].shape == (2001, 6)
    assert rec.config["name"] == "paper-sim" and len(rec.config["hull"]["polygon"]) == 6
    np.testing.assert_allclose(a["pose"][-1], s["final_pose"])
    assert np.all(a["thrust"] >= 0) and np.all(a["thrust"] <= 50)
    assert any(e["kind"] == "goal" for e in rec.events())


def test_simulate_default_path_in_recordings(tmp_path):
    p = run("simulate", "--duration", "1", "--json", "--quiet", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rec = Path(json.loads(p.stdout)["recording"])
    assert rec.parent.name == "recordings" and rec.name.startswith("paper-sim-") and rec.suffix == ".mcap"


def test_human_summary_and_progress_bar(tmp_path):
    p = run("simulate", "--duration", "2", "--no-record", "--allocator", "commutation")
    assert p.returncode == 0
    assert "final error" in p.stdout and "peak thrust" in p.stdout and "allocator commutation" in p.stdout


def _scenario_file(tmp_path, mutate):
    d = tomllib.loads((resources.files("engine") / "scenarios" / "paper-sim.toml").read_text())
    mutate(d)
    lines = []

    def dump(prefix, table):
        scal = {k: v for k, v in table.items() if not isinstance(v, dict)}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in scal.items():
            lines.append(f"{k} = {json.dumps(v)}" if not isinstance(v, list) or not v or not isinstance(v[0], dict)
                         else f"{k} = [" + ", ".join("{" + ", ".join(f"{a} = {json.dumps(b)}" for a, b in t.items()) + "}"
                                                     for t in v) + "]")
        for k, v in table.items():
            if isinstance(v, dict):
                dump(f"{prefix}.{k}" if prefix else k, v)

    dump("", d)
    f = tmp_path / "s.toml"
    f.write_text("\n".join(lines).replace("NaN", "nan"))
    return f


@pytest.mark.parametrize(("args", "needle"), [
    (("--duration", "nan"), "--duration"),
    (("--rate", "-5"), "--rate"),
    (("--scenario", "atlantis"), "no such built-in scenario"),
    (("--allocator", "magic"), "--allocator"),
    (("--out", "/proc/forbidden/run.mcap"), "/proc/forbidden"),
])
def test_bad_arguments_one_line_error(args, needle):
    p = run("simulate", "--quiet", *args)
    assert p.returncode == 2
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert len([ln for ln in p.stderr.splitlines() if "error" in ln]) == 1


@pytest.mark.parametrize(("mutate", "needle"), [
    (lambda d: d["vessel"].__setitem__("mass", [-19.0, 35.2, 4.2]), "vessel.mass"),
    (lambda d: d["vessel"].__setitem__("drag", [float("nan"), 10.0, 1.0]), "vessel.drag[0]"),
    (lambda d: d["swarm"].__setitem__("tugs", d["swarm"]["tugs"][:3]), "at least 4 tugs"),
    (lambda d: d["swarm"]["tugs"][1].__setitem__("alpha_deg", 180.0), "force closure"),
])
def test_bad_scenario_file_one_line_error(tmp_path, mutate, needle):
    f = _scenario_file(tmp_path, mutate)
    p = run("simulate", "--quiet", "--no-record", "--scenario", str(f))
    assert p.returncode == 2, p.stdout
    assert needle in p.stderr and "Traceback" not in p.stderr and p.stderr.count("\n") == 1


def test_help_explains():
    p = run("simulate", "--help")
    assert p.returncode == 0 and "--allocator" in p.stdout and "commutation" in p.stdout
    p = run("--help")
    assert "simulate" in p.stdout and "serve" in p.stdout


def test_benchmarks_are_the_repositorys_not_the_installed_commands():
    """The benchmarks live in benchmarks/ (`./dev bench NAME`, `python -m benchmarks.NAME`): the installed
    `tugswarm` has no `bench`; `python -m benchmarks.engine` checks its arguments."""
    p = run("bench")
    assert p.returncode == 2 and "invalid choice: 'bench'" in p.stderr, p.stderr
    p = subprocess.run([sys.executable, "-m", "benchmarks.engine", "--sizes", "3"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and "--sizes: every swarm size must be at least 4" in p.stderr, p.stderr


