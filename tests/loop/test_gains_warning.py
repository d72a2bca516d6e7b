"""Issue 22 item 3: a warning for gains outside a sane range (console/loop/gains.py), on the loop stepped by hand."""

import pytest
from loopstep import _do

from console.loop.commands import SetGains, TakeCommand
from console.loop.control import ControlLoop
from console.loop.gains import FACTOR, gains_warning
from engine import load_scenario

pytestmark = pytest.mark.unit


def _gains_alarm(loop):
    return next((a for a in loop.alarm_book.active() if a.key == "gains"), None)


def test_kp_200_on_paper_sim_raises_a_warning_and_sane_gains_clear_it():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50.0)
    g0 = loop._gains()
    loop.step()
    assert _gains_alarm(loop) is None
    _do(loop, TakeCommand())
    _do(loop, SetGains(kp=200.0, kr=g0["kr"], gamma=tuple(g0["gamma"])))
    loop.step()
    a = _gains_alarm(loop)
    assert a is not None and a.severity == "warning" and a.source == "controller"
    assert a.text.startswith(f"gains outside a sane range: kp 200 (scenario {g0['kp']:g}; sane "), a.text
    assert any(t.startswith("gains outside a sane range") for t in loop.snapshot.alarms)
    _do(loop, SetGains(kp=g0["kp"] * 2, kr=g0["kr"], gamma=tuple(g0["gamma"])))
    loop.step()
    assert _gains_alarm(loop).state == "cleared_unacked"


def test_gains_warning_bounds():
    start = {"kp": 10.0, "kr": 2.0, "gamma": [1.0, 1.0, 0.0]}
    assert gains_warning(start, start) is None
    assert gains_warning({**start, "kp": 10.0 * FACTOR}, start) is None               # the edge is sane
    assert "kr 0.1 " in gains_warning({**start, "kr": 0.1}, start)                    # under a tenth
    assert "gamma[y] 20" in gains_warning({**start, "gamma": [1.0, 20.0, 5.0]}, start)  # 0 at start: not judged
