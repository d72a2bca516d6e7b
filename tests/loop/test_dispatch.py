"""The loop's command registry (console/loop/dispatch.py): every command type has its handler in the explicit
table, a type not in it is refused (400) without running anything, and only the e-stop, the loop's own results,
acknowledging and taking command skip command authority."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

import console.loop.route  # noqa: F401  (the route commands are Command subclasses too)
from console.loop import LockstepClock
from console.loop.commands import AckAlarms, Command, EStop, Hold, Refused, TakeCommand
from console.loop.control import ControlLoop
from console.loop.dispatch import OPEN_TO_ANY_STATION, handlers
from engine import load_scenario

pytestmark = pytest.mark.unit


def _all_commands(cls=Command):
    for sub in cls.__subclasses__():
        yield sub
        yield from _all_commands(sub)


@pytest.fixture
def loop():
    lp = ControlLoop(load_scenario("paper-sim"), rate_hz=50, clock=LockstepClock())
    yield lp
    lp.stop()


def test_every_command_type_has_its_handler(loop):
    table = handlers(loop)
    commands = {c for c in _all_commands() if c.__module__.startswith("console.loop")}
    assert commands - set(table) == set(), "command types without a handler"
    assert set(table) - commands == set()
    parts = {id(v) for v in vars(loop).values()}   # the loop's composed parts (loop.recording, ...)
    for cls, h in table.items():
        assert callable(h), cls
        if h.__self__ is loop:
            assert h.__name__ == "_cmd_" + cls.__name__   # the table's row names the handler it binds
        else:                                             # a part's own method (e.g. loop.recording.delete)
            assert id(h.__self__) in parts, (cls, h)


def test_a_command_type_not_in_the_table_is_refused_and_nothing_runs(loop):
    @dataclass(frozen=True)
    class Unlisted(Command):
        pass

    loop._cmd_Unlisted = lambda c: pytest.fail("ran a handler found by name")   # a lookup by name would find it
    with pytest.raises(Refused) as e:
        loop.commands.apply(Unlisted(station="api-a"))
    assert e.value.status == 400 and "unknown command Unlisted" in e.value.reason


def test_authority_is_skipped_only_by_the_four_open_commands(loop):
    assert {c.__name__ for c in OPEN_TO_ANY_STATION} == {"EStop", "Install", "AckAlarms", "TakeCommand"}
    loop.commands.apply(TakeCommand(station="api-a"))
    with pytest.raises(Refused) as e:
        loop.commands.apply(Hold(station="api-b"))
    assert e.value.status == 409 and "api-a is in command" in e.value.reason
    loop.commands.apply(AckAlarms(station="api-b"))          # any signed-in station
    loop.commands.apply(EStop(station="api-b"))              # the e-stop always wins
    assert loop.commands.as_dict()["station"] == "api-a"


def test_the_loop_is_a_plain_class_holding_its_parts(loop):
    """No mixins: every part is an object the loop holds (console/loop/control.py's docstring names them), and
    each part handles its own commands."""
    assert ControlLoop.__bases__ == (object,)
    names = ("commands", "schedule", "recording", "watch", "publisher", "tugset", "environment", "stall", "routes",
             "placement", "supervision")
    for name in names:
        part = getattr(loop, name)
        assert type(part).__module__.startswith("console.loop."), name
    owners = {type(h.__self__).__name__ for h in handlers(loop).values()}
    assert owners == {"ControlLoop", "CommandDesk", "TugSet", "EnvironmentPart", "Routes", "Placement",
                      "LiveSupervision", "StallAlarm", "RecorderSupervisor"}
