"""No unguarded door (issue 18, item 6): viser's internal port admits only what the front door relays (a one-time
`door=` ticket per relayed connection, console/viewer/door.py), every connection count is capped, and a real
`tugswarm serve` keeps its fds and RSS after 1,000 attempts at the internal port."""

import socket
import time

import pytest
import websockets
from serverutil import TOKEN, wait_until
from viserclient import ViserTestClient
from websockets.sync.client import connect as wsconnect

from console.door.relay import VISER_SUBPROTOCOL
from console.loop.control import ControlLoop
from console.viewer.scene import LiveScene
from engine import load_scenario

pytestmark = pytest.mark.process


def _refused(url: str) -> int:
    with pytest.raises(websockets.InvalidStatus) as ei:
        wsconnect(url, subprotocols=[VISER_SUBPROTOCOL], open_timeout=10).close()
    return ei.value.response.status_code


def _rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(ln.split()[1]) for ln in f if ln.startswith("VmRSS:"))


def _fds(pid: int) -> int:
    import os
    return len(os.listdir(f"/proc/{pid}/fd"))


def test_direct_connections_to_the_internal_port_are_refused_and_cost_nothing(serve):
    srv = serve(viewer=True)
    srv.wait_ready()
    c = srv.client
    port = c.get("/api/viewer").json()["internal_port"]
    internal = f"ws://127.0.0.1:{port}/"
    # The front door works: a signed-in client through /viewer gets the scene.
    op = ViserTestClient(srv.base.replace("http://", "ws://") + "/viewer",
                         headers={"Authorization": f"Bearer {TOKEN}"}).wait_connected()
    try:
        op.wait_for("FrameMessage", lambda m: m.get("name") == "/barge")
    finally:
        op.close()
    # 150 anonymous websockets straight at the internal port: every one refused at the handshake.
    codes = [_refused(internal) for _ in range(150)]
    assert codes == [403] * 150
    assert _refused(internal + "?door=guessed") == 403 and _refused(internal + "?ticket=guessed") == 403
    # RSS and fds after 1,000 more attempts: back within 10 MB and a few descriptors of where they were.
    pid = srv.proc.pid
    rss0, fd0 = _rss_kb(pid), _fds(pid)
    for _ in range(1000):
        try:
            wsconnect(internal, subprotocols=[VISER_SUBPROTOCOL], open_timeout=10).close()
        except websockets.InvalidStatus:
            pass
    wait_until(lambda: _fds(pid) <= fd0 + 4, 10, what="descriptors back")
    rss1 = _rss_kb(pid)
    print(f"serve RSS {rss0 / 1024:.1f} MB -> {rss1 / 1024:.1f} MB after 1,000 refused connects; fds {fd0} -> "
          f"{_fds(pid)}")
    assert rss1 - rss0 < 10 * 1024
    assert c.get("/api/state").status_code == 200


@pytest.fixture
def scene():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50).start()
    sc = LiveScene(loop, host="127.0.0.1", port=0).start()
    try:
        yield sc
    finally:
        sc.stop()
        loop.stop()


def test_door_tickets_are_single_use_and_the_connection_count_is_capped(scene):
    door = scene.door
    url = f"ws://127.0.0.1:{scene.port}/"
    t = door.issue()
    c = ViserTestClient(url + f"?door={t}").wait_connected()       # what the front door does
    try:
        c.wait_for("FrameMessage", lambda m: m.get("name") == "/barge")
        assert _refused(url + f"?door={t}") == 403                   # spent
    finally:
        c.close()
    # Idle TCP connections (no handshake) count: beyond the cap a handshake gets 503, and websockets cuts the
    # idle ones after the door's open timeout (2 s), after which the port answers again.
    idle = []
    try:
        for _ in range(door.max_connections + 5):
            s = socket.create_connection(("127.0.0.1", scene.port), timeout=5)
            idle.append(s)
        wait_until(lambda: door.connections() >= door.max_connections, 5, what="idle connections counted")
        assert _refused(url + f"?door={door.issue()}") == 503
        assert door.stats()["refused"]["full"] >= 1
        t0 = time.monotonic()
        wait_until(lambda: door.connections() == 0, 10, what="idle connections cut")
        assert time.monotonic() - t0 < 6
    finally:
        for s in idle:
            s.close()
    c = ViserTestClient(url + f"?door={door.issue()}").wait_connected()
    c.close()
    assert door.stats()["admitted"] >= 2
