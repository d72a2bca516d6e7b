"""A loop that stops or stalls is visible: GET /api/state answers 503 with the reason and the snapshot's age, the
SSE stream keeps talking (watchdog.ok false), commands are refused with the reason. Real uvicorn, in-process (the
loop is stalled from inside: a plant whose read blocks)."""

from __future__ import annotations

import json
import threading

import httpx
import pytest
from serverutil import TOKEN, wait_until

from console.loop.plant import SimPlant
from console.server import ApiThread, build, close_services
from engine import load_scenario

pytestmark = pytest.mark.process


class _Gate:
    """Wraps the loop's plant: read() blocks while the gate is closed (a hung driver, a stuck tracker)."""

    def __init__(self, plant):
        self.plant = plant
        self.open = threading.Event()
        self.open.set()

    def __getattr__(self, name):
        return getattr(self.plant, name)

    def read(self):
        self.open.wait(30)
        return self.plant.read()


def test_stalled_loop_is_visible_and_recovers(tmp_path):
    svc = build(load_scenario("paper-sim"), rate_hz=50, host="127.0.0.1", viewer_port=0,
                recordings_dir=tmp_path / "rec", record=False, viewer=False, token=TOKEN)
    assert isinstance(svc.loop.plant, SimPlant)
    gate = _Gate(svc.loop.plant)
    svc.loop.plant = gate
    api = ApiThread(svc.app)
    c = httpx.Client(base_url=api.base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10)
    try:
        r = c.get("/api/state")
        assert r.status_code == 200 and r.json()["watchdog"]["ok"] is True
        gate.open.clear()
        r = wait_until(lambda: (lambda r: r if r.status_code == 503 else None)(c.get("/api/state")), timeout=10)
        body = r.json()
        assert body["stalled"] is True and "stalled" in body["error"], body
        assert body["age_s"] >= 0.5 and body["state"]["watchdog"]["ok"] is False
        # Commands say why they cannot be done; nothing is queued for later.
        r = c.post("/api/goal", json={"x": 1.0, "y": 1.0})
        assert r.status_code == 503 and "stalled" in r.json()["error"], r.text
        # The stream does not go silent: it repeats the last state, marked stale.
        with c.stream("GET", "/api/stream?hz=10") as s:
            for line in s.iter_lines():
                if line.startswith("data: "):
                    d = json.loads(line[6:])
                    if d["watchdog"]["ok"] is False:
                        assert d["watchdog"]["age_s"] > 0.5 and "stalled" in d["watchdog"]["reason"]
                        break
        gate.open.set()
        wait_until(lambda: c.get("/api/state").status_code == 200, timeout=10)
        assert c.post("/api/goal", json={"x": 1.0, "y": 0.5}).status_code == 200
    finally:
        gate.open.set()
        c.close()
        api.stop()
        close_services(svc)


def test_dead_loop_thread_is_reported(tmp_path):
    svc = build(load_scenario("paper-sim"), rate_hz=50, host="127.0.0.1", viewer_port=0,
                recordings_dir=tmp_path / "rec", record=False, viewer=False, token=TOKEN)
    api = ApiThread(svc.app)
    try:
        svc.loop.stop()
        r = wait_until(lambda: (lambda r: r if r.status_code == 503 else None)(httpx.get(api.base + "/api/state")))
        assert "not running" in r.json()["error"], r.text
    finally:
        api.stop()
        close_services(svc)
