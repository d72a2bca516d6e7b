"""Issue 22 item 3: saturation judged on time at the limit over the last second (console.loop.saturation), so a
thrust that chatters between zero and the limit (too high a gain) raises its alarm; the older rule ("0.2 s at the
limit without a break") never fired on it."""

import numpy as np
import pytest

from console.loop.control import ControlLoop
from console.loop.saturation import EARLIEST_ON_S, SaturationWindow
from engine import load_scenario

pytestmark = pytest.mark.unit

RATE = 50.0


def _feed_loop(loop, pattern, seconds, tug=1):
    """Drive the loop's alarm watch with tug `tug`'s thrust from `pattern(k)` (N) for `seconds` of mission time;
    returns the mission time the saturation alarm was first active (None if never)."""
    n = len(loop.snapshot.tugs)
    raised = None
    for k in range(int(seconds * RATE)):
        loop.t = k / RATE
        u = np.zeros(n)
        u[tug] = pattern(k)
        loop._watch(None, u, None)
        loop.alarm_book.update(loop.publisher.conditions(True, loop.snapshot.tugs)[1], loop.t, 0.0)
        if raised is None and any(a.key == f"saturation:{tug + 1}" for a in loop.alarm_book.active()):
            raised = loop.t
    return raised


def _longest_run_s(pattern, ticks, limit=50.0):
    run = best = 0
    for k in range(ticks):
        run = run + 1 if pattern(k) >= limit else 0
        best = max(best, run)
    return best / RATE


def test_chattering_saturation_raises_its_alarm_within_2s():
    # 0 N one tick in four, 50 N the others: 75 % of the time at the limit, never 0.2 s in a row.
    chatter = lambda k: 0.0 if k % 4 == 3 else 50.0   # noqa: E731
    assert _longest_run_s(chatter, 200) < 0.2           # the old continuous rule could not fire
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=RATE)
    raised = _feed_loop(loop, chatter, 3.0)
    assert raised is not None and raised <= 2.0, raised
    # More than half of the last second at the limit: 0.75 * t > 0.5 from about t = 0.67 s.
    assert raised == pytest.approx(0.5 / 0.75, abs=3 / RATE)
    evs = [e["message"] for e in loop._events if e["kind"] == "saturation"]
    assert evs == ["tug 2 (tug-2) saturated at 50 N"]   # one start, no stop while it chatters


def test_chatter_below_half_the_time_is_not_saturation():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=RATE)
    assert _feed_loop(loop, lambda k: 50.0 if k % 4 == 0 else 0.0, 3.0) is None   # 25 % at the limit


def test_held_at_the_limit_then_released():
    w = SaturationWindow()
    t_on = t_off = None
    for k in range(int(4 * RATE)):
        t = k / RATE
        at = t < 2.0
        was = w.on
        w.feed(at, t)
        if w.on and not was:
            t_on = t
        if was and not w.on:
            t_off = t
    assert t_on == pytest.approx(EARLIEST_ON_S, abs=1.5 / RATE)
    assert t_off == pytest.approx(2.0 + 0.75, abs=1.5 / RATE)   # the share falls from 1 to under 0.25
    assert w.fraction() == 0.0


def test_a_reset_clock_starts_afresh():
    w = SaturationWindow()
    for k in range(60):
        w.feed(True, k / RATE)
    assert w.on
    w.feed(True, 0.0)       # the simulation was reset: t back to 0
    assert not w.on and w.fraction() == 0.0
