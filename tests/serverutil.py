"""A real console (control loop + uvicorn REST server, optional Viser scene) on free loopback ports, in-process."""

from __future__ import annotations

import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import httpx
import uvicorn

from console.server import build
from engine import load_scenario

TOKEN = "test-token-0123456789"


def free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@contextmanager
def running_console(tmp_path: Path, *, scenario="paper-sim", rate_hz=50.0, viewer=False, record=True,
                    host="127.0.0.1"):
    """Yields (services, client, base_url). The client carries the bearer token."""
    sc = load_scenario(scenario)
    svc = build(sc, rate_hz=rate_hz, host=host, viewer_port=0, recordings_dir=tmp_path / "recordings",
                record=record, viewer=viewer, token=TOKEN)
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(svc.app, host=host, port=port, log_level="warning",
                                           timeout_graceful_shutdown=1))
    th = threading.Thread(target=server.run, daemon=True)
    th.start()
    t0 = time.time()
    while not server.started:
        if time.time() - t0 > 10:
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    base = f"http://{host}:{port}"
    client = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10)
    try:
        yield svc, client, base
    finally:
        client.close()
        server.should_exit = True
        th.join(5)
        if svc.scene is not None:
            svc.scene.stop()
        svc.loop.stop()
        if svc.recorder is not None:
            svc.recorder.close()


def wait_until(pred, timeout=10.0, interval=0.02):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(interval)
    raise AssertionError(f"condition not met within {timeout} s")
