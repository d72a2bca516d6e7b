"""Driving a ControlLoop by hand in tests (no loop thread): submit a command, step one tick, read its answer."""

from __future__ import annotations

import pytest

from console.loop.commands import Refused


def _do(loop, cmd):
    """The command's answer after one tick."""
    fut = loop.submit(cmd)
    loop.step()
    return fut.result(0)


def _refused(loop, cmd) -> Refused:
    """The refusal the command gets after one tick (fails the test if it is answered instead)."""
    fut = loop.submit(cmd)
    loop.step()
    with pytest.raises(Refused) as e:
        fut.result(0)
    return e.value
