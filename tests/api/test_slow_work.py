"""Slow work a command starts (arming waits for the tugs' COMMAND_ACKs, a layout suggestion for its design job):
the API waits `slow_command_timeout_s` for it, then answers 504 with what is late, the command's own reason (a
suggestion that goes on is not "the tugs did not answer")."""

from __future__ import annotations

from concurrent.futures import Future

import pytest
from serverutil import run_async

from console.api.deps import SLOW_WORK_LATE, ApiDeps
from console.loop.commands import ArmAll, Refused, SuggestPlacement

pytestmark = pytest.mark.unit


class _Gateway:
    """Answers every command at once with slow work that never finishes."""
    watchdog = None

    def submit(self, cmd):
        outer: Future = Future()
        outer.set_result(Future())
        return outer


@pytest.mark.parametrize(("cmd", "late"), [(SuggestPlacement(station="a"), "still being designed"),
                                           (ArmAll(station="a"), "the tugs did not answer in time")])
def test_late_slow_work_is_a_504_naming_what_is_late(cmd, late):
    deps = ApiDeps(loop=None, auth=None, gateway=_Gateway(), slow_command_timeout_s=0.05)
    with pytest.raises(Refused) as e:
        run_async(deps.run(cmd))   # (its own thread: a browser test before it leaves an event loop in this one)
    assert e.value.status == 504 and late in e.value.reason
    assert e.value.reason == SLOW_WORK_LATE.get(type(cmd), SLOW_WORK_LATE[None])
