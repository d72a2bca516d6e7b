"""A real console (control loop + uvicorn REST server, optional Viser scene) on free loopback ports, in-process."""

from __future__ import annotations

import time
from contextlib import contextmanager
from pathlib import Path

import httpx

from console.server import ApiThread, build
from engine import load_scenario

TOKEN = "test-token-0123456789"


@contextmanager
def running_console(tmp_path: Path, *, scenario="paper-sim", rate_hz=50.0, viewer=False, record=True,
                    host="127.0.0.1"):
    """Yields (services, client, base_url). The client carries the bearer token."""
    sc = load_scenario(scenario)
    svc = build(sc, rate_hz=rate_hz, host=host, viewer_port=0, recordings_dir=tmp_path / "recordings",
                record=record, viewer=viewer, token=TOKEN)
    api = client = None
    try:
        api = ApiThread(svc.app, host)
        client = httpx.Client(base_url=api.base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10)
        yield svc, client, api.base
    finally:
        if client is not None:
            client.close()
        if api is not None:
            api.stop()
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
