"""Issue 12 against real processes (`tugswarm serve --live` and `tugswarm tugsim`): a goal right after arming is
planned; refusals name their real cause; on an unsigned loopback link a stranger's packets are dropped and counted
(they cannot bring a killed tug back); sockets bound to loopback; `live.*` counters fresh every tick."""

import itertools
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from live_harness import Tugsim, arm_all, running_live_console, wait_until, write_fleet

from console.live.wire import mavlink as M
from console.server import free_port

pytestmark = pytest.mark.hil

REPO = Path(__file__).resolve().parents[2]
TOKEN = "live-trust-token-0123456789"
GOAL = {"x": 2.6, "y": 3.3, "psi_deg": 10.0}


class ServeLive:
    """`python -m console.cli serve --live FLEET` as a subprocess, with an httpx client."""

    def __init__(self, fleet: Path, tmp: Path):
        self.port = free_port()
        env = {k: v for k, v in os.environ.items() if k != "TUGSWARM_TOKEN"} | {"TUGSWARM_TOKEN": TOKEN}
        env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "console.cli", "serve", "--live", str(fleet), "--no-viewer", "--no-record",
             "--api-port", str(self.port)], cwd=tmp, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.c = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", headers={"Authorization": f"Bearer {TOKEN}"},
                              timeout=10)

    def state(self):
        try:
            return self.c.get("/api/state").json()
        except httpx.TransportError:
            assert self.proc.poll() is None, self.proc.stderr.read()
            return None

    def close(self):
        self.c.close()
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _up(srv, n=6):
    return wait_until(lambda: (s := srv.state()) is not None and s["live"] is not None and s["live"]["tracker_ok"]
                      and sum(t["link"] == "OK" for t in s["tugs"]) >= n and s, 20, interval=0.05,
                      what="serve --live up with its links")


def test_goal_right_after_arm_is_planned_and_refusals_name_the_cause(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")["path"]
    with Tugsim(f) as ts, ServeLive(f, tmp_path) as srv:
        _up(srv)
        c = srv.c
        for attempt in range(3):   # arm, goal at once: planned every time (no 0.2 s wait for a heartbeat)
            r = arm_all(c)
            r = c.post("/api/goal", json=GOAL if attempt % 2 == 0 else {"x": 2.0, "y": 3.0, "psi_deg": 0.0})
            assert r.status_code == 200, (attempt, r.text)
            assert c.post("/api/disarm").status_code == 200
            wait_until(lambda: not any(t["armed"] for t in ts.state()["tugs"]), 10, what="disarmed")
        s = wait_until(lambda: (st := srv.state())["closure"]["ok"] is False and st, 3)
        r = c.post("/api/goal", json=GOAL)
        assert r.status_code == 409 and r.json()["error"].startswith(
            "tugs 1 (tug-1), 2 (tug-2), 3 (tug-3), 4 (tug-4), 5 (tug-5), 6 (tug-6) not armed: "), r.text

        # Two tugs refuse to arm and one is dead: the refusal says exactly that, before any closure message.
        ts.post("/tugs/3/refuse_arm", {"on": True})
        ts.post("/tugs/4/refuse_arm", {"on": True})
        ts.kill(5)
        wait_until(lambda: srv.state()["tugs"][4]["link"] == "LOST", 3)
        res = {t["system_id"]: t for t in c.post("/api/arm").json()["tugs"]}
        assert res[3]["result"] == "DENIED" and res[5]["result"] == "SKIPPED" and res[1]["result"] == "ACCEPTED"
        r = c.post("/api/goal", json=GOAL)
        assert r.status_code == 409, r.text
        # The tugs by their one id (the system id tugsim was told), names beside them.
        assert r.json()["error"] == ("tugs 3 (tug-3), 4 (tug-4) not armed; tug 5 (tug-5) link LOST: the swarm has "
                                     "no force closure without them"), r.text
        s = srv.state()
        assert any("refused: tugs 3 (tug-3), 4 (tug-4) not armed" in e["message"] for e in s["events"])


def _stranger_heartbeats(port: int, sysid: int, n: int, *, compid: int = 1, src_sysid=None) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    mav = M.MAVLink(None, src_sysid or sysid, compid)
    armed = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED
    for _ in range(n):
        s.sendto(M.MAVLink_heartbeat_message(M.MAV_TYPE_SURFACE_BOAT, 0, armed, 0, 4, 3).pack(mav),
                 ("127.0.0.1", port))
        mav.seq = (mav.seq + 1) % 256
        time.sleep(0.02)
    s.close()


def test_stranger_packets_on_an_unsigned_loopback_link_are_dropped_and_counted(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")   # unsigned, loopback: allowed (nothing beyond this machine)
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (svc, c, _):
        s = wait_until(lambda: (st := c.get("/api/state").json())["live"] is not None
                       and all(t["link"] == "OK" for t in st["tugs"]) and st, 8)
        eps = s["live"]["endpoints"]
        tug2 = f"udpout:127.0.0.1:{f['ports']['tugs'][1]}"
        for url, e in eps.items():                      # every socket on loopback only
            if url.startswith("udpout:"):
                assert e["bound"].startswith("127.0.0.1:"), (url, e)
        for ep in svc.loop.plant.link.endpoints.values():
            assert ep.sock.getsockname()[0] == "127.0.0.1"
        ts.kill(2)
        wait_until(lambda: c.get("/api/state").json()["tugs"][1]["link"] == "LOST", 3)
        before = c.get("/api/state").json()["live"]["dropped"]
        # A local stranger (another port) sends "armed" heartbeats as tug 2 to the console's socket for it.
        port = int(eps[tug2]["bound"].split(":")[1])
        _stranger_heartbeats(port, 2, 25)
        # ... and to the tracker's udpin socket: an unknown system, and the tracker's own system id. The tracker
        # has that port to itself, so its socket is connected to tugsim's tracker: the kernel drops both unread.
        trk = f["ports"]["tracker"]
        _stranger_heartbeats(trk, 77, 5)
        _stranger_heartbeats(trk, 200, 1, compid=197)
        time.sleep(0.3)
        s = c.get("/api/state").json()
        assert s["tugs"][1]["link"] == "LOST" and not s["tugs"][1]["armed"], s["tugs"][1]
        d = s["live"]["dropped"]
        assert d["wrong_peer"] - before["wrong_peer"] == 25, d
        assert d["unknown_system"] - before["unknown_system"] == 0, d       # never read: never counted
        assert s["live"]["endpoints"][tug2]["wrong_peer"] == 25
        assert s["live"]["dropped_total"] >= 25
        tr = s["live"]["endpoints"][f"udpin:127.0.0.1:{trk}"]
        assert tr["peers"] == 1 and tr["locked_to"] is not None and tr["unknown_source"] == 0, tr
        # Back from its real peer, it is heard again.
        ts.restart(2)
        wait_until(lambda: c.get("/api/state").json()["tugs"][1]["link"] == "OK", 10, what="the real tug 2 back")


def test_live_counters_fresh_every_tick(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")
    with Tugsim(f["path"]), running_live_console(f["path"], tmp_path) as (svc, c, _):
        loop = svc.loop
        wait_until(lambda: loop.snapshot.live is not None and all(t.link == "OK" for t in loop.snapshot.tugs), 8)
        seen = []
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            s = loop.snapshot
            if not seen or s.seq != seen[-1][0]:
                seen.append((s.seq, s.live["t"], s.live["packets"]["rx_packets"]))
            time.sleep(0.002)
        assert len(seen) >= 10
        ts_ = [t for _, t, _ in seen]
        assert all(b > a for a, b in itertools.pairwise(ts_)), "live counters not refreshed on some tick"
        s = c.get("/api/state").json()
        assert time.monotonic() - s["live"]["t"] < 0.5        # the same clock on one machine
        assert seen[-1][2] > seen[0][2]


@pytest.mark.parametrize("unsigned_ok", [False, True])
def test_unsigned_beyond_loopback_refused_or_alarmed(tmp_path, unsigned_ok):
    f = write_fleet(tmp_path / "fleet.toml", allow_unsigned=unsigned_ok or None)["path"]
    f.write_text(f.read_text().replace('endpoint = "udpin:127.0.0.1:', 'endpoint = "udpin:0.0.0.0:', 1))  # tracker
    if not unsigned_ok:
        p = subprocess.run([sys.executable, "-m", "console.cli", "serve", "--live", str(f), "--no-viewer",
                            "--no-record", "--api-port", str(free_port())], capture_output=True, text=True,
                           cwd=REPO, timeout=60, env={**os.environ, "TUGSWARM_TOKEN": TOKEN})
        assert p.returncode == 2 and "signing: missing, and udpin:0.0.0.0:" in p.stderr, p.stderr
        assert "allow_unsigned = true" in p.stderr
        return
    with Tugsim(f), running_live_console(f, tmp_path) as (_svc, c, _):
        s = wait_until(lambda: (st := c.get("/api/state").json())["live"] is not None and st, 8)
        assert any(a.startswith("UNSIGNED MAVLink beyond loopback (udpin:0.0.0.0:") for a in s["alarms"]), s["alarms"]


def test_serve_live_and_tugsim_refuse_a_fleet_whose_margins_one_lost_packet_can_trip(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml", console={"stale_s": 0.3}, tug={"deadman_s": 0.5})["path"]
    env = {**os.environ, "TUGSWARM_TOKEN": TOKEN}
    for cmd in (["console.cli", "serve", "--live", str(f), "--no-viewer", "--no-record", "--api-port",
                 str(free_port())], ["console.tugsim", str(f)]):
        p = subprocess.run([sys.executable, "-m", *cmd], capture_output=True, text=True, cwd=REPO, timeout=60,
                           env=env)
        assert p.returncode == 2 and p.stderr.strip().count("\n") == 0, p.stderr
        assert "console.stale_s: 0.3 s: a single lost heartbeat from tug[0]" in p.stderr, p.stderr
