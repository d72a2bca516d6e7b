"""The loop's alarm conditions (issue 13 item 1), stepped by hand: saturation per tug with hysteresis, estimates
held at a bound and the reset-estimates command, on station (a mode) and off station, acknowledgement by any
station, every change on /events in the recording, and the charts' history ring."""

import math

import numpy as np
import pytest
from loopstep import _do, _refused

from console.loop.alarms import parse_alarm_event
from console.loop.commands import AckAlarms, EStop, EStopReset, ResetEstimates, SetGoal, SetTug, TakeCommand
from console.loop.control import SAT_ON_S, STATION_POSITION_M, ControlLoop
from console.loop.history import HISTORY_HZ
from console.recording import Recorder, Recording
from engine import load_scenario

pytestmark = pytest.mark.unit

RATE = 50.0


def _run(loop, seconds):
    for _ in range(int(round(seconds * RATE))):
        loop.step()
    return loop.snapshot


def _weak_tugs_mid_tow(loop):
    """A 10 m tow planned with 50 N tugs, whose limits drop to 4 N after 3 s: tugs saturate and the drag
    estimate Xu winds up to its bound (the controller blames the missing thrust on drag)."""
    _do(loop, SetGoal(x=10.0, y=0.0, psi=0.0, station="api-a", source="api-a"))
    _run(loop, 3.0)
    for t in loop.snapshot.tugs:
        _do(loop, SetTug(id=t.id, u_max=4.0, force=True, station="api-a", source="api-a"))


def _alarm(s, key):
    return next((a for a in s.alarm_list if a["key"] == key), None)


def test_saturation_estimates_station_with_their_alarms_and_events(tmp_path):
    sc = load_scenario("paper-sim")
    rec = Recorder(tmp_path / "run.mcap", sc.to_dict())
    loop = ControlLoop(sc, rate_hz=RATE, recorder=rec)
    _weak_tugs_mid_tow(loop)
    s = _run(loop, 12.0)
    # Saturation: per tug, an event when it starts and stops, a warning alarm while it lasts.
    sat = [e for e in s.events if e["kind"] == "saturation"]
    assert sat and sat[0]["message"].endswith("saturated at 4 N") and sat[0]["level"] == 3
    # Per tug, starts and stops alternate (a start first), and the hysteresis keeps them few.
    per_tug: dict = {}
    for e in sat:
        per_tug.setdefault(e["message"].split(" (")[0], []).append("stop" if "out of" in e["message"] else "start")
    for tug, kinds in per_tug.items():
        assert kinds == (["start", "stop"] * len(kinds))[:len(kinds)] and len(kinds) <= 4, (tug, kinds)
    first = sat[0]["message"].split(" ")[1]                  # "tug 4 (tug-4) saturated at 4 N" -> "4"
    raised = [parse_alarm_event(e["message"]) for e in s.events if e["kind"] == "alarm"]
    sat_alarm = next(a for a in raised if a and a["source"].startswith(f"tug {first} "))
    assert sat_alarm["severity"] == "warning" and sat_alarm["text"] == "thrust saturated at 4 N"
    # The estimate Xu held at its upper bound: a warning alarm, also in the text list of /api/state.
    est = _alarm(s, "estimate:Xu")
    assert est is not None and est["severity"] == "warning" and est["state"] == "active_unacked"
    assert math.isclose(s.drag_estimate[0], sc.controller.drag_max[0])
    assert any(a.startswith("drag estimate Xu held at its upper bound 10 N s/m") for a in s.alarms)
    # Reset estimates: the station in command only, refused while the e-stop is latched.
    assert _refused(loop, ResetEstimates(station="api-b", source="api-b")).status == 409
    _do(loop, EStop(station="api-b", source="api-b"))
    assert _refused(loop, ResetEstimates(station="api-a", source="api-a")).reason == "e-stop latched: reset first"
    _do(loop, EStopReset(station="api-a", source="api-a"))
    r = _do(loop, ResetEstimates(station="api-a", source="api-a"))
    assert r["drag_estimate"] == list(sc.controller.drag_initial)
    assert np.allclose(loop.snapshot.drag_estimate, sc.controller.drag_initial, atol=0.05)   # one tick of adapting since
    assert _alarm(loop.snapshot, "estimate:Xu")["state"] == "cleared_unacked"     # cleared, not yet acknowledged
    # Acknowledge all from a station that is not in command: allowed, recorded with that station.
    res = _do(loop, AckAlarms(ids=None, station="api-b", source="api-b"))
    assert res["station"] == "api-b" and res["acknowledged"]
    s = loop.snapshot
    assert s.alarms_unacked == 0 and loop.snapshot.command["station"] == "api-a"   # command did not move
    assert all(a["state"] in ("active_acked",) or a["severity"] == "info" for a in s.alarm_list), s.alarm_list
    assert _alarm(s, "estimate:Xu") is None                                        # cleared + acked: history
    hist = {a.key: a for a in loop.alarm_book.history()}
    assert hist["estimate:Xu"].state == "cleared" and hist["estimate:Xu"].acked_by == "api-b"
    # An unknown id: 404 naming it, nothing acknowledged.
    e = _refused(loop, AckAlarms(ids=(999,), station="api-b", source="api-b"))
    assert e.status == 404 and "999" in e.reason
    rec.close()
    # The recording holds every raise, clear and acknowledgement, with the station.
    evs = Recording.open(tmp_path / "run.mcap").events()
    parsed = [(p["id"], p["action"], p["by"]) for e in evs if (p := parse_alarm_event(e["message"]))]
    est_id = hist["estimate:Xu"].id
    assert [(i, a) for i, a, _ in parsed if i == est_id] == [(est_id, "raised"), (est_id, "cleared"),
                                                             (est_id, "acknowledged")]
    assert (est_id, "acknowledged", "api-b") in parsed
    assert {e["kind"] for e in evs} >= {"alarm", "alarm_ack", "saturation", "estimate"}


def test_on_station_is_a_mode_and_off_station_a_warning():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=RATE)
    plan = _do(loop, SetGoal(x=2.0, y=1.0, psi=math.radians(15)))
    assert loop.snapshot.mode == "track"
    s = _run(loop, plan["duration_s"] - 0.5)
    assert s.mode == "track"                                  # the reference is not at the goal yet
    s = _run(loop, 3.0)
    assert s.mode == "on_station"
    # Independently: within the tolerance of the goal and at rest.
    assert math.hypot(s.pose[0] - 2.0, s.pose[1] - 1.0) <= STATION_POSITION_M
    assert math.hypot(*s.velocity[:2]) <= 0.05
    ev = [e for e in s.events if e["kind"] == "station"]
    assert len(ev) == 1 and ev[0]["message"].startswith("on station at (2.00 m, 1.00 m, HDG 075.0)")
    info = _alarm(s, "station")
    assert info["severity"] == "info" and s.alarms_unacked == 0 and not any("station" in a for a in s.alarms)
    # Pushed 1 m off (the plant moved under it): off station, back to track with a warning until it returns.
    x, y, psi, *vel = loop.plant.state
    loop.plant.state = (x + 1.0, y, psi, *vel)
    s = _run(loop, 0.1)
    assert s.mode == "track" and _alarm(s, "excursion")["severity"] == "warning"
    assert _alarm(s, "station") is None                       # info needs no acknowledgement: in the history
    s = _run(loop, 25.0)
    assert s.mode == "on_station" and _alarm(s, "excursion")["state"] == "cleared_unacked"
    # A new goal: tracking again, the info alarm cleared into the history.
    _do(loop, SetGoal(x=0.0, y=0.0, psi=0.0))
    assert loop.snapshot.mode == "track" and _alarm(loop.snapshot, "station") is None


def test_saturation_chatter_at_the_limit_is_one_alarm():
    """A thrust that flickers between u_max and just below it every tick: one start, no stop, one alarm."""
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=RATE)
    n = len(loop.snapshot.tugs)
    for k in range(int(3 * RATE)):
        loop.t = k / RATE
        u = np.zeros(n)
        u[1] = 50.0 if k % 2 == 0 else 49.0             # 2 % under the limit: inside the 5 % hysteresis band
        loop._watch(None, u, None)
        loop.alarm_book.update(loop.publisher.conditions(True, loop.snapshot.tugs)[1], loop.t, 0.0)
    evs = [e for e in loop._events if e["kind"] == "saturation"]
    assert [e["message"] for e in evs] == ["tug 2 (tug-2) saturated at 50 N"]
    assert evs[0]["t"] >= SAT_ON_S - 1e-9
    assert [a.key for a in loop.alarm_book.active()] == ["saturation:2"]


def test_history_ring_spans_the_asked_seconds():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=RATE)
    _do(loop, TakeCommand())
    _do(loop, SetGoal(x=3.0, y=0.0, psi=0.0))
    _run(loop, 30.0)
    smp = loop.history.samples(10.0)
    ts = np.array([x.t for x in smp])
    assert ts[-1] - ts[0] == pytest.approx(10.0, abs=1.0 / HISTORY_HZ)
    assert np.allclose(np.diff(ts), 1.0 / HISTORY_HZ, atol=1.0 / RATE + 1e-9)
    assert len(loop.history.samples(600.0)) == pytest.approx(30.0 * HISTORY_HZ, abs=2)
    last = smp[-1]
    assert last.tug_ids == (1, 2, 3, 4, 5, 6) and len(last.thrust) == 6
    assert last.thrust_feedback is not None
    # The simulated tugs report what they applied: the setpoint of the tick before, exactly.
    s1, s2 = loop.step(), loop.step()
    assert [t.thrust_feedback for t in s2.tugs] == [t.thrust for t in s1.tugs]
