"""`python -m console.ctl` end to end against a real `tugswarm serve` process."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest
from serverutil import REPO, TOKEN

pytestmark = pytest.mark.process


def ctl(s, *args, token=TOKEN, timeout=60, config_home=None, url=True, extra_env=None):
    """ctl against serve `s`; `config_home`: its $XDG_CONFIG_HOME (default: an empty one: no kept token)."""
    env = {k: v for k, v in os.environ.items() if k not in ("TUGSWARM_TOKEN", "TUGSWARM_URL")}
    env["PYTHONPATH"] = str(REPO)
    env["XDG_CONFIG_HOME"] = str(config_home or (s.tmp / "ctl-config"))
    env.update(extra_env or {})
    if token is not None:
        env["TUGSWARM_TOKEN"] = token
    r = subprocess.run([sys.executable, "-m", "console.client.ctl", *(["--url", s.base] if url else []), *args],
                       env=env, cwd=s.tmp,
                       capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    return r.returncode, r.stdout, r.stderr


def test_ctl_end_to_end(serve):
    s = serve(speed=10)   # the process boundary is tested here, not the mission's real time
    s.wait_ready()
    rc, out, err = ctl(s, "state")
    assert rc == 0 and "mode hold" in out, err
    # goal --wait: exit 0 on station
    # The heading is a compass heading: 090 (east) is psi 0.
    rc, out, err = ctl(s, "goal", "0.5", "-0.3", "090", "--wait", "--timeout", "40", "--station", "tow")
    assert rc == 0, err
    assert "on station" in out and "goal (0.50 m, -0.30 m, HDG 090.0)" in out
    st = s.client.get("/api/state").json()
    assert abs(st["pose"][0] - 0.5) < 0.25 and abs(st["pose"][1] + 0.3) < 0.25
    assert st["goal"][2] == pytest.approx(0.0, abs=1e-9)
    rc, out, err = ctl(s, "state")
    assert rc == 0 and "HDG 090.00" in out, out
    # --psi: the math angle, as the API's psi_deg (30 deg is HDG 060)
    rc, out, err = ctl(s, "goal", "0.5", "-0.3", "30", "--psi", "--station", "tow")
    assert rc == 0 and "HDG 060.0" in out, err
    assert s.client.get("/api/state").json()["goal"][2] == pytest.approx(math.radians(30.0))
    assert st["command"]["station"] == "tow"
    # a refused goal: non-zero, the API's reason on one line of stderr
    rc, out, err = ctl(s, "goal", "1e6", "0", "0", "--station", "tow")
    assert rc == 1 and err.count("\n") == 1 and "422" in err and "outside the workspace" in err
    # another station: refused with who is in command
    rc, out, err = ctl(s, "goal", "1", "1", "0", "--station", "intruder")
    assert rc == 1 and "tow is in command" in err
    # e-stop from any station latches within one tick: the very next state read shows it
    rc, out, err = ctl(s, "estop", "--station", "intruder")
    assert rc == 0 and "E-STOP latched" in out
    st = s.client.get("/api/state").json()
    assert st["estop"] is True and st["mode"] == "estop" and all(t["thrust"] == 0.0 for t in st["tugs"])
    rc, out, err = ctl(s, "goal", "1", "1", "0", "--station", "tow", "--wait")
    assert rc == 1 and "e-stop latched: reset first" in err
    rc, out, err = ctl(s, "estop", "--reset", "--station", "tow")
    assert rc == 0 and "released" in out
    # the other reads
    rc, out, err = ctl(s, "tugs")
    assert rc == 0 and len(out.strip().splitlines()) == 1 + len(st["tugs"])
    rc, out, err = ctl(s, "recordings", "--json")
    assert rc == 0 and any(r["recording_now"] for r in json.loads(out))
    rc, out, err = ctl(s, "command", "take", "--station", "ops")
    assert rc == 0 and "in command: ops" in out
    rc, out, err = ctl(s, "watch", "--count", "3")
    lines = out.strip().splitlines()
    assert rc == 0 and len(lines) == 3 and all("mode hold" in ln and "cmd ops" in ln for ln in lines)
    rc, out, err = ctl(s, "arm", "--station", "ops")
    assert rc == 1 and "live tugs" in err
    rc, out, err = ctl(s, "hold", token=None)                     # no token: 401, said in one line
    assert rc == 1 and "401" in err and "bearer" in err


def test_ctl_goal_wait_ended_by_estop_and_unreachable(serve, tmp_path):
    s = serve()
    s.wait_ready()
    env = {k: v for k, v in os.environ.items() if k != "TUGSWARM_TOKEN"} | {"PYTHONPATH": str(REPO),
                                                                           "TUGSWARM_TOKEN": TOKEN}
    p = subprocess.Popen([sys.executable, "-m", "console.client.ctl", "--url", s.base, "goal", "20", "0", "0", "--wait"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        import time
        t0 = time.monotonic()
        while s.client.get("/api/state").json()["mode"] != "track":
            assert time.monotonic() - t0 < 20 and p.poll() is None
            time.sleep(0.05)
        assert s.client.post("/api/estop").status_code == 200
        _out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 4 and "e-stopped" in err and "E-STOP from api" in err
    rc, _out, err = ctl(s, "goal", "1", "1", "0", "--timeout", "1", "--wait", "--url", "http://127.0.0.1:9")
    assert rc == 3 and "cannot reach the console" in err
    tf = tmp_path / "tok"
    tf.write_text("short")
    rc, _out, err = ctl(s, "hold", "--token-file", str(tf), token=None)
    assert rc == 2 and "at least 8 characters" in err


def test_ctl_alarms_and_ack(serve):
    s = serve()
    s.wait_ready()
    rc, out, err = ctl(s, "alarms")
    assert rc == 0 and "no active alarms" in out, err
    ctl(s, "estop", "--station", "bridge")
    rc, out, err = ctl(s, "alarms")
    assert rc == 0 and "1 unacknowledged" in out and "ALARM" in out and "e-stop: E-STOP latched" in out, out
    aid = int(out.splitlines()[1].split()[0])
    rc, out, err = ctl(s, "ack", str(aid + 50))
    assert rc == 1 and "404" in err and str(aid + 50) in err
    rc, out, err = ctl(s, "ack", "--station", "deck")
    assert rc == 0 and out.strip() == f"acknowledged {aid} as deck", out
    rc, out, err = ctl(s, "alarms", "--json")
    a = json.loads(out)["active"][0]
    assert (a["state"], a["acked_by"]) == ("active_acked", "deck")


def test_ctl_reads_the_kept_token_and_tugswarm_url(serve):
    """No token given: ctl uses the token serve keeps ($XDG_CONFIG_HOME/tugswarm/token); no --url: $TUGSWARM_URL.
    A named station signs in with its own credential and is signed out when the command ends."""
    s = serve(token=None)                          # serve generates its token and keeps it in s.config_home
    kept = (s.config_home / "tugswarm" / "token")
    import time
    t0 = time.monotonic()
    while not kept.exists():
        assert time.monotonic() - t0 < 30 and s.proc.poll() is None, s.stderr()
        time.sleep(0.05)
    tok = kept.read_text().strip()
    s.client.headers["Authorization"] = f"Bearer {tok}"
    s.wait_ready()
    rc, out, err = ctl(s, "command", "take", "--station", "tow", token=None, config_home=s.config_home, url=False,
                       extra_env={"TUGSWARM_URL": s.base})
    assert rc == 0 and "in command: tow" in out, err
    # The station ended with the command: the name is free for the next ctl call (not 409).
    rc, out, err = ctl(s, "hold", "--station", "tow", token=None, config_home=s.config_home, url=False,
                       extra_env={"TUGSWARM_URL": s.base})
    assert rc == 0, err
    assert s.client.get("/api/state").json()["command"]["station"] == "tow"
    # Without a kept token (an empty config dir) and no token: 401, said in one line.
    rc, out, err = ctl(s, "hold", token=None)
    assert rc == 1 and "401" in err
