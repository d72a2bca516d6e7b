"""The live e-stop reaches the tugs at once (issue 18, item 10): the zero setpoint is sent the moment the e-stop
latches, not at the setpoint stream's next period.

Against tugsim (a real process, MAVLink over loopback UDP) with the slowest stream a fleet file allows (10 Hz: a
100 ms period; the loop ticks at 50 Hz), so the mechanism shows without a tight wall-clock deadline: every tug's
zero is received at tugsim (the kernel's receive stamp) BEFORE the POST's answer reaches the client. Waiting for
the stream's next period instead, the zero would come after the answer unless the e-stop tick happened to be a
stream tick (one in five: all five trials before the answer by chance, 0.2^5 = 0.03 %). The latency
distribution at the production stream rate (20 Hz) is `python -m benchmarks.live_safety --part estop`.
"""

import pytest
from live_harness import TANK6, Tugsim, running_live_console, write_fleet

from benchmarks.live_safety import _ready, estop_trials

pytestmark = pytest.mark.hil

SLACK_S = 0.002   # the realtime -> monotonic conversion of the kernel's stamp


def test_estop_zero_reaches_every_tug_before_the_answer(tmp_path):
    fl = write_fleet(tmp_path / "fleet.toml", layout=TANK6, console={"setpoint_hz": 10.0})
    with Tugsim(fl["path"]) as ts, running_live_console(fl["path"], tmp_path) as (svc, c, _base):
        _ready(c)
        link = svc.loop.plant.link
        before = link.immediate_zeros
        rows = estop_trials(c, ts, 5)
        for r in rows:
            assert r["zero_mono"] >= r["post_mono"]          # the e-stop's zero, not one from before
            assert r["zero_mono"] <= r["answer_mono"] + SLACK_S, rows
        assert link.immediate_zeros - before == 5          # one immediate zero round per e-stop latched
        # the stream's own zeros follow: the tugs stay at zero while latched
        st = ts.state()
        assert all(t["command"] == 0.0 for t in st["tugs"])
