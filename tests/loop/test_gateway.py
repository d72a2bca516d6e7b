"""The command gateway (console/loop/gateway.py): the one way in for REST and the viewer. A stalled or stopped loop
(the real watchdog's verdict) refuses every command but the e-stop before anything is queued; the e-stop goes in."""

from __future__ import annotations

import pytest

from console.loop import LockstepClock
from console.loop.commands import EStop, Hold, Refused, SetGoal
from console.loop.control import ControlLoop
from console.loop.gateway import CommandGateway
from console.loop.watchdog import Watchdog
from engine import load_scenario

pytestmark = pytest.mark.unit


@pytest.fixture
def loop():
    return ControlLoop(load_scenario("paper-sim"), rate_hz=50, clock=LockstepClock())   # never started


def test_a_stopped_loop_refuses_all_but_the_estop_before_queueing(loop):
    gw = CommandGateway(loop, Watchdog(loop))          # its thread is not running: "control loop stopped"
    for cmd in (SetGoal(x=1.0, y=0.0, station="api"), Hold(station="api")):
        fut = gw.submit(cmd)
        assert fut.done()
        with pytest.raises(Refused) as e:
            fut.result(0)
        assert e.value.status == 503 and "control loop stopped" in e.value.reason
    assert loop.commands.qsize() == 0                  # nothing queued for a loop that is not ticking
    fut = gw.submit(EStop(station="api"))
    assert not fut.done() and loop.commands.qsize() == 1
    loop.step()                                        # the loop ticks again: the e-stop is applied at once
    assert fut.result(0) == {"estop": True} and loop.snapshot.estop


def test_without_a_watchdog_or_when_it_is_well_commands_go_in(loop):
    assert CommandGateway(loop).refusal(Hold(station="api")) is None
    loop.start()
    try:
        wd = Watchdog(loop)
        gw = CommandGateway(loop, wd)
        assert gw.refusal(Hold(station="api")) is None
        assert gw.submit(Hold(station="api")).result(5)["goal"] is not None
    finally:
        loop.stop()
