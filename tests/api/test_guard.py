"""The connection limits of console.guard on a real uvicorn: a slow-headers client is cut at the header deadline,
while a websocket that outlives that deadline (the viewer) is not; the front door's counters."""

from __future__ import annotations

import socket
import time

import pytest
from serverutil import TOKEN, wait_until
from viserclient import ViserTestClient

from console.door.guard import GuardedH11Protocol
from console.server import ApiThread, build, close_services
from engine import load_scenario

pytestmark = pytest.mark.process


def test_slow_headers_are_cut_but_websockets_live_on(tmp_path, monkeypatch):
    monkeypatch.setattr(GuardedH11Protocol, "header_timeout_s", 1.0)
    svc = build(load_scenario("paper-sim"), rate_hz=50, host="127.0.0.1", viewer_port=0, recordings_dir=tmp_path,
                record=False, viewer=True, token=TOKEN)
    api = ApiThread(svc.app)
    c = None
    try:
        c = ViserTestClient(api.base.replace("http://", "ws://") + "/viewer",
                            headers={"Authorization": f"Bearer {TOKEN}"}).wait_connected()
        # Slowloris: a request head that never ends, a byte at a time.
        s = socket.create_connection(("127.0.0.1", api.port))
        s.settimeout(10)
        s.sendall(b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        t0 = time.monotonic()
        closed = False
        while time.monotonic() - t0 < 8:
            try:
                s.sendall(b"X")
                if s.recv(1, socket.MSG_DONTWAIT) == b"":
                    closed = True
                    break
            except BlockingIOError:
                pass
            except OSError:
                closed = True
                break
            time.sleep(0.2)
        s.close()
        assert closed, "a client that never finished its headers was kept"
        # The websocket opened before, now well past the header deadline, is alive and still receives frames.
        n = len(c.snapshot())
        wait_until(lambda: len(c.snapshot()) > n, timeout=10)
        assert not c.done.is_set() and c.error is None
    finally:
        if c is not None:
            c.close()
        api.stop()
        close_services(svc)
