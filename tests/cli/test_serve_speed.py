"""`tugswarm serve --speed X` as a real process (issue 19 item 1): the mission runs X times real time, GET /api/state
and the start-up banner say so, the recording notes it; refused with --live and out of range, one line each."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from serverutil import REPO, wait_until

from console.recording import Recording
from console.state import IDLE_STATS
from console.viewer.scene import _pace

pytestmark = pytest.mark.process


def test_serve_speed_10_runs_the_mission_ten_times_real_time(serve):
    s = serve("--speed", "10", rate=50.0)
    st = s.wait_ready()
    assert (st["loop"]["clock"], st["loop"]["speed"]) == ("wall", 10.0)
    wait_until(lambda: "speed x10" in s.stdout(), 10, what="the banner")
    a, wa = s.client.get("/api/state").json(), time.monotonic()
    time.sleep(2.0)
    b, wb = s.client.get("/api/state").json(), time.monotonic()
    ticks = b["loop"]["ticks"] - a["loop"]["ticks"]
    missed = b["loop"]["missed_ticks"] - a["loop"]["missed_ticks"]
    ratio = (b["t"] - a["t"]) / (wb - wa)
    # The schedule runs at 10x: every 2 ms of real time is a tick stepped or, on a machine too starved to step 500
    # ticks a second, a tick counted missed (the schedule re-anchors and says so; it never slows silently). With
    # none missed, mission time runs exactly 10x (the reads' own latency is in the wall span: 20 %).
    assert (ticks + missed) / (wb - wa) == pytest.approx(10.0 * 50, rel=0.2), (ratio, ticks, missed)
    if missed == 0:
        assert ratio == pytest.approx(10.0, rel=0.2), ratio
    assert ticks == pytest.approx((b["t"] - a["t"]) * 50, abs=1)
    s.proc.terminate()
    assert s.wait() == 0
    cfg = Recording.open(s.recording()).config
    assert (cfg["clock"], cfg["speed"]) == ("wall", 10.0)


def test_serve_default_speed_is_real_time(serve):
    s = serve(rate=50.0)
    st = s.wait_ready()
    assert (st["loop"]["clock"], st["loop"]["speed"]) == ("wall", 1.0)
    assert "speed x" not in s.stdout()


@pytest.mark.parametrize(("args", "needle"), [
    (["--live", "tank-loopback", "--speed", "5"], "--speed 5: a live fleet runs in real time only"),
    (["--speed", "200"], "--speed must be between 0.1 and 100, got 200"),
    (["--speed", "0"], "--speed must be a positive finite number, got '0'"),
])
def test_serve_speed_refusals_name_the_flag(tmp_path, args, needle):
    p = subprocess.run([sys.executable, "-m", "console.cli", "serve", "--no-viewer", "--no-record", *args],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def test_the_viewer_shows_the_pace():
    from dataclasses import replace

    st = replace(IDLE_STATS, rate_hz=50.0)
    assert _pace(st) == ""
    assert _pace(replace(st, speed=10.0)) == " (×10 real time)"
    assert _pace(replace(st, clock="lockstep", speed=None)) == " (lockstep)"
