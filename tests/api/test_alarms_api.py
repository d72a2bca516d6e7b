"""The alarm and chart routes (issue 13) against a real console over HTTP: GET /api/alarms, POST /api/alarms/ack
(credential needed, command authority not), POST /api/estimates/reset (credential and command authority, e-stop
latch), GET /api/history (the span asked for), and the alarm fields of /api/state beside the old text list."""

import itertools

import httpx
import pytest
from serverutil import TOKEN, running_console, wait_until
from stationutil import station_headers

from console.loop.clock import WallClock
from engine import load_scenario

pytestmark = pytest.mark.process


@pytest.fixture
def console(tmp_path):
    with running_console(tmp_path, rate_hz=50, record=False) as (svc, c, base):
        yield svc, c, base


def _alarm(c, key):
    return next((a for a in c.get("/api/alarms").json()["active"] if a["key"] == key), None)


def test_ack_needs_the_credential_and_is_recorded_with_the_station(console):
    _svc, c, base = console
    anon = httpx.Client(base_url=base, timeout=10)
    try:
        assert anon.get("/api/alarms").status_code == 200                 # reads on loopback: allowed
        r = anon.post("/api/alarms/ack", json={"all": True})
        assert r.status_code == 401 and r.json()["error"]
        assert anon.post("/api/estimates/reset").status_code == 401
    finally:
        anon.close()
    assert c.post("/api/estop").status_code == 200
    a = wait_until(lambda: _alarm(c, "estop"), timeout=5)
    assert (a["severity"], a["source"], a["state"], a["active"], a["acked"]) == \
        ("alarm", "e-stop", "active_unacked", True, False)
    assert a["raised_wall"] > 1.7e9 and a["raised_t"] >= 0
    s = c.get("/api/state").json()
    assert "E-STOP latched" in s["alarms"]                                  # the text list as before
    assert [x["id"] for x in s["alarm_list"]] == [a["id"]] and s["alarms_unacked"] == 1
    # Bad bodies name what is wrong.
    r = c.post("/api/alarms/ack", json={})
    assert r.status_code == 422 and "ids" in r.json()["error"]
    r = c.post("/api/alarms/ack", json={"ids": ["x"]})
    assert r.status_code == 422 and "ids" in r.json()["error"]
    assert c.post("/api/alarms/ack", json={"ids": [a["id"] + 100]}).status_code == 404
    # Another station, not in command (the e-stop takes no command; api takes it now), acknowledges it.
    c.post("/api/command/take")
    other = station_headers(base, "deck")
    r = c.post("/api/alarms/ack", json={"ids": [a["id"]]}, headers=other)
    assert r.status_code == 200, r.text
    assert r.json() == {"acknowledged": [a["id"]], "already": [], "station": "deck"}
    a2 = _alarm(c, "estop")
    assert (a2["state"], a2["acked_by"]) == ("active_acked", "deck") and a2["acked_wall"] >= a["raised_wall"]
    assert c.get("/api/command").json()["station"] == "api"                 # acknowledging moved no command
    # Cleared and acknowledged: out of the active list, in the history.
    assert c.post("/api/estop/reset").status_code == 200
    wait_until(lambda: _alarm(c, "estop") is None, timeout=5)
    h = next(x for x in c.get("/api/alarms").json()["history"] if x["id"] == a["id"])
    assert h["state"] == "cleared" and h["cleared_t"] >= h["raised_t"]
    ev = [e["message"] for e in c.get("/api/state").json()["events"] if e["kind"] == "alarm_ack"]
    assert any(m.startswith(f"alarm {a['id']} acknowledged by deck") for m in ev), ev


def test_reset_estimates_authority_and_latch(console):
    _svc, c, base = console
    sc = load_scenario("paper-sim")
    assert c.post("/api/command/take").status_code == 200
    deck = station_headers(base, "deck")
    r = c.post("/api/estimates/reset", headers=deck)
    assert r.status_code == 409 and "in command" in r.json()["error"]
    c.post("/api/estop", headers=deck)
    r = c.post("/api/estimates/reset")
    assert r.status_code == 409 and r.json()["error"] == "e-stop latched: reset first"
    c.post("/api/estop/reset")
    r = c.post("/api/estimates/reset")
    assert r.status_code == 200 and r.json()["drag_estimate"] == list(sc.controller.drag_initial)


def test_history_returns_the_span_asked_for(tmp_path):
    # 10x real time: the history's 7 s of mission in under one (it samples mission time, not wall time).
    with running_console(tmp_path, rate_hz=50, record=False, clock=WallClock(speed=10)) as (_svc, c, _base):
        _history_returns_the_span_asked_for(c)


def _history_returns_the_span_asked_for(c):
    c.post("/api/goal", json={"x": 2.0, "y": 0.0})
    wait_until(lambda: c.get("/api/state").json()["t"] > 7.0, timeout=30)
    h = c.get("/api/history", params={"seconds": 5}).json()
    t = h["t"]
    assert h["seconds"] == 5 and h["rate_hz"] == 5
    assert 5.0 - 0.2 - 1e-9 <= t[-1] - t[0] <= 5.0 + 1e-9, (t[0], t[-1])
    assert all(0.18 <= b - a <= 0.22 for a, b in itertools.pairwise(t))             # 5 Hz of mission time
    n = len(t)
    assert all(len(h[k]) == n for k in ("wall_time", "wrench_command", "wrench_allocated", "drag_estimate",
                                         "tug_ids", "thrust", "thrust_feedback", "pose"))
    assert h["tug_ids"][-1] == [1, 2, 3, 4, 5, 6] and len(h["thrust"][-1]) == 6
    # The barge moving toward (2, 0): x grows along the span, and the last sample is near the state's pose.
    xs = [p[0] for p in h["pose"]]
    assert xs[-1] > xs[0] and all(len(p) == 3 for p in h["pose"])
    now = c.get("/api/state").json()
    assert abs(now["pose"][0] - xs[-1]) < 0.5 and now["t"] >= t[-1]
    assert all(len(v) == 3 for v in h["wrench_command"])
    full = c.get("/api/history").json()                                      # the default: all of 10 minutes
    assert full["seconds"] == 600 and full["t"][0] <= 0.2 and len(full["t"]) >= n
    for bad in ("0", "601", "nan", "x"):
        r = c.get("/api/history", params={"seconds": bad})
        assert r.status_code == 422 and r.json()["error"].startswith("query.seconds"), (bad, r.text)
    r = c.get("/api/history", params={"second": 5})                        # misspelt: named, not ignored
    assert r.status_code == 422 and "'second'" in r.json()["error"]


def test_the_python_client_speaks_the_alarm_routes(console):
    from console.client import Console, ConsoleError

    _svc, _c, base = console
    with Console(base, token=TOKEN, station="script") as cl:
        cl.estop()
        a = wait_until(lambda: cl.alarms().active, timeout=5)[0]
        assert a.key == "estop" and a.state == "active_unacked"
        r = cl.ack_alarms([a.id])
        assert r.acknowledged == [a.id] and r.station == "script"
        assert cl.ack_alarms().acknowledged == []                   # all: nothing left to acknowledge
        with pytest.raises(ConsoleError) as e:
            cl.reset_estimates()                                    # latched
        assert e.value.status == 409
        cl.estop(reset=True)
        assert len(cl.reset_estimates().drag_estimate) == 3
        h = cl.history(2.0)
        assert h.t and h.t[-1] - h.t[0] <= 2.0 + 1e-9


def test_history_body_with_a_layout_change_and_a_non_finite_number():
    """The history's encoder: ragged thrust columns (a tug added within the span) and NaN as null."""
    import json
    import math

    from console.api.routes.alarms import history_json as _history_json
    from console.loop.history import Sample

    s1 = Sample(0.0, 1.7e9, (1.23456, 0, 0), (1, 0, 0), (4, 10, 1), (1, 2), (0.5, 0.25), None)
    s2 = Sample(0.2, 1.7e9 + 0.2, (math.nan, 0, 0), (1, 0, 0), (4, 10, 1), (1, 2, 3), (0.5, 0.25, 1.0001),
                (0.5, 0.25, 1.0), (1.234567, -2.0, 0.123456))
    d = json.loads(_history_json([s1, s2], 600, 5.0))
    assert d["pose"] == [None, [1.2346, -2.0, 0.1235]]        # a sample made without one: null
    assert d["wrench_command"] == [[1.235, 0, 0], [None, 0, 0]]
    assert d["thrust"] == [[0.5, 0.25], [0.5, 0.25, 1.0]] and d["tug_ids"] == [[1, 2], [1, 2, 3]]
    assert d["thrust_feedback"] == [None, [0.5, 0.25, 1.0]]
