"""`tugswarm serve --live FLEET.toml` and `tugswarm tugsim` as real processes: start-up refusals name the field,
the console drives the fleet, and tugsim's command-line fault injection (--kill SYSID@S) is seen by the console."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from live_harness import Tugsim, arm_all, wait_until, write_fleet

from console.server import free_port

pytestmark = pytest.mark.hil

REPO = Path(__file__).resolve().parents[2]
TOKEN = "live-cli-token-0123456789"


def _env():
    env = {k: v for k, v in os.environ.items() if k != "TUGSWARM_TOKEN"}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env | {"TUGSWARM_TOKEN": TOKEN}


def _free_tcp() -> int:
    return free_port()


def _run(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True, text=True, cwd=REPO,
                          env=_env(), timeout=timeout)


def test_serve_live_refuses_a_bad_fleet_with_the_field(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")["path"]
    f.write_text(f.read_text().replace('profile = "actuator"', 'profile = "ardusub"'))
    p = _run("serve", "--live", str(f), "--no-viewer", "--no-record", "--api-port", str(_free_tcp()))
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0
    assert "defaults.profile (for tug[0]): must be one of actuator, rover" in p.stderr, p.stderr
    p = _run("serve", "--live", str(tmp_path / "missing.toml"), "--no-viewer", "--no-record")
    assert p.returncode == 2 and "no such file" in p.stderr


def test_tugsim_refusals(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")["path"]
    for args, needle in [(["--kill", "9@1"], "no tug with system id 9"), (["--kill", "x"], "SYSID@SECONDS"),
                         (["--drop", "2"], "--drop"), (["--scenario", "nope"], "nope")]:
        p = subprocess.run([sys.executable, "-m", "console.tugsim", str(f), *args], capture_output=True,
                           text=True, cwd=REPO, env=_env(), timeout=30)
        assert p.returncode == 2 and needle in p.stderr, (args, p.stderr)


def test_serve_live_process_with_tugsim_kill_from_its_command_line(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")["path"]
    port = _free_tcp()
    # serve first (its start-up is seconds on a busy machine), then tugsim, whose scheduled kill counts from its
    # own start: the kill is then seen after arming however slow the console was to start.
    proc = subprocess.Popen([sys.executable, "-m", "console.cli", "serve", "--live", str(f), "--no-viewer",
                             "--api-port", str(port), "--recordings", str(tmp_path / "rec")],
                            cwd=tmp_path, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    c = httpx.Client(base_url=f"http://127.0.0.1:{port}", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10)
    try:
        def state():
            try:
                return c.get("/api/state").json()
            except httpx.TransportError:
                assert proc.poll() is None, proc.stderr.read()
                return None

        wait_until(state, 60, interval=0.1, what="serve --live answering")
        with Tugsim(f, "--kill", "3@6.0") as ts:
            t_start = time.monotonic()

            def up():
                s = state()
                return s if s and all(t["link"] == "OK" for t in s["tugs"]) and s["live"]["tracker_ok"] else None
            s = wait_until(up, 15, interval=0.05, what="serve --live up with every link OK")
            assert s["plant"] == "live" and len(s["tugs"]) == 6
            arm_all(c)
            assert c.post("/api/tugs", json={"theta_deg": 10.0, "u_max": 5.0}).status_code == 409  # fleet's tugs
            assert c.post("/api/sim/reset").status_code == 409
            assert time.monotonic() - t_start < 6.0, "too slow to see the scheduled kill happen after arming"
            s = wait_until(lambda: (st := c.get("/api/state").json())["tugs"][2]["link"] == "LOST" and st, 12)
            assert s["mode"] == "safe" and not s["tugs"][2]["available"]
            assert not ts.state()["tugs"][2]["alive"]
    finally:
        c.close()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
    assert proc.returncode in (0, 130), err
    assert "live fleet hil: 6 tugs over MAVLink" in out, out
