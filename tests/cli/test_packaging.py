"""`pip install .` (not editable) gives a console that serves the dashboard and finds its example fleets and
campaigns: a wheel is built, unpacked outside the repository, and run from there."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path

import httpx
import pytest

from console.server import free_port

pytestmark = pytest.mark.process

REPO = Path(__file__).resolve().parents[2]


def test_every_package_is_listed():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(REPO).parts) for top in ("engine", "console")
             for p in (REPO / top).rglob("__init__.py")}
    assert found <= listed, f"packages missing from pyproject's [tool.setuptools] packages: {found - listed}"


def test_wheel_outside_the_repository_serves_the_dashboard(tmp_path):
    out = tmp_path / "wheel"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "-q", "-w", str(out)],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    whl = next(out.glob("tugswarm-*.whl"))
    names = zipfile.ZipFile(whl).namelist()
    for must in ("console/web/index.html", "console/web/app.js", "console/fleets/tank-loopback.toml",
                 "console/campaigns/paper-sim-current.toml", "engine/scenarios/paper-sim.toml"):
        assert must in names, must
    assert not [n for n in names if n.endswith(".key")], "a signing key must never ship"
    site = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(site)
    run = tmp_path / "elsewhere"
    run.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "TUGSWARM_TOKEN")}
    env["PYTHONPATH"] = str(site)  # the unpacked wheel first: its console, not the repository's
    probe = subprocess.run(
        [sys.executable, "-c", "import console, console.server as s, console.campaign.bench as c; "
         "print(console.__file__); print(s.WEB_DIR); print(c._builtin_campaign('paper-sim-current')); "
         "print(console.data_dir('fleets'))"],
        capture_output=True, text=True, env=env, cwd=run, timeout=120)
    assert probe.returncode == 0, probe.stderr
    lines = probe.stdout.split()
    assert all(ln.startswith(str(site)) for ln in lines), lines
    port = free_port()
    env["TUGSWARM_TOKEN"] = "packaging-token-123"
    p = subprocess.Popen([sys.executable, "-m", "console.cli", "serve", "--no-viewer", "--no-record",
                          "--api-port", str(port)], env=env, cwd=run, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE)
    try:
        t0 = time.monotonic()
        while True:
            try:
                page = httpx.get(f"http://127.0.0.1:{port}/", timeout=2)
                break
            except httpx.TransportError:
                assert p.poll() is None, p.stderr.read().decode()[-3000:]
                assert time.monotonic() - t0 < 60, "serve from the wheel did not answer"
                time.sleep(0.1)
        assert page.status_code == 200 and "Tugswarm" in page.text and "app.js" in page.text
        assert httpx.get(f"http://127.0.0.1:{port}/app.js", timeout=5).status_code == 200
        v = httpx.get(f"http://127.0.0.1:{port}/openapi.json", timeout=5).json()["info"]["version"]
        assert v == tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    finally:
        p.terminate()
        p.wait(10)
