"""Issue 10's table, row by row, against the real `tugswarm serve` process: what an attacker or a careless client
tries, and what must (not) happen. Each test checks the mission state afterwards, so a refusal that still changed
something fails."""

from __future__ import annotations

import functools
import os
import shutil
import socket
import subprocess
import threading
import time

import httpx
import pytest
import serverutil
from serverutil import TOKEN
from stationutil import station_client, station_headers

EVIL = "http://evil.example"


# Attacks load the machine: a longer default wait than the suite's.
wait_until = functools.partial(serverutil.wait_until, timeout=15.0, interval=0.05)

def _rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        lines = f.read().splitlines()
    for line in lines:
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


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


@pytest.mark.process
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


@pytest.mark.process
def test_huge_body_with_token_is_cut_at_the_limit(serve):
    s = serve()
    s.wait_ready()
    before = _mission(s)
    rss0 = _rss_kb(s.proc.pid)
    size = 200 * 1024 * 1024
    auth = f"Authorization: Bearer {TOKEN}\r\n"
    for head in (f"POST /api/goal HTTP/1.1\r\nHost: 127.0.0.1:{s.port}\r\n{auth}Content-Length: {size}\r\n\r\n",
                 f"POST /api/goal HTTP/1.1\r\nHost: 127.0.0.1:{s.port}\r\n{auth}Transfer-Encoding: chunked\r\n\r\n"):
        status, _took = _raw_request(s.port, head, size, "chunked" in head)
        assert status.startswith(b"HTTP/1.1 413"), status
    assert (_rss_kb(s.proc.pid) - rss0) / 1024 < 50
    assert _mission(s) == before
    # An honest request still works after the attack.
    assert s.client.post("/api/goal", json={"x": 2.0, "y": 1.0}).status_code == 200


@pytest.mark.process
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


@pytest.mark.process
def test_cookie_session_and_cross_origin_refusal(serve):
    s = serve()
    s.wait_ready()
    r = httpx.post(s.base + "/api/session", headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 200, r.text
    station = r.json()["station"]
    csrf = {"X-Tugswarm-CSRF": r.json()["csrf"]}
    assert station.startswith("dashboard-")
    sc = r.headers["set-cookie"].lower()
    assert "httponly" in sc and "samesite=strict" in sc
    jar = {"tugswarm_session": r.cookies["tugswarm_session"]}
    with httpx.Client(base_url=s.base, cookies=jar) as c:
        assert c.get("/api/session").json()["station"] == station
        # Another site's page riding the cookie: refused, nothing changes.
        r = c.post("/api/goal", json={"x": 3.0, "y": 1.0}, headers={"Origin": EVIL} | csrf)
        assert r.status_code == 403, r.text
        assert s.client.get("/api/state").json()["goal"] is None
        # The console's own page: planned, and that session is now in command.
        r = c.post("/api/goal", json={"x": 3.0, "y": 1.0}, headers={"Origin": s.base} | csrf)
        assert r.status_code == 200, r.text
        assert s.client.get("/api/command").json()["station"] == station
        assert c.delete("/api/session", headers=csrf).status_code == 200
    with httpx.Client(base_url=s.base, cookies=jar) as c:  # the old cookie is dead after sign-out
        assert c.post("/api/hold", headers=csrf).status_code == 401


@pytest.mark.process
def test_command_authority_and_estop_from_anyone(serve):
    s = serve()
    s.wait_ready()
    a = station_client(s.base, "bridge")
    b = station_client(s.base, "wing")
    try:
        assert a.post("/api/goal", json={"x": 2.0, "y": 0.0}).status_code == 200
        cmd = a.get("/api/command").json()
        assert cmd["station"] == "bridge" and cmd["you"] == "bridge"
        for call in (lambda: b.post("/api/goal", json={"x": 5.0, "y": 5.0}), lambda: b.post("/api/hold"),
                     lambda: b.post("/api/gains", json={"kp": 3.0}),
                     lambda: b.put("/api/tugs/1", json={"alpha_deg": 10.0})):
            r = call()
            assert r.status_code == 409 and "bridge" in r.json()["error"], r.text
        st = s.client.get("/api/state").json()
        assert st["goal"][:2] == [2.0, 0.0]
        # The e-stop is anyone's, in command or not.
        assert b.post("/api/estop").status_code == 200
        assert s.client.get("/api/state").json()["estop"] is True
        # Taking command: an event names both stations; then the new one can reset.
        r = b.post("/api/command/take")
        assert r.status_code == 200 and r.json()["station"] == "wing", r.text
        assert a.post("/api/estop/reset").status_code == 409
        assert b.post("/api/estop/reset").status_code == 200
        ev = s.client.get("/api/state").json()["events"]
        assert any(e["kind"] == "command" and "wing" in e["message"] and "bridge" in e["message"] for e in ev)
    finally:
        a.close()
        b.close()


@pytest.mark.process
def test_estop_latch_rules_and_sim_reset(serve):
    s = serve()
    s.wait_ready()
    c = s.client
    assert c.post("/api/goal", json={"x": 2.5, "y": 0.0}).status_code == 200
    wait_until(lambda: c.get("/api/state").json()["pose"][0] > 0.5, what="the barge moving toward the goal")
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
    wait_until(lambda: c.get("/api/state").json()["pose"][0] > 0.3)
    files_before = set(s.recordings.glob("*.mcap"))
    r = c.post("/api/sim/reset")
    assert r.status_code == 200, r.text
    wait_until(lambda: c.get("/api/state").json()["t"] > 1.0, what="ticks after the reset")
    st = c.get("/api/state").json()
    start = c.get("/api/scenario").json()["mission"]["start"]
    assert abs(st["pose"][0] - start[0]) < 0.05 and abs(st["pose"][1] - start[1]) < 0.05, st["pose"]
    assert st["goal"] is None or abs(st["goal"][0] - start[0]) < 0.05, st["goal"]
    assert max(t["thrust"] for t in st["tugs"]) < 1.0, st["tugs"]
    assert not st["estop"]
    wait_until(lambda: len(set(s.recordings.glob("*.mcap")) - files_before) == 1, what="a new recording file")


@pytest.mark.process
def test_regulate_goal_beyond_capability_is_refused(serve):
    s = serve()
    s.wait_ready()
    r = s.client.post("/api/goal", json={"x": 500.0, "y": 300.0, "regulate": True})
    assert r.status_code == 422, r.text
    assert s.client.get("/api/state").json()["goal"] is None
    r = s.client.post("/api/goal", json={"x": 0.3, "y": 0.1, "regulate": True})
    assert r.status_code == 200, r.text


@pytest.mark.process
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
    # The flood happened (a sanity floor: beside two CPU-bound processes the 4 threads managed 91 in 2 s).
    assert sum(codes.values()) > 40, codes
    assert set(codes) <= {200, 409, 429}, codes


@pytest.mark.process
def test_recordings_folder_deleted_raises_an_alarm(serve, tmp_path):
    s = serve()
    s.wait_ready()
    wait_until(lambda: list(s.recordings.glob("*.mcap")))
    shutil.rmtree(s.recordings)
    st = wait_until(lambda: (lambda d: d if any("record" in a for a in d["alarms"]) else None)(
        s.client.get("/api/state").json()), what="a recording alarm")
    assert any("record" in a for a in st["alarms"]), st["alarms"]
    t0 = st["t"]
    wait_until(lambda: s.client.get("/api/state").json()["t"] > t0 + 0.5, what="the loop still ticking")


@pytest.mark.process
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
        st = wait_until(lambda: (lambda d: d if any("recording stopped" in a for a in d["alarms"]) else None)(
            s.client.get("/api/state").json()), timeout=20, what="the recording-stopped alarm")
        assert any("No space left" in a for a in st["alarms"]), st["alarms"]
        t0 = st["t"]
        wait_until(lambda: s.client.get("/api/state").json()["t"] > t0 + 0.5, what="the loop still ticking")
        r = s.client.get("/api/state")
        assert r.status_code == 200 and r.json()["watchdog"]["ok"]
        assert s.client.post("/api/estop").status_code == 200
        assert s.client.get("/api/state").json()["estop"]
        assert s.client.post("/api/hold").status_code == 409  # latched, and answered: the loop is alive
        s.close()
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


# The viewer, against the real process -------------------------------------------------------------------------
def _ws(s, path="/viewer"):
    return s.base.replace("http://", "ws://") + path


@pytest.mark.process
def test_viewer_attacker_on_every_port_and_path_changes_nothing(serve):
    from viserclient import ViserTestClient, message

    s = serve(viewer=True)
    s.wait_ready()
    v = s.client.get("/api/viewer").json()
    assert v["url"] == f"{s.base}/viewer/" and v["internal_port"] != s.port
    assert s.client.post("/api/estop").status_code == 200  # the operator latched it; nobody else may reset it
    before = _mission(s)
    clients = []
    try:
        # Every path of the API port: a hostile Origin never gets an upgrade.
        for path in ("/viewer", "/viewer/", "/", "/api/stream", "/api/state", "/docs", "/ws"):
            for headers in ({}, {"Authorization": f"Bearer {TOKEN}"}):
                c = ViserTestClient(_ws(s, path), origin=EVIL, headers=headers)
                clients.append(c)
                assert c.connected.wait(20) and c.error is not None, (path, headers)
        # viser's own port listens on loopback only; a watcher (through the front door) gets no gizmo, no
        # control, and its crafted messages (the controls' names are public) do nothing.
        op = ViserTestClient(_ws(s), headers={"Authorization": f"Bearer {TOKEN}"}).wait_connected()
        clients.append(op)
        reset_uuid = op.gui_uuid("E-stop reset")
        owner = op.scene_owner("/goal")
        # A browser page (it sends an Origin) straight at viser's internal port is closed at once: any site's
        # page could otherwise read the mission there.
        b = ViserTestClient(f"ws://127.0.0.1:{v['internal_port']}/", origin=EVIL)
        clients.append(b)
        assert b.done.wait(20), "a browser at viser's internal port was kept"
        assert not [m for m in b.snapshot() if m.get("name") == "/barge"], "it was shown the mission"
        # Straight at the internal port without the front door's one-time ticket: refused at the handshake
        # (console/viewer/door.py), so only the front door's watchers remain.
        d = ViserTestClient(f"ws://127.0.0.1:{v['internal_port']}/")
        clients.append(d)
        assert d.connected.wait(20) and d.error is not None and "403" in repr(d.error), d.error
        for url, origin in ((_ws(s), None),):
            w = ViserTestClient(url, origin=origin).wait_connected()
            clients.append(w)
            w.wait_for("FrameMessage", lambda m: m.get("name") == "/barge")
            assert not w.find("TransformControlsMessage")
            w.send(message("GuiUpdateMessage", uuid=reset_uuid, updates={"value": True}))
            for o in ("", owner):
                w.send(message("TransformControlsDragStartMessage", name="/goal", owner=o))
                w.send(message("TransformControlsUpdateMessage", name="/goal", owner=o, wxyz=[1.0, 0, 0, 0],
                               position=[5.0, 3.0, 0.0]))
                w.send(message("TransformControlsDragEndMessage", name="/goal", owner=o))
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            assert _mission(s) == before
            time.sleep(0.1)
        ip = _non_loopback_ip()
        if ip is not None:  # not reachable beyond loopback (it is bound to 127.0.0.1); no other interface: none
            with pytest.raises((ConnectionRefusedError, TimeoutError)):
                socket.create_connection((ip, v["internal_port"]), timeout=2)
    finally:
        for c in clients:
            c.close()


@pytest.mark.process
def test_viewer_bearer_client_drags_the_goal_and_its_estop_works_in_replay(serve):
    from viserclient import ViserTestClient, message

    s = serve(viewer=True)
    s.wait_ready()
    # A finished recording to replay: the sim reset closes the first file and starts a second.
    wait_until(lambda: s.client.get("/api/state").json()["t"] > 1.0)
    assert s.client.post("/api/sim/reset").status_code == 200
    name = wait_until(lambda: next((r["name"] for r in s.client.get("/api/recordings").json()
                               if not r["recording_now"] and r["message_count"] > 0), None))
    op = ViserTestClient(_ws(s), headers={"Authorization": f"Bearer {TOKEN}"}).wait_connected()
    other = ViserTestClient(_ws(s), headers=station_headers(s.base, "wing")).wait_connected()
    try:
        owner = op.scene_owner("/goal")
        # The goal gizmo sits beside the goal (clear of the tugs): a drag moves the goal by what it moves.
        st0 = s.client.get("/api/state").json()
        here = st0["goal"] or st0["pose"]
        gx, gy = op.position_of("/goal")[:2]
        op.send(message("TransformControlsDragStartMessage", name="/goal", owner=owner))
        op.send(message("TransformControlsUpdateMessage", name="/goal", owner=owner, wxyz=[1.0, 0, 0, 0],
                        position=[2.0 + gx - here[0], -1.0 + gy - here[1], 0.0]))
        op.send(message("TransformControlsDragEndMessage", name="/goal", owner=owner))
        st = wait_until(lambda: (lambda d: d if d["goal"] else None)(s.client.get("/api/state").json()))
        assert abs(st["goal"][0] - 2.0) < 1e-6 and abs(st["goal"][1] + 1.0) < 1e-6
        assert s.client.get("/api/command").json()["station"] == "api"
        # Replay in this station's viewer only; the e-stop from the replaying client still latches.
        r = s.client.post(f"/api/replay/{name}")
        assert r.status_code == 200 and len(r.json()["clients"]) == 1, r.text
        op.wait_for("GuiFolderMessage", lambda m: m["props"].get("label") == "Replay")
        assert not other.find("GuiFolderMessage", lambda m: m["props"].get("label") == "Replay")
        op.send(message("GuiUpdateMessage", uuid=op.gui_uuid("E-STOP"), updates={"value": True}))
        wait_until(lambda: s.client.get("/api/state").json()["estop"], what="the e-stop from the replaying viewer")
    finally:
        op.close()
        other.close()


@pytest.mark.browser
def test_cross_origin_page_in_chromium_cannot_command(serve, chromium):
    """A hostile page on another origin, in the browser where the operator is signed in: its websocket to the
    viewer and its fetches riding the session cookie are refused, and the mission does not change."""
    s = serve(viewer=True)
    s.wait_ready()
    evil_html = f"""<!doctype html><script>
    window.results = {{}};
    const ws = new WebSocket("ws://127.0.0.1:{s.port}/viewer", ["viser-v1.1.1"]);
    ws.onopen = () => window.results.ws = "open";
    ws.onerror = () => window.results.ws = "error";
    ws.onclose = () => window.results.ws = window.results.ws || "closed";
    fetch("http://127.0.0.1:{s.port}/api/goal", {{method: "POST", credentials: "include",
      headers: {{"Content-Type": "text/plain"}}, body: JSON.stringify({{x: 9, y: 9}})}})
      .then(r => window.results.goal = r.status).catch(e => window.results.goal = "blocked");
    fetch("http://127.0.0.1:{s.port}/api/estop/reset", {{method: "POST", credentials: "include"}})
      .then(r => window.results.reset = r.status).catch(e => window.results.reset = "blocked");
    </script>"""

    evil = serverutil.page_server(0, evil_html)
    ctx = chromium.new_context()
    try:
        page = ctx.new_page()
        page.goto(s.base + "/")  # the operator signs in on the console: the session cookie is in this browser
        r = page.request.post(s.base + "/api/session", headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status == 200
        assert s.client.post("/api/estop").status_code == 200
        before = _mission(s)
        page.goto(f"http://localhost:{evil.server_address[1]}/")  # same site (ports differ): cookie is sent
        page.wait_for_function("() => window.results.ws && window.results.goal && window.results.reset",
                               timeout=20_000)
        res = page.evaluate("window.results")
        assert res["ws"] in ("error", "closed"), res
        assert res["goal"] in (401, 403, "blocked") and res["reset"] in (401, 403, "blocked"), res
        time.sleep(0.5)
        assert _mission(s) == before
    finally:
        ctx.close()
        evil.shutdown()


def _non_loopback_ip():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.connect(("10.255.255.255", 1))  # no packet is sent: this only picks the outgoing interface
        ip = s.getsockname()[0]
        return None if ip.startswith("127.") else ip
    except OSError:
        return None
    finally:
        s.close()


@pytest.mark.process
def test_allow_remote_viewer_needs_the_credential_beyond_loopback(serve):
    from viserclient import ViserTestClient

    ip = _non_loopback_ip()
    assert ip is not None, "this test needs a non-loopback interface"
    s = serve("--host", "0.0.0.0", "--allow-remote", viewer=True)
    s.wait_ready()
    remote = f"http://{ip}:{s.port}"
    assert httpx.get(remote + "/api/state").status_code == 401  # reads need the credential beyond loopback
    assert httpx.get(remote + "/api/state", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200
    ws = remote.replace("http://", "ws://") + "/viewer"
    anon = ViserTestClient(ws)
    try:
        assert anon.connected.wait(20) and anon.error is not None, "an anonymous remote viewer was let in"
    finally:
        anon.close()
    op = ViserTestClient(ws, headers={"Authorization": f"Bearer {TOKEN}"}).wait_connected()
    try:
        op.wait_for("TransformControlsMessage", lambda m: m.get("name") == "/goal")
    finally:
        op.close()
    v = httpx.get(remote + "/api/viewer", headers={"Authorization": f"Bearer {TOKEN}"}).json()
    with pytest.raises((ConnectionRefusedError, TimeoutError)):  # viser itself is on 127.0.0.1 only
        socket.create_connection((ip, v["internal_port"]), timeout=2)
