"""`tugswarm capability` as a user runs it: a real subprocess; the JSON against the engine and an LP."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from engine import load_scenario

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[2]


def run(*args):
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          env=os.environ | {"PYTHONPATH": str(ROOT)}, timeout=300)


def test_json_fields_exactly_and_values_match_an_lp(tmp_path):
    png = tmp_path / "cap.png"
    p = run("capability", "--scenario", "paper-sim", "--heading", "45", "--json", "--out", str(png))
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert list(d) == ["heading_deg", "direction_deg", "limit_mps", "limit_worst_loss_mps", "worst_tug_id"]
    assert d["heading_deg"] == 45.0 and d["direction_deg"] == [10.0 * k for k in range(36)]
    assert d["limit_worst_loss_mps"] == [0.0] * 36  # the paper's six tugs: every loss breaks closure
    assert all(1 <= t <= 6 for t in d["worst_tug_id"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sc = load_scenario("paper-sim")
    B, u = sc.layout.B, sc.layout.u_max
    psi = np.radians(90.0 - 45.0)
    for k in (0, 7, 13, 22, 31):
        a = np.radians(90.0 - d["direction_deg"][k])  # compass -> math
        c = np.array([np.cos(a), np.sin(a)])
        body = np.array([np.cos(psi) * c[0] + np.sin(psi) * c[1], -np.sin(psi) * c[0] + np.cos(psi) * c[1]])
        w = -np.array([sc.vessel.drag[0] * body[0], sc.vessel.drag[1] * body[1], 0.0])
        r = linprog(np.r_[np.zeros(B.shape[1]), -1.0], A_eq=np.hstack([B, -w[:, None]]), b_eq=np.zeros(3),
                    bounds=[(0, float(x)) for x in u] + [(0, None)], method="highs")
        assert d["limit_mps"][k] == pytest.approx(-r.fun, rel=1e-6)


def test_table_default_heading_and_errors():
    p = run("capability", "--scenario", "tank-current")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert "heading 270.0" in lines[0]  # the goal's 180 deg math heading is west
    assert lines[1].split()[0] == "toward" and len([ln for ln in lines if ln.startswith("  ")]) == 36
    assert "breaks force closure" in p.stdout
    bad = run("capability", "--scenario", "no-such-scenario")
    assert bad.returncode == 2 and "no-such-scenario" in bad.stderr
    h = run("capability", "--help")
    assert "--heading" in h.stdout and "--json" in h.stdout
