"""The loop's clock (issue 19 item 1): the lockstep clock and `WallClock(speed)` against sim time, the 1x late-tick
accounting unchanged, the loop's own timers on mission time, and the refusals (a live plant, a bad speed)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from serverutil import wait_until

import console.loop.clock as clock_mod
import console.loop.control as loop_mod
from console.loop.clock import LockstepClock, WallClock, check_speed
from console.loop.commands import Hold, SetGoal
from console.loop.control import ControlLoop
from engine import load_scenario

pytestmark = pytest.mark.unit

RATE = 50.0


def _loop(clock=None, **kw):
    return ControlLoop(load_scenario("paper-sim"), rate_hz=RATE, clock=clock, **kw)


# The schedule at 1x: the same late / missed counts as the schedule before clocks (an oracle copy of it) -------------
class FakeTime:
    """perf_counter and sleep of a machine where tick k takes durations[k] seconds."""

    def __init__(self) -> None:
        self.now = 100.0

    def perf_counter(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.now += max(0.0, s)


def _old_schedule(durations, dt):
    """The 1x schedule as `ControlLoop._run` had it (main 3ee191b), on fake time: (late, missed)."""
    ft = FakeTime()
    t0, k, late, missed_total = ft.perf_counter(), 0, 0, 0
    for d in durations:
        deadline = t0 + k * dt
        now = ft.perf_counter()
        if now < deadline:
            ft.sleep(deadline - now)
        elif now > deadline + 0.5 * dt:
            late += 1
        ft.now += d
        k += 1
        now = ft.perf_counter()
        if now > t0 + (k + 1) * dt:
            missed = int((now - t0) / dt) - k + 1
            late += missed
            missed_total += missed
            t0, k = now, 0
    return late, missed_total


def _new_schedule(monkeypatch, durations, dt, speed=1.0):
    ft = FakeTime()
    monkeypatch.setattr(clock_mod.time, "perf_counter", ft.perf_counter)
    monkeypatch.setattr(clock_mod.time, "sleep", ft.sleep)
    sched = WallClock(speed).schedule(dt)
    late = missed_total = 0
    starts = []
    for d in durations:
        late += sched.wait()
        starts.append(ft.now)
        ft.now += d
        missed = sched.done()
        late += missed
        missed_total += missed
    return late, missed_total, starts


@pytest.mark.parametrize("seed", range(6))
def test_wall_schedule_at_1x_counts_late_and_missed_ticks_as_before(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    dt = 1.0 / RATE
    # mostly quick ticks, some a little late, some several periods long
    durations = rng.choice([0.2 * dt, 0.9 * dt, 1.4 * dt, 3.7 * dt, 15.2 * dt], size=3000,
                           p=[0.8, 0.1, 0.05, 0.04, 0.01]).tolist()
    late, missed, _starts = _new_schedule(monkeypatch, durations, dt)
    assert (late, missed) == _old_schedule(durations, dt)
    assert late > missed > 0                     # the case exercises both counts


def test_wall_schedule_at_speed_10_starts_tick_k_at_k_dt_over_10(monkeypatch):
    dt = 1.0 / RATE
    late, missed, starts = _new_schedule(monkeypatch, [0.05 * dt] * 1000, dt, speed=10.0)
    assert late == missed == 0
    # 1000 ticks (20 s of mission) in 2 s of real time, one every dt / 10
    assert np.allclose(np.array(starts) - starts[0], np.arange(1000) * dt / 10, atol=1e-9)
    # a machine too slow for 10x (a tick takes two of its periods): late ticks, re-anchored schedule
    late, missed, starts = _new_schedule(monkeypatch, [0.2 * dt] * 1000, dt, speed=10.0)
    assert missed > 0 and late > missed
    assert np.allclose(np.diff(starts), 0.2 * dt)        # each tick as soon as the previous one is done
    # tolerance in real time, as at 1x: a tick up to half a real period late is on time
    late, missed, _ = _new_schedule(monkeypatch, [0.04 * dt] * 100 + [0.45 * dt] + [0.0] * 100, dt, speed=10.0)
    assert (late, missed) == (0, 0)
    late, missed, _ = _new_schedule(monkeypatch, [0.04 * dt] * 100 + [0.75 * dt] + [0.0] * 100, dt, speed=10.0)
    assert (late, missed) == (2, 0)                      # the two ticks due 0.65 and 0.55 dt before they start


def test_check_speed_names_the_field():
    assert check_speed(10) == 10.0
    for bad in (0, -1, 0.05, 101, math.inf, math.nan, "fast"):
        with pytest.raises(ValueError, match=r"^speed: "):
            check_speed(bad)


# The lockstep clock: sim time exact, the same mission as stepping by hand, commands still answered ------------------
def test_lockstep_mission_is_the_hand_stepped_mission_and_runs_faster_than_real_time():
    goal = SetGoal(x=3.0, y=1.0, psi=0.2)
    lock = _loop(LockstepClock())
    fut = lock.submit(goal)                       # applied at tick 0, as in the hand-stepped loop
    w0 = time.perf_counter()
    lock.start()
    try:
        wait_until(lambda: lock.snapshot.t >= 20.0, 60, what="20 s of mission on the lockstep clock")
    finally:
        lock.stop()
    wall = time.perf_counter() - w0
    snap = lock.snapshot
    assert fut.result(0)["goal"][:2] == [3.0, 1.0]
    st = snap.stats
    assert (st.clock, st.speed, st.late_ticks, st.missed_ticks) == ("lockstep", None, 0, 0)
    assert snap.t == pytest.approx(st.ticks / RATE, abs=1e-9)     # sim time is the tick count times dt
    assert lock.clock.now() == pytest.approx(lock.t, abs=1e-9)     # the timers' time is the sim time
    assert snap.t > 2.0 * wall, (snap.t, wall)                     # unpaced: faster than real time
    hand = _loop()
    hand.submit(goal)
    for _ in range(st.ticks + 1):                 # the snapshot of tick number `ticks` (counted from 0)
        ref = hand.step()
    assert ref.t == snap.t and ref.pose == snap.pose and ref.drag_estimate == snap.drag_estimate


def test_lockstep_loop_still_answers_commands_promptly():
    loop = _loop(LockstepClock()).start()
    try:
        lat = []
        for _ in range(30):
            t = time.perf_counter()
            loop.call(Hold(), timeout=5)
            lat.append(time.perf_counter() - t)
        wait_until(lambda: loop.snapshot.t > 1.0, 10)
    finally:
        loop.stop()
    assert sorted(lat)[len(lat) // 2] < 0.1, lat            # median well under a tenth of a second


def test_the_loops_timers_run_on_mission_time():
    """Fault hold and recorder retry: FAULT_HOLD_S / RECORDER_RETRY_S of mission time, whatever the wall clock."""
    loop = _loop(LockstepClock())
    loop._internal_fault("a test", RuntimeError("boom"))
    hold = round(loop_mod.FAULT_HOLD_S * RATE)
    for _ in range(hold - 1):                     # mission time hold - 2 ticks: held
        loop.step()
    assert any("boom" in a for a in loop.snapshot.alarms)
    for _ in range(3):                            # past FAULT_HOLD_S of mission time: cleared
        loop.step()
    assert not any("boom" in a for a in loop.snapshot.alarms)

    calls = []
    clock = LockstepClock()

    def factory():
        calls.append(clock.now())
        raise OSError(13, "Permission denied")     # not a full disk: that one retries once a minute

    loop2 = _loop(clock, recorder_factory=factory)                 # fails at start: the first attempt at t = 0
    assert calls == [0.0]
    for _ in range(round(3 * loop_mod.RECORDER_RETRY_S * RATE) + 5):
        loop2.step()
    assert calls == pytest.approx([0.0, 5.0, 10.0, 15.0], abs=1e-9)


# WallClock(speed): X times real time, late ticks within 0.05 % --------------------------------------------------------
@pytest.mark.parametrize("speed", [10.0, 0.5])
def test_speed_runs_the_mission_x_times_real_time(speed):
    loop = _loop(WallClock(speed))
    loop.submit(SetGoal(x=5.0, y=0.0))
    loop.start()
    try:
        wait_until(lambda: loop.snapshot.stats.ticks >= 10, 10)
        s0, w0 = loop.snapshot, time.perf_counter()
        span = 5.0 if speed > 1 else 2.0
        time.sleep(span)
        s1, w1 = loop.snapshot, time.perf_counter()
    finally:
        loop.stop()
    ratio = (s1.t - s0.t) / (w1 - w0)
    st = s1.stats
    assert (st.clock, st.speed) == ("wall", speed)
    assert s1.t == pytest.approx(st.ticks / RATE, abs=1e-9)          # sim time exact: ticks times dt
    assert st.late_ticks >= st.missed_ticks
    # X times real time, less only the periods a starved machine made the schedule skip (counted as missed)
    skipped = st.missed_ticks / RATE
    assert speed * 0.9 - skipped / (w1 - w0) <= ratio <= speed * 1.05, (ratio, st)


def test_speed_benchmark_reports_late_ticks():
    """Late ticks at --speed 10 against the goal (<= 0.05 % of the periods) are measured by benchmarks/speed.py
    (a loaded machine without the CPU for ten ticks a period falls behind: a figure, not a pass/fail); here its
    smoke run, whose counts are the loop's own."""
    from benchmarks.speed import run

    r = run(10.0, 1.0)
    assert r["ticks"] > 0 and 0 <= r["late_ticks"] <= r["ticks"] and r["late_pct"] == pytest.approx(
        100 * r["late_ticks"] / r["ticks"])


def test_a_live_plant_runs_in_real_time_only():
    class LivePlant:
        kind = "live"

    for clock in (WallClock(2.0), LockstepClock()):
        with pytest.raises(ValueError, match=r"^clock: a live plant runs in real time only"):
            _loop(clock, plant=LivePlant())
