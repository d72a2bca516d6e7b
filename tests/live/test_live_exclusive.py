"""Links are exclusive (issue 18, item 7): every UDP socket the console binds is its own (no SO_REUSEADDR
sharing), a second `serve --live` on the same fleet file exits with status 2 naming the busy port, and a stranger's
junk flood at the tracker port neither blinds the tracker nor starves it: the tracker's socket is connected to the
tracker once heard, so the kernel drops a stranger's datagrams before they are queued.

The flood comes from its own process (as an attacker's would) at 100,000 datagrams/s for 4 s against the
console (in this process) and tugsim (a real process) over loopback UDP. The pose-age and CPU figures at the
issue's 10 s are `python -m benchmarks.live_safety --part flood`.
"""

import socket
import subprocess
import sys

import pytest
from live_harness import REPO, TANK6, Tugsim, arm_all, running_live_console, wait_until, write_fleet

from benchmarks.live_flood import flood_once

pytestmark = pytest.mark.hil


def test_console_sockets_are_exclusive_and_a_second_console_exits_2_naming_the_port(tmp_path):
    fl = write_fleet(tmp_path / "fleet.toml", layout=TANK6)
    trk = fl["ports"]["tracker"]
    with running_live_console(fl["path"], tmp_path) as (svc, _c, _base):
        for ep in svc.loop.plant.link.endpoints.values():
            assert ep.sock.getsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR) == 0, ep.url
            assert ep.sock.getsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT) == 0, ep.url
        # Another program that asks to share the port (SO_REUSEADDR, as the old console did) cannot bind it.
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        with pytest.raises(OSError, match="Address already in use"):
            s.bind(("127.0.0.1", trk))
        s.close()
        # A second console on the same fleet file: the real `serve --live`, exits 2 and names the busy port.
        p = subprocess.run([sys.executable, "-m", "console.cli", "serve", "--live", str(fl["path"]), "--api-port",
                            "0", "--no-viewer", "--no-record"], cwd=REPO, capture_output=True, text=True,
                           timeout=60, env={"TUGSWARM_TOKEN": "second-console-token-0123", "PATH": "/usr/bin:/bin",
                                            "PYTHONPATH": str(REPO), "HOME": str(tmp_path)})
        assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
        assert f"UDP port {trk}" in p.stderr and "busy" in p.stderr, p.stderr
        assert "Traceback" not in p.stderr


def test_junk_flood_at_the_tracker_port_neither_blinds_nor_starves_the_tracker(tmp_path):
    fl = write_fleet(tmp_path / "fleet.toml", layout=TANK6)
    with Tugsim(fl["path"]), running_live_console(fl["path"], tmp_path) as (svc, c, _base):
        wait_until(lambda: (s := c.get("/api/state").json())["live"] is not None and s["live"]["tracker_ok"]
                   and all(t["link"] == "OK" for t in s["tugs"]), 10, what="links and tracker up")
        arm_all(c)
        # The tracker has a port of its own: once heard, its socket is connected to it (only its datagrams
        # are delivered by the kernel).
        ep_stats = c.get("/api/state").json()["live"]
        locked = [e.get("locked_to") for e in ep_stats["endpoints"].values() if "locked_to" in e]
        assert locked and locked[0] is not None and locked[0].startswith("127.0.0.1:"), ep_stats["endpoints"]
        r = flood_once(svc, c, fl["ports"]["tracker"], 100_000.0, 4.0)
        print("flood:", {k: v for k, v in r.items() if k != "live_dropped"})
        # The flood was real (asked 100 000/s for 4 s; a sender beside two CPU burners managed 23 000/s) ...
        assert r["sent"] > 100_000
        # ... and never reached the console's process: no datagram of it read, counted or parsed (the
        # tracker's own 50 Hz only). (Fleets whose tracker shares a port with tugs are guarded by the
        # stranger bucket instead: tests/live/test_endpoint_peers.py.)
        assert r["unknown_source"] == 0 and r["bad_crc"] == 0, r
        assert r["rx_parsed"] <= 60 * (r["seconds"] + 1), r
        # The tracker fresh all along: never past its timeout (0.5 s), so never "no fresh pose". The issue's
        # 0.2 s target for the pose age is measured by `python -m benchmarks.live_safety --part flood`.
        assert r["age_max_s"] < 0.5, r
        assert r["not_ok_samples"] == 0 and r["no_fresh_pose_events"] == 0, r
        s = c.get("/api/state").json()
        assert not any("no fresh pose" in a for a in s["alarms"]), s["alarms"]
