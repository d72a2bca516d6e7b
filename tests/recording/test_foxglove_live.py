"""Foxglove live: a Foxglove WebSocket client (the protocol's own advertise/subscribe messages over `websockets`)
receives the recording's topics at the loop's rate, decoded with the recording's schemas; read-only."""

from __future__ import annotations

import asyncio
import itertools
import json
import time

import jsonschema_rs
import pytest
from foxgloveclient import FoxgloveClient
from serverutil import run_async, running_console

from console.recording import CONFIG_SCHEMA, CONTROL_SCHEMA, FRAME_TRANSFORM_SCHEMA, LOG_SCHEMA, SCENE_UPDATE_SCHEMA
from console.recording.foxglove_live import FoxgloveError, FoxgloveLive
from console.recording.schema import ENVIRONMENT_SCHEMA, ROUTE_SCHEMA

pytestmark = pytest.mark.process

SCHEMAS = {"/control": CONTROL_SCHEMA, "/tf": FRAME_TRANSFORM_SCHEMA, "/events": LOG_SCHEMA,
           "/scene": SCENE_UPDATE_SCHEMA, "/config": CONFIG_SCHEMA, "/environment": ENVIRONMENT_SCHEMA,
           "/route": ROUTE_SCHEMA, "/route_lines": SCENE_UPDATE_SCHEMA}
TOPICS = list(SCHEMAS)


async def _collect(url, seconds, on_subscribed=None):
    c = await FoxgloveClient.connect(url)
    await c.wait_topics(TOPICS)
    await c.subscribe(*TOPICS)
    if on_subscribed is not None:
        on_subscribed()
    got: dict[str, list] = {t: [] for t in TOPICS}
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    async for topic, ns, data, ch in c.messages(2.0):
        got[topic].append((ns, data, ch))
        if loop.time() - t0 >= seconds:
            break
    await c.close()
    return c, got, loop.time() - t0


def test_a_foxglove_client_gets_the_recording_topics_at_the_loop_rate(tmp_path):
    rate = 50.0
    with running_console(tmp_path, rate_hz=rate) as (svc, client, _base):
        live = FoxgloveLive(svc.loop, port=0).attach(svc.loop).start()
        try:
            posted = []
            c, got, elapsed = run_async(_collect(
                live.url, 3.0, lambda: posted.append(client.post("/api/goal", json={"x": 2, "y": 1, "psi_deg": 10}))))
            stats = live.stats()
        finally:
            live.stop()
    assert posted[0].status_code == 200
    assert c.server_info["capabilities"] == []                    # read-only: no publish, services, parameters
    for ch in c.channels.values():                                 # the recording's schemas and encodings
        schema = SCHEMAS[ch["topic"]]
        assert ch["encoding"] == "json" and ch["schemaEncoding"] == "jsonschema"
        assert ch["schemaName"] == schema["title"] and json.loads(ch["schema"]) == schema
    n_ctl, n_tf = len(got["/control"]), len(got["/tf"])
    assert n_ctl >= 0.8 * rate * elapsed and n_tf >= 0.8 * rate * elapsed, (n_ctl, n_tf, elapsed, stats)
    assert abs(n_ctl - n_tf) <= 2
    n_env = len(got["/environment"])                               # the environment estimate at 10 Hz
    assert 0.8 * 10 * elapsed <= n_env <= 1.2 * 10 * elapsed + 2, (n_env, elapsed)
    for topic, msgs in got.items():
        v = jsonschema_rs.validator_for(SCHEMAS[topic])
        for _ns, data, _ in msgs:
            assert v.is_valid(json.loads(data)), (topic, data[:200])
    ctl = [json.loads(d) for _, d, _ in got["/control"]]
    ts = [m["t"] for m in ctl]
    assert ts == sorted(ts) and all(abs(ns - round(m["t"] * 1e9)) <= 1 for (ns, _, _), m in zip(got["/control"], ctl))
    gaps = [b - a for a, b in itertools.pairwise(ts)]
    assert max(gaps) <= 3.5 / rate                                 # every tick (a few dropped at most)
    assert ctl[-1]["goal"] == pytest.approx([2, 1, 0.17453292519943295]) and "estop" in ctl[-1]
    tf = json.loads(got["/tf"][-1][1])
    assert tf["parent_frame_id"] == "world" and tf["child_frame_id"] == "barge"
    assert tf["translation"]["x"] == pytest.approx(ctl[-1]["pose"][0], abs=0.05)
    # /config and /scene on connect; the goal as an event
    assert len(got["/config"]) >= 1 and json.loads(got["/config"][0][1])["name"] == "paper-sim"
    scene = json.loads(got["/scene"][0][1])
    assert {e["id"] for e in scene["entities"]} == {"hull", "tugs"}
    evs = [json.loads(d) for _, d, _ in got["/events"]]
    assert any(e["name"] == "goal" and "(2.00 m, 1.00 m, HDG 080.0)" in e["message"] for e in evs)
    # The goal is a one-leg route: its state on /route, its track line on /route_lines (Foxglove's 3D panel).
    assert json.loads(got["/route"][0][1])["name"] == "goal"
    lines = json.loads(got["/route_lines"][0][1])
    (ent,) = lines["entities"]
    assert ent["id"] == "route" and ent["frame_id"] == "world"
    assert [(p["x"], p["y"]) for p in ent["lines"][0]["points"]][-1] == (2.0, 1.0)


def test_layout_change_and_reset_reach_live_clients(tmp_path):
    with running_console(tmp_path, rate_hz=50.0) as (svc, client, _base):
        live = FoxgloveLive(svc.loop, port=0).attach(svc.loop).start()
        try:
            def act():
                assert client.put("/api/tugs/1", json={"u_max": 40.0}).status_code == 200
                time.sleep(0.3)
                assert client.post("/api/sim/reset").status_code == 200
            _c, got, _ = run_async(_collect(live.url, 2.0, act))
        finally:
            live.stop()
    layouts = [json.loads(json.loads(d)["entities"][1]["metadata"][0]["value"]) for _, d, _ in got["/scene"]]
    assert any(any(t["u_max"] == 40.0 for t in lay) for lay in layouts)
    ts = [json.loads(d)["t"] for _, d, _ in got["/control"]]
    assert any(b < a for a, b in itertools.pairwise(ts))                   # the reset's new timeline goes out too
    assert len(got["/config"]) >= 2                                # config again after the reset


def test_beyond_loopback_needs_allow_remote():
    with pytest.raises(FoxgloveError, match="beyond loopback"):
        FoxgloveLive(None, port=0, host="0.0.0.0")


def test_busy_port_is_one_clear_error(tmp_path):
    a = FoxgloveLive(None, port=0).start()
    try:
        with pytest.raises(FoxgloveError, match="not available"):
            FoxgloveLive(None, port=a.port).start()
    finally:
        a.stop()


def test_the_sink_never_blocks_and_drops_oldest():
    live = FoxgloveLive(None, port=0, ticks_max=8)                # not started: nobody drains
    t0 = time.perf_counter()
    for k in range(10_000):
        live.sink.control(k * 0.01, [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [1.0] * 6, [0, 0, 0])
    per_call = (time.perf_counter() - t0) / 10_000
    assert len(live.sink._ticks) == 8 and live.stats()["dropped"] == 10_000 - 8
    assert live.sink._ticks[-1][0] == pytest.approx(99.99)         # the newest kept
    assert per_call < 50e-6


def test_serve_foxglove_publishes_live_from_the_real_process(serve):
    """`tugswarm serve --foxglove PORT`: the loop's tap feeds the live topics; also with --no-record."""
    from console.server import free_port

    port = free_port()
    s = serve("--foxglove", str(port), "--no-record")
    s.wait_ready()
    assert f"ws://127.0.0.1:{port}" in s.stdout()
    c, got, elapsed = run_async(_collect(f"ws://127.0.0.1:{port}", 2.0))
    assert c.server_info["capabilities"] == []
    assert len(got["/control"]) >= 0.5 * 100 * elapsed, (len(got["/control"]), elapsed)  # serve runs at 100 Hz
    assert len(got["/config"]) >= 1 and len(got["/scene"]) >= 1
    assert json.loads(got["/tf"][-1][1])["child_frame_id"] == "barge"
