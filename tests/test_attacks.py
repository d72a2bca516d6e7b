"""Issue 10's table, row by row, against the real `tugswarm serve` process: what an attacker or a careless client
tries, and what must (not) happen. Each test checks the mission state afterwards, so a refusal that still changed
something fails."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import threading
import time

import httpx
import pytest

from serverutil import TOKEN

EVIL = "http://evil.example"


def _rss_kb(pid: int) -> int:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def _poll(pred, timeout=15.0, interval=0.05, what="condition"):
    t0 = time.monotonic()
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"{what} not met within {timeout} s")
        time.sleep(interval)


def _mission(s) -> dict:
    """What an attack must not change."""
    st = s.client.get("/api/state").json()
    return {"goal": st["goal"], "estop": st["estop"], "gains": st["gains"],
            "tugs": [(t["id"], round(t["x"], 6), round(t["y"], 6), round(t["alpha_deg"], 6), t["enabled"])
                     for t in st["tugs"]]}


def _raw_request(port: int, head: str, body_bytes: int, chunked: bool = False) -> tuple[bytes, float]:
    """Send a request's head, then stream a huge body from a thread; return (the status line, seconds until it)."""
    sock = socket.create_connection(("127.0.0.1", port))
    sock.settimeout(10)
    stop = threading.Event()

    def pump():
        block = b"x" * 65536
        sent = 0
        try:
            while sent < body_bytes and not stop.is_set():
                if chunked:
                    sock.sendall(b"%x\r\n" % len(block) + block + b"\r\n")
                else:
                    sock.sendall(block)
                sent += len(block)
        except OSError:
            pass  # the server answered and closed: exactly what we want

    sock.sendall(head.encode())
    t0 = time.monotonic()
    th = threading.Thread(target=pump, daemon=True)
    th.start()
    buf = b""
    try:
        while b"\r\n" not in buf:
            chunk = sock.recv(4096)
            if not chunk:
                break
            buf += chunk
    finally:
        took = time.monotonic() - t0
        stop.set()
        sock.close()
        th.join(5)
    return buf.split(b"\r\n", 1)[0], took


@pytest.mark.parametrize("chunked", [False, True], ids=["content-length", "chunked"])
def test_huge_body_without_token_is_refused_before_it_is_read(serve, chunked):
    s = serve()
    s.wait_ready()
    before = _mission(s)
    rss0 = _rss_kb(s.proc.pid)
    size = 200 * 1024 * 1024
    head = (f"POST /api/goal HTTP/1.1\r\nHost: 127.0.0.1:{s.port}\r\nContent-Type: application/json\r\n"
            + ("Transfer-Encoding: chunked\r\n" if chunked else f"Content-Length: {size}\r\n") + "\r\n")
    status, took = _raw_request(s.port, head, size, chunked)
    assert status.startswith(b"HTTP/1.1 401"), status
    assert took < 1.0, took
    grown_mb = (_rss_kb(s.proc.pid) - rss0) / 1024
    assert grown_mb < 50, grown_mb
    assert _mission(s) == before


def test_huge_body_with_token_is_cut_at_the_limit(serve):
    s = serve()
    s.wait_ready()
    before = _mission(s)
    rss0 = _rss_kb(s.proc.pid)
    size = 200 * 1024 * 1024
    auth = f"Authorization: Bearer {TOKEN}\r\n"
    for head in (f"POST /api/goal HTTP/1.1\r\nHost: 127.0.0.1:{s.port}\r\n{auth}Content-Length: {size}\r\n\r\n",
                 f"POST /api/goal HTTP/1.1\r\nHost: 127.0.0.1:{s.port}\r\n{auth}Transfer-Encoding: chunked\r\n\r\n"):
        status, took = _raw_request(s.port, head, size, "chunked" in head)
        assert status.startswith(b"HTTP/1.1 413"), status
    assert (_rss_kb(s.proc.pid) - rss0) / 1024 < 50
    assert _mission(s) == before
    # An honest request still works after the attack.
    assert s.client.post("/api/goal", json={"x": 2.0, "y": 1.0}).status_code == 200


def test_foreign_host_header_is_refused(serve):
    """DNS rebinding: a page on evil.example resolved to 127.0.0.1 sends `Host: evil.example`."""
    s = serve()
    s.wait_ready()
    for path in ("/api/state", "/", "/api/recordings"):
        r = httpx.get(s.base + path, headers={"Host": "evil.example", "Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 400 and "evil.example" in r.json()["error"], (path, r.status_code, r.text)
    r = httpx.post(s.base + "/api/goal", json={"x": 1.0, "y": 1.0},
                   headers={"Host": f"evil.example:{s.port}", "Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 400
    assert s.client.get("/api/state").json()["goal"] is None
    # The console's own names are served.
    for host in (f"127.0.0.1:{s.port}", f"localhost:{s.port}"):
        assert httpx.get(s.base + "/api/state", headers={"Host": host}).status_code == 200


def test_cookie_session_and_cross_origin_refusal(serve):
    s = serve()
    s.wait_ready()
    r = httpx.post(s.base + "/api/session", headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 200, r.text
    station = r.json()["station"]
    assert station.startswith("dashboard-")
    sc = r.headers["set-cookie"].lower()
    assert "httponly" in sc and "samesite=strict" in sc
    jar = {"tugswarm_session": r.cookies["tugswarm_session"]}
    with httpx.Client(base_url=s.base, cookies=jar) as c:
        assert c.get("/api/session").json()["station"] == station
        # Another site's page riding the cookie: refused, nothing changes.
        r = c.post("/api/goal", json={"x": 3.0, "y": 1.0}, headers={"Origin": EVIL})
        assert r.status_code == 403, r.text
        assert s.client.get("/api/state").json()["goal"] is None
        # The console's own page: planned, and that session is now in command.
        r = c.post("/api/goal", json={"x": 3.0, "y": 1.0}, headers={"Origin": s.base})
        assert r.status_code == 200, r.text
        assert s.client.get("/api/command").json()["station"] == station
        assert c.delete("/api/session").status_code == 200
    with httpx.Client(base_url=s.base, cookies=jar) as c:  # the old cookie is dead after sign-out
        assert c.post("/api/hold").status_code == 401


def test_command_authority_and_estop_from_anyone(serve):
    s = serve()
    s.wait_ready()
    a = httpx.Client(base_url=s.base, headers={"Authorization": f"Bearer {TOKEN}", "X-Tugswarm-Station": "bridge"})
    b = httpx.Client(base_url=s.base, headers={"Authorization": f"Bearer {TOKEN}", "X-Tugswarm-Station": "wing"})
    try:
        assert a.post("/api/goal", json={"x": 2.0, "y": 0.0}).status_code == 200
        cmd = a.get("/api/command").json()
        assert cmd["station"] == "api-bridge" and cmd["you"] == "api-bridge"
        for call in (lambda: b.post("/api/goal", json={"x": 5.0, "y": 5.0}), lambda: b.post("/api/hold"),
                     lambda: b.post("/api/gains", json={"kp": 3.0}),
                     lambda: b.put("/api/tugs/0", json={"alpha_deg": 10.0})):
            r = call()
            assert r.status_code == 409 and "api-bridge" in r.json()["error"], r.text
        st = s.client.get("/api/state").json()
        assert st["goal"][:2] == [2.0, 0.0]
        # The e-stop is anyone's, in command or not.
        assert b.post("/api/estop").status_code == 200
        assert s.client.get("/api/state").json()["estop"] is True
        # Taking command: an event names both stations; then the new one can reset.
        r = b.post("/api/command/take")
        assert r.status_code == 200 and r.json()["station"] == "api-wing", r.text
        assert a.post("/api/estop/reset").status_code == 409
        assert b.post("/api/estop/reset").status_code == 200
        ev = s.client.get("/api/state").json()["events"]
        assert any(e["kind"] == "command" and "api-wing" in e["message"] and "api-bridge" in e["message"] for e in ev)
    finally:
        a.close()
        b.close()


def test_estop_latch_rules_and_sim_reset(serve):
    s = serve()
    s.wait_ready()
    c = s.client
    assert c.post("/api/goal", json={"x": 2.5, "y": 0.0}).status_code == 200
    _poll(lambda: c.get("/api/state").json()["pose"][0] > 0.5, what="the barge moving toward the goal")
    assert c.post("/api/estop").status_code == 200
    for path, body in (("/api/goal", {"x": 1.0, "y": 1.0}), ("/api/hold", None), ("/api/sim/reset", None)):
        r = c.post(path, json=body) if body is not None else c.post(path)
        assert r.status_code == 409 and "e-stop latched" in r.json()["error"], (path, r.text)
    st = c.get("/api/state").json()
    assert st["estop"] and st["goal"][:2] == [2.5, 0.0]
    assert c.post("/api/estop/reset").status_code == 200
    # After a goal, a reset starts at the scenario's start, holds there (not the stale pre-reset point), keeps
    # the latch rules, and starts a new recording file.
    assert c.post("/api/goal", json={"x": 4.0, "y": 1.0}).status_code == 200
    _poll(lambda: c.get("/api/state").json()["pose"][0] > 0.3)
    files_before = set(s.recordings.glob("*.mcap"))
    r = c.post("/api/sim/reset")
    assert r.status_code == 200, r.text
    _poll(lambda: c.get("/api/state").json()["t"] > 1.0, what="ticks after the reset")
    st = c.get("/api/state").json()
    start = c.get("/api/scenario").json()["mission"]["start"]
    assert abs(st["pose"][0] - start[0]) < 0.05 and abs(st["pose"][1] - start[1]) < 0.05, st["pose"]
    assert st["goal"] is None or abs(st["goal"][0] - start[0]) < 0.05, st["goal"]
    assert max(t["thrust"] for t in st["tugs"]) < 1.0, st["tugs"]
    assert not st["estop"]
    _poll(lambda: len(set(s.recordings.glob("*.mcap")) - files_before) == 1, what="a new recording file")


def test_regulate_goal_beyond_capability_is_refused(serve):
    s = serve()
    s.wait_ready()
    r = s.client.post("/api/goal", json={"x": 500.0, "y": 300.0, "regulate": True})
    assert r.status_code == 422, r.text
    assert s.client.get("/api/state").json()["goal"] is None
    r = s.client.post("/api/goal", json={"x": 0.3, "y": 0.1, "regulate": True})
    assert r.status_code == 200, r.text


def test_goal_flood_leaves_the_estop_on_time(serve):
    """1,000 goals/s with the token from 4 threads, the e-stop in the middle: it latches within a tick, and the
    flood is turned away (429) or coalesced rather than queued."""
    s = serve()
    s.wait_ready()
    stop = threading.Event()
    codes: dict[int, int] = {}

    def flood(i):
        with httpx.Client(base_url=s.base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10) as c:
            k = 0
            while not stop.is_set():
                r = c.post("/api/goal", json={"x": 1.0 + (k % 7) * 0.1, "y": 0.5})
                codes[r.status_code] = codes.get(r.status_code, 0) + 1
                k += 1
                time.sleep(0.004)

    ths = [threading.Thread(target=flood, args=(i,), daemon=True) for i in range(4)]
    for t in ths:
        t.start()
    try:
        time.sleep(1.5)
        r = s.client.post("/api/estop")
        assert r.status_code == 200, r.text
        st = s.client.get("/api/state").json()
        assert st["estop"] and all(t["thrust"] == 0.0 for t in st["tugs"])
        time.sleep(0.5)
        assert s.client.get("/api/state").json()["estop"]  # the flood cannot clear it
    finally:
        stop.set()
        for t in ths:
            t.join(10)
    assert sum(codes.values()) > 100, codes
    assert set(codes) <= {200, 409, 429}, codes


def test_recordings_folder_deleted_raises_an_alarm(serve, tmp_path):
    s = serve()
    s.wait_ready()
    _poll(lambda: list(s.recordings.glob("*.mcap")))
    shutil.rmtree(s.recordings)
    st = _poll(lambda: (lambda d: d if any("record" in a for a in d["alarms"]) else None)(
        s.client.get("/api/state").json()), what="a recording alarm")
    assert any("record" in a for a in st["alarms"]), st["alarms"]
    t0 = st["t"]
    _poll(lambda: s.client.get("/api/state").json()["t"] > t0 + 0.5, what="the loop still ticking")


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tmpfs needs root (CI runs as root)")
def test_full_disk_keeps_the_loop_alive(serve, tmp_path):
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], check=True)
    try:
        s = serve(recordings=mnt)
        s.wait_ready()
        assert s.client.post("/api/goal", json={"x": 3.0, "y": 1.0}).status_code == 200
        # Fill the rest of the disk so the recorder's next chunk cannot be written.
        try:
            with open(mnt / "filler", "wb") as f:
                while True:
                    f.write(b"\0" * 65536)
        except OSError:
            pass  # No space left on device: full
        st = _poll(lambda: (lambda d: d if any("recording stopped" in a for a in d["alarms"]) else None)(
            s.client.get("/api/state").json()), timeout=20, what="the recording-stopped alarm")
        assert any("No space left" in a for a in st["alarms"]), st["alarms"]
        t0 = st["t"]
        _poll(lambda: s.client.get("/api/state").json()["t"] > t0 + 0.5, what="the loop still ticking")
        r = s.client.get("/api/state")
        assert r.status_code == 200 and r.json()["watchdog"]["ok"]
        assert s.client.post("/api/estop").status_code == 200
        assert s.client.get("/api/state").json()["estop"]
        assert s.client.post("/api/hold").status_code == 409  # latched, and answered: the loop is alive
        s.close()
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)
