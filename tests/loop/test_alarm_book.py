"""The alarm book's states (raise, acknowledge, clear, re-arm), its events, and the debounce (no chatter)."""

import pytest

from console.loop.alarms import AlarmBook, Condition, Debounce, parse_alarm_event

pytestmark = pytest.mark.unit

SAT = Condition("saturation:3", "warning", "tug 3 (tug-3)", "tug 3 (tug-3) thrust saturated at 50 N")
ESTOP = Condition("estop", "alarm", "e-stop", "E-STOP latched")


def _book():
    events = []
    return AlarmBook(lambda kind, level, msg: events.append((kind, level, msg))), events


def test_states_through_a_whole_life():
    b, ev = _book()
    b.update([SAT], 1.0, 1000.0)
    (a,) = b.active()
    assert (a.id, a.state, a.raised_t, a.raised_wall, a.severity, a.source) == \
        (1, "active_unacked", 1.0, 1000.0, "warning", "tug 3 (tug-3)")
    assert b.unacked == 1
    b.update([SAT], 1.1, 1000.1)                      # still there: nothing new
    assert len(ev) == 1 and ev[0][:2] == ("alarm", 3)
    b.acknowledge([1], "dashboard-00000001", 2.0, 1001.0)
    (a,) = b.active()
    assert (a.state, a.acked_by, a.acked_t, a.acked_wall) == ("active_acked", "dashboard-00000001", 2.0, 1001.0)
    assert b.unacked == 0
    b.update([], 3.0, 1002.0)                         # cleared and acknowledged: leaves the list, stays in history
    assert b.active() == ()
    (h,) = b.history()
    assert (h.state, h.cleared_t, h.acked_by) == ("cleared", 3.0, "dashboard-00000001")
    assert [parse_alarm_event(m)["action"] for _, _, m in ev] == ["raised", "acknowledged", "cleared"]
    assert parse_alarm_event(ev[1][2])["by"] == "dashboard-00000001"
    # The same condition again: a new alarm, a new id.
    b.update([SAT], 4.0, 1003.0)
    assert [a.id for a in b.active()] == [2]


def test_cleared_unacked_stays_until_acknowledged_and_rearms():
    b, _ev = _book()
    b.update([SAT, ESTOP], 1.0, 0.0)
    b.update([ESTOP], 2.0, 0.0)
    sat = next(a for a in b.active() if a.key == SAT.key)
    assert sat.state == "cleared_unacked" and sat.cleared_t == 2.0 and b.unacked == 2
    b.update([SAT, ESTOP], 3.0, 0.0)                  # back before anybody acknowledged: the same row re-armed
    sat2 = next(a for a in b.active() if a.key == SAT.key)
    assert (sat2.id, sat2.state, sat2.count, sat2.cleared_t) == (sat.id, "active_unacked", 2, None)
    b.update([ESTOP], 4.0, 0.0)
    r = b.acknowledge(None, "api-ops", 5.0, 0.0)      # all
    assert sorted(r["acknowledged"]) == [1, 2] and r["already"] == []
    assert [(a.key, a.state) for a in b.active()] == [("estop", "active_acked")]
    assert b.acknowledge(None, "api-ops", 5.0, 0.0) == {"acknowledged": [], "already": [2]}
    assert [(a.id, a.state) for a in b.history()] == [(2, "active_acked"), (1, "cleared")]  # newest first


def test_unknown_id_acknowledges_nothing():
    b, _ = _book()
    b.update([SAT], 1.0, 0.0)
    with pytest.raises(KeyError) as e:
        b.acknowledge([1, 99], "api", 1.0, 0.0)
    assert e.value.args[0] == [99]
    assert b.active()[0].state == "active_unacked"


def test_text_follows_the_condition_and_bad_severity_is_named():
    b, ev = _book()
    b.update([Condition("recording", "warning", "recording", "recording stopped: disk full")], 0, 0)
    b.update([Condition("recording", "warning", "recording", "recording stopped: gone")], 1, 0)
    assert b.active()[0].text == "recording stopped: gone" and len(ev) == 1
    with pytest.raises(ValueError, match="severity"):
        b.update([Condition("x", "critical", "s", "t")], 0, 0)


def test_parse_ignores_other_events():
    assert parse_alarm_event("goal (1 m, 2 m, 0 deg) from api: 3.0 s") is None
    assert parse_alarm_event("ALARM 12 raised again [alarm] allocation: no force closure") == {
        "id": 12, "action": "raised", "by": None, "severity": "alarm", "source": "allocation",
        "text": "no force closure"}


def test_debounce_hysteresis():
    d = Debounce(on_s=0.2, off_s=1.0)
    seq = [(0.0, True), (0.1, True), (0.15, False), (0.2, True), (0.3, True), (0.4, True)]
    out = [d.feed(v, t) for t, v in seq]
    assert out == [False, False, False, False, False, True]     # needs 0.2 s unbroken
    # Chatter below 1 s of "off" keeps it on.
    for k in range(20):
        assert d.feed(k % 2 == 0, 0.5 + 0.05 * k)
    assert d.feed(False, 2.0) and not d.feed(False, 3.0)
    assert d.feed(False, 3.0) is False                         # the same tick twice changes nothing


def test_info_needs_no_acknowledgement():
    b, _ = _book()
    arrived = Condition("station", "info", "mission", "on station at (2 m, 1 m, 0 deg)")
    b.update([arrived], 1.0, 0.0)
    assert b.unacked == 0 and b.active()[0].state == "active_unacked"
    b.update([], 2.0, 0.0)                            # cleared: straight to the history
    assert b.active() == () and b.history()[0].state == "cleared"
    assert b.active_dicts() == ()


def test_debounce_band_neither_starts_nor_stops():
    d = Debounce(on_s=0.2, off_s=1.0)
    assert not d.feed(None, 0.0) and not d.feed(None, 5.0)     # in the band from off: stays off
    d.feed(True, 6.0)
    assert [d.feed(None, 6.1), d.feed(True, 6.2)] == [False, True]   # a dip into the band keeps the timer
    assert all(d.feed(None, 7.0 + k) for k in range(5))          # in the band from on: stays on
    d.feed(False, 20.0)
    assert d.feed(None, 20.5) and not d.feed(None, 21.0)          # the band does not stop a change under way
