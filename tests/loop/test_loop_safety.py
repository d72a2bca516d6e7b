"""The control loop's safety core (issue 10): command authority, the e-stop latch, sim reset at the new pose with a
new recording, contained faults (recorder, recordings folder, plant, bugs), coalesced commands, honest late ticks,
the capability check of regulate goals, and the watchdog with the live link's fail-safe.

Ticks are driven with `loop.step()` where possible; thread tests poll with timeouts, never race deadlines."""

import shutil
import threading
import time

import numpy as np
import pytest
from live_harness import TANK_SCENARIO, Tugsim, wait_until, write_fleet
from loopstep import _do, _refused

import console.loop.recorder as recorder_mod
from console.loop.commands import (
    ArmAll,
    EStop,
    EStopReset,
    Hold,
    Refused,
    ResetSim,
    SetGains,
    SetGoal,
    SetTug,
    TakeCommand,
)
from console.loop.control import ControlLoop
from console.loop.plant import SimPlant
from console.loop.watchdog import Watchdog
from console.recording import Recorder, Recording, default_recording_path
from engine import load_scenario


def _loop(name="paper-sim", **kw):
    return ControlLoop(load_scenario(name), rate_hz=50.0, **kw)


def _events(loop, kind=None):
    return [e for e in loop.snapshot.events if kind is None or e["kind"] == kind]


# Command authority --------------------------------------------------------------------------------------------
@pytest.mark.unit
def test_implicit_take_then_other_stations_refused_estop_from_anyone():
    loop = _loop()
    s = loop.step()
    assert s.command == {"station": None, "previous": None, "since_t": None}
    assert s.as_dict()["command"]["station"] is None and abs(s.wall_time - time.time()) < 5
    _do(loop, SetGoal(x=3.0, y=0.0, station="dashboard-0badc0de"))
    assert loop.snapshot.command["station"] == "dashboard-0badc0de"
    assert any("command taken by dashboard-0badc0de" in e["message"] for e in _events(loop, "command"))
    for cmd in (SetGoal(x=1.0, station="api"), Hold(station="api"), SetGains(kp=2.0, station="api"),
                SetTug(id=1, u_max=10.0, station="api"), ResetSim(station="api")):
        e = _refused(loop, cmd)
        assert e.status == 409
        assert e.reason == "station dashboard-0badc0de is in command: take command first (POST /api/command/take)"
    # The e-stop from a station not in command latches at once; its reset needs command authority.
    assert _do(loop, EStop(station="api-bridge")) == {"estop": True}
    s = loop.snapshot
    assert s.estop and s.mode == "estop" and all(t.thrust == 0.0 for t in s.tugs)
    assert _refused(loop, EStopReset(station="api-bridge")).status == 409
    assert loop.snapshot.estop
    assert _do(loop, EStopReset(station="dashboard-0badc0de")) == {"estop": False}
    assert not loop.snapshot.estop


@pytest.mark.unit
def test_take_command_event_and_previous_station():
    loop = _loop()
    _do(loop, Hold(station="api"))
    r = _do(loop, TakeCommand(station="dashboard-12345678", source="dashboard"))
    assert r["station"] == "dashboard-12345678" and r["previous"] == "api"
    s = loop.snapshot
    assert s.command["station"] == "dashboard-12345678" and s.command["previous"] == "api"
    ev = [e for e in _events(loop, "command") if "from api" in e["message"]]
    assert ev and ev[-1]["level"] == 3 and "command taken by dashboard-12345678 from api" in ev[-1]["message"]
    assert _refused(loop, Hold(station="api")).status == 409
    _do(loop, TakeCommand(station="api"))
    _do(loop, Hold(station="api"))


@pytest.mark.unit
def test_refused_command_does_not_take_command():
    loop = _loop()
    _do(loop, EStop(station="api-x"))
    assert loop.snapshot.command["station"] is None          # the e-stop is not a claim to command
    assert _refused(loop, SetGoal(x=1.0, station="api-x")).reason == "e-stop latched: reset first"
    assert loop.snapshot.command["station"] is None


# E-stop latch and reset -----------------------------------------------------------------------------------------
@pytest.mark.unit
def test_goal_hold_and_reset_refused_while_latched():
    loop = _loop()
    _do(loop, EStop())
    for cmd in (SetGoal(x=2.0), SetGoal(x=0.5, regulate=True), Hold(), ResetSim()):
        e = _refused(loop, cmd)
        assert (e.status, e.reason) == (409, "e-stop latched: reset first")
    assert loop.snapshot.goal is None and loop.snapshot.estop
    _do(loop, EStopReset())
    assert _do(loop, SetGoal(x=2.0))["duration_s"] > 0


@pytest.mark.unit
def test_reset_after_a_goal_holds_at_the_new_pose_in_a_new_recording(tmp_path):
    sc = load_scenario("paper-sim")
    made = []

    def factory():
        r = Recorder(default_recording_path(tmp_path, prefix="t"), sc.to_dict())
        made.append(r)
        return r

    loop = ControlLoop(sc, rate_hz=50.0, recorder_factory=factory)
    assert len(made) == 1 and loop.recorder is made[0]
    _do(loop, SetGoal(x=10.0, y=0.0, psi=0.0, station="api-op"))
    for _ in range(300):
        loop.step()
    moved = loop.snapshot.pose
    assert moved[0] > 1.5
    assert _do(loop, ResetSim(station="api-op")) == {"t": 0.0}
    s = loop.snapshot
    start = tuple(sc.mission.start)
    assert s.t == 0.0 and s.pose == pytest.approx(start, abs=1e-9)
    assert s.pose_desired == pytest.approx(start, abs=1e-9)       # the hold setpoint is the NEW pose
    assert s.command["station"] == "api-op"                         # the commander stays
    assert s.drag_estimate == pytest.approx(tuple(sc.controller.drag_initial))
    for _ in range(100):
        s = loop.step()
        assert max(t.thrust for t in s.tugs) < 1e-6                 # holding where it is: no drive back
        assert s.pose == pytest.approx(start, abs=1e-6)
    # A new file: the old one ends with the reset, the new one starts at t = 0; no file has two timelines.
    assert len(made) == 2 and loop.recorder is made[1]
    loop.close_recorder()
    assert made[0].closed and made[1].closed
    for r in made:
        t = Recording.open(r.path).control_arrays()["t"]
        assert t.size and np.all(np.diff(t) > 0), r.path
    assert Recording.open(made[1].path).control_arrays()["t"][0] == 0.0
    assert any("reset" in e["message"] for e in Recording.open(made[0].path).events())


@pytest.mark.unit
def test_reset_with_a_plain_recorder_stops_recording_rather_than_mixing_timelines(tmp_path):
    sc = load_scenario("paper-sim")
    rec = Recorder(tmp_path / "one.mcap", sc.to_dict())
    loop = ControlLoop(sc, rate_hz=50.0, recorder=rec)
    for _ in range(20):
        loop.step()
    _do(loop, ResetSim())
    for _ in range(5):
        loop.step()
    assert loop.recorder is None
    loop.close_recorder()
    assert rec.closed
    assert any(a.startswith("recording stopped") for a in loop.snapshot.alarms)
    t = Recording.open(rec.path).control_arrays()["t"]
    assert np.all(np.diff(t) > 0)


# Contained faults -------------------------------------------------------------------------------------------------
class FakeRecorder:
    def __init__(self, fail=False, path=None):
        self.fail = fail
        self.path = path
        self.controls = 0
        self.closed = False

    def _maybe(self):
        if self.fail:
            raise OSError(28, "No space left on device")

    def control(self, *a, **k):
        self._maybe()
        self.controls += 1

    def event(self, *a, **k):
        self._maybe()

    def scene(self, *a, **k):
        self._maybe()

    def close(self):
        self.closed = True


@pytest.mark.unit
def test_recorder_enospc_alarm_loop_goes_on_then_resumes_in_a_new_file(monkeypatch):
    monkeypatch.setattr(recorder_mod, "RECORDER_RETRY_S", 0.0)
    monkeypatch.setattr(recorder_mod, "DISK_FULL_RETRY_S", 0.0)
    fakes = []
    state = {"fail_new": True}

    def factory():
        r = FakeRecorder()
        if state["fail_new"]:
            raise OSError(28, "No space left on device")
        fakes.append(r)
        return r

    first = FakeRecorder()
    loop = _loop(recorder=first, recorder_factory=factory)
    loop.step()
    assert first.controls == 1
    first.fail = True
    s = loop.step()
    assert "recording stopped: No space left on device" in s.alarms
    assert loop.recorder is None
    assert [e for e in s.events if e["kind"] == "recording" and e["level"] == 4]
    k = s.stats.ticks
    for _ in range(10):
        s = loop.step()                                   # goes on without recording, the alarm latched
    assert s.stats.ticks == k + 10 and "recording stopped: No space left on device" in s.alarms
    wait_until(lambda: first.closed, 2, what="the failed recorder closed (off the loop thread)")
    state["fail_new"] = False
    s = loop.step()
    assert not any(a.startswith("recording stopped") for a in s.alarms)
    assert loop.recorder is fakes[0] and fakes[0].controls == 1
    assert any("recording resumed" in e["message"] for e in s.events)


@pytest.mark.unit
def test_recorder_retry_is_paced(monkeypatch):
    calls = []

    def factory():
        calls.append(time.monotonic())
        raise OSError(28, "No space left on device")

    loop = _loop(recorder=FakeRecorder(fail=True), recorder_factory=factory)
    for _ in range(50):
        loop.step()
    assert calls == []                                      # not before RECORDER_RETRY_S
    loop.recording.retry_at = 0.0
    for _ in range(50):
        loop.step()
    assert len(calls) == 1
    assert loop.snapshot.alarms.count("recording stopped: No space left on device") == 1


@pytest.mark.unit
def test_real_recorder_writer_thread_enospc_is_an_alarm(tmp_path):
    """The writer thread's error (the disk filled) reaches the loop as an alarm naming the OS's reason."""
    sc = load_scenario("paper-sim")
    rec = Recorder(tmp_path / "full.mcap", sc.to_dict(), flush_interval_s=0.01)
    boom = OSError(28, "No space left on device")

    def fail(*a, **k):
        raise boom

    rec._writer.flush = fail
    rec._writer.add_message = fail
    loop = ControlLoop(sc, rate_hz=50.0, recorder=rec)
    wait_until(lambda: (loop.step(), "recording stopped: No space left on device" in loop.snapshot.alarms)[1], 5,
               what="ENOSPC alarm")
    assert loop.recorder is None and loop.step().stats.ticks > 0


@pytest.mark.unit
def test_deleted_recordings_folder_raises_an_alarm_and_recording_resumes(tmp_path, monkeypatch):
    monkeypatch.setattr(recorder_mod, "FOLDER_CHECK_S", 0.0)
    sc = load_scenario("paper-sim")
    d = tmp_path / "recordings"

    def factory():
        return Recorder(default_recording_path(d, prefix="s"), sc.to_dict())

    loop = ControlLoop(sc, rate_hz=50.0, recorder_factory=factory)
    first = loop.recorder
    for _ in range(5):
        assert not any("recording" in a for a in loop.step().alarms)
    shutil.rmtree(d)
    s = loop.step()
    alarm = [a for a in s.alarms if a.startswith("recording stopped")]
    assert alarm and "deleted" in alarm[0] and str(d) in alarm[0], s.alarms
    assert loop.recorder is None
    for _ in range(5):
        assert alarm[0] in loop.step().alarms                # latched until a new file works
    loop.recording.retry_at = 0.0
    s = loop.step()
    assert not any(a.startswith("recording stopped") for a in s.alarms)
    assert loop.recorder is not None and loop.recorder is not first and loop.recorder.path.exists()
    loop.close_recorder()


@pytest.mark.unit
def test_unwritable_recordings_folder_raises_an_alarm(tmp_path, monkeypatch):
    monkeypatch.setattr(recorder_mod, "FOLDER_CHECK_S", 0.0)
    sc = load_scenario("paper-sim")
    rec = Recorder(tmp_path / "r.mcap", sc.to_dict())
    loop = ControlLoop(sc, rate_hz=50.0, recorder=rec)
    loop.step()
    real = recorder_mod.os.access
    monkeypatch.setattr(recorder_mod.os, "access", lambda p, m: False if str(p) == str(tmp_path) else real(p, m))
    s = loop.step()
    assert any(a.startswith("recording stopped") and "not writable" in a for a in s.alarms), s.alarms


class FlakyPlant(SimPlant):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.read_fails = self.write_fails = False
        self.writes = []

    def read(self):
        if self.read_fails:
            raise ConnectionError("tracker socket closed")
        return super().read()

    def write(self, thrust, dt):
        self.writes.append(np.array(thrust))
        if self.write_fails:
            raise OSError(101, "Network is unreachable")
        super().write(thrust, dt)


@pytest.mark.unit
def test_plant_read_and_write_failures_are_alarms_with_zero_thrust():
    sc = load_scenario("paper-sim")
    plant = FlakyPlant(sc, 0.02)
    loop = ControlLoop(sc, rate_hz=50.0, plant=plant)
    _do(loop, SetGoal(x=5.0))
    for _ in range(20):
        loop.step()
    assert np.abs(plant.writes[-1]).max() > 0
    plant.read_fails = True
    s = loop.step()
    assert any(a.startswith("plant read failed: ConnectionError: tracker socket closed") for a in s.alarms)
    assert np.all(plant.writes[-1] == 0.0) and all(t.thrust == 0.0 for t in s.tugs)
    assert _do(loop, EStop()) == {"estop": True}             # commands still work
    _do(loop, EStopReset())
    plant.read_fails = False
    s = loop.step()
    assert not any(a.startswith("plant read") for a in s.alarms)
    assert any("plant read works again" in e["message"] for e in s.events)
    plant.write_fails = True
    s = loop.step()
    assert any(a.startswith("plant write failed: OSError: Network is unreachable") for a in s.alarms)
    plant.write_fails = False
    assert not any(a.startswith("plant write") for a in loop.step().alarms)


@pytest.mark.unit
def test_unexpected_exception_in_a_tick_is_contained():
    loop = _loop()
    _do(loop, SetGoal(x=5.0))
    seq = loop.snapshot.seq

    def broken(*a, **k):
        raise ZeroDivisionError("float division by zero")

    loop.autopilot.tick = broken
    s = loop.step()
    assert s.seq > seq
    assert any("control loop fault in the autopilot: ZeroDivisionError" in a for a in s.alarms)
    assert all(t.thrust == 0.0 for t in s.tugs)
    # A fault in the snapshot itself: a snapshot is still published, time goes on, commands are answered.
    loop._make_snapshot = lambda *a, **k: 1 / 0
    t0 = loop.snapshot.t
    fut = loop.submit(EStop(station="api-2"))
    s = loop.step()
    assert fut.result(0) == {"estop": True} and s.estop and s.t > t0 and s.wall_time > 0
    assert any("control loop fault" in a for a in s.alarms)


@pytest.mark.unit
def test_run_never_exits_on_faults_and_ticks_on():
    loop = _loop()
    loop.autopilot.tick = lambda *a, **k: (_ for _ in ()).throw(RuntimeError("solver exploded"))
    loop.plant.read = lambda: (_ for _ in ()).throw(RuntimeError("sensor exploded"))
    loop.start()
    try:
        k0 = loop.snapshot.stats.ticks
        wait_until(lambda: loop.snapshot.stats.ticks > k0 + 20, 5, what="ticks go on")
        assert loop.running
        assert any("plant read failed" in a for a in loop.snapshot.alarms)
        assert loop.call(EStop(), timeout=2) == {"estop": True}
    finally:
        loop.stop()


# Rates -----------------------------------------------------------------------------------------------------------
@pytest.mark.unit
def test_a_thousand_goals_in_one_tick_cost_one_plan():
    loop = _loop()
    loop.step()
    plans = []
    real = loop.autopilot.set_goal

    def counting(*a, **k):
        plans.append(a)
        return real(*a, **k)

    loop.autopilot.set_goal = counting
    futs = [loop.submit(SetGoal(x=1.0 + i * 0.001, y=0.0)) for i in range(1000)]
    t0 = time.perf_counter()
    loop.step()
    assert time.perf_counter() - t0 < 0.5
    assert len(plans) == 1
    assert futs[-1].result(0)["goal"][0] == pytest.approx(1.999)
    for f in futs[:-1]:
        with pytest.raises(Refused) as e:
            f.result(0)
        assert (e.value.status, e.value.reason) == (409, "superseded by a newer goal")
    assert loop.snapshot.goal[0] == pytest.approx(1.999)


@pytest.mark.unit
def test_goals_are_not_coalesced_across_other_commands_and_tug_drags_coalesce():
    loop = _loop()
    loop.step()
    a = loop.submit(SetGoal(x=1.0))
    h = loop.submit(Hold())
    b = loop.submit(SetGoal(x=2.0))
    loop.step()
    assert a.result(0)["goal"][0] == 1.0 and h.result(0) and b.result(0)["goal"][0] == 2.0
    commits = []
    real = loop.tugset.commit
    loop.tugset.commit = lambda *a, **k: commits.append(1) or real(*a, **k)
    drags = [loop.submit(SetTug(id=1, theta=0.1 + i * 1e-4)) for i in range(500)]
    gains = [loop.submit(SetGains(kp=5.0 + i * 0.01)) for i in range(100)]
    loop.step()
    assert len(commits) == 1
    last = drags[-1].result(0)
    assert all(d.result(0) == last for d in drags)
    assert all(g.result(0)["kp"] == pytest.approx(5.99) for g in gains)
    assert loop.autopilot.controller.kp == pytest.approx(5.99)


@pytest.mark.unit
def test_late_accounting_counts_every_missed_period():
    loop = _loop()
    real = loop.step
    n = [0]

    def sometimes_slow():
        n[0] += 1
        if n[0] == 10:
            time.sleep(0.3)                                   # 15 periods at 50 Hz
        return real()

    loop.step = sometimes_slow
    loop.start()
    try:
        wait_until(lambda: n[0] > 15 and loop.schedule.missed > 0, 10, what="the slow tick and a re-anchor")
        wait_until(lambda: loop.snapshot.stats.missed_ticks > 0, 5)
        st = loop.snapshot.stats
        assert 15 <= st.missed_ticks <= 60, st
        assert st.late_ticks >= st.missed_ticks
        assert any("behind" in e["message"] for e in loop.snapshot.events)
    finally:
        loop.stop()


# Capability of regulate goals ------------------------------------------------------------------------------------
@pytest.mark.unit
def test_regulate_goal_beyond_capability_is_refused_a_reasonable_one_passes():
    loop = _loop()                      # paper-sim: 50 N tugs, kp 10, kr 2
    loop.step()
    e = _refused(loop, SetGoal(x=250.0, y=0.0, regulate=True))
    assert e.status == 422 and "cannot regulate to this goal" in e.reason and "capability" in e.reason
    assert loop.snapshot.goal is None and loop.snapshot.mode == "hold"
    assert any(ev["kind"] == "refusal" for ev in loop.snapshot.events)
    plan = _do(loop, SetGoal(x=1.0, y=0.0, regulate=True))
    assert plan["regulate"] and loop.snapshot.mode == "regulate"
    # The paper's experiment (Section VI): regulating from its start to its goal passes.
    sc = load_scenario("paper-experiment")
    lx = ControlLoop(sc, rate_hz=50.0)
    lx.step()
    g = sc.mission.goal
    assert _do(lx, SetGoal(x=g[0], y=g[1], psi=g[2], regulate=True))["regulate"]


# Watchdog --------------------------------------------------------------------------------------------------------
class FailSafePlant(SimPlant):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.fail_safes = 0
        self.block = threading.Event()
        self.blocking = False

    def read(self):
        if self.blocking:
            self.block.wait(10)
        return super().read()

    def fail_safe(self):
        self.fail_safes += 1


@pytest.mark.unit
def test_watchdog_detects_a_stalled_and_a_stopped_loop_and_calls_fail_safe():
    sc = load_scenario("paper-sim")
    plant = FailSafePlant(sc, 0.02)
    loop = ControlLoop(sc, rate_hz=50.0, plant=plant).start()
    wd = Watchdog(loop).start()
    try:
        assert wd.stall_s == pytest.approx(0.5)  # 10 periods at 50 Hz, at least 0.5 s
        wait_until(lambda: wd.status().ok and loop.snapshot.seq > 5, 5)
        assert wd.status().age_s < 1.0
        plant.blocking = True
        wait_until(lambda: not wd.status().ok, 5, what="stall detected")
        st = wd.status()
        assert "no tick for" in st.reason and st.age_s > 0.5
        wait_until(lambda: plant.fail_safes >= 1, 2, what="fail_safe called")
        plant.blocking = False
        plant.block.set()
        wait_until(lambda: wd.status().ok, 5, what="recovered")
        loop.stop()
        wait_until(lambda: not wd.status().ok, 5, what="stopped loop detected")
        assert "not running" in wd.status().reason
        wait_until(lambda: plant.fail_safes >= 2, 2)
    finally:
        wd.stop()
        loop.stop()


@pytest.mark.hil
def test_watchdog_stall_gives_the_live_fleet_zero_thrust(tmp_path):
    """A loop with the MAVLink plant against tugsim: when the loop stalls the watchdog's fail_safe zeroes every
    tug within a fraction of a second (the tugs' own dead-man would take 1 s), and thrust returns when it ticks."""
    from console.live.fleet import load_fleet
    from console.live.plant import MavlinkPlant

    f = write_fleet(tmp_path / "fleet.toml")
    fl = load_fleet(f["path"])
    sc = fl.apply(load_scenario(TANK_SCENARIO))
    with Tugsim(f["path"]) as ts:
        plant = MavlinkPlant(fl, sc, deadman_s=None)         # only the watchdog's fail-safe here
        loop = ControlLoop(sc, rate_hz=50.0, plant=plant).start()
        wd = Watchdog(loop).start()
        try:
            wait_until(lambda: (s := loop.snapshot).live is not None and s.live["tracker_ok"]
                       and all(t.link == "OK" for t in s.tugs), 8, what="links and tracker")
            res = loop.call(ArmAll(), timeout=2).result(5)
            assert all(t["result"] == "ACCEPTED" for t in res["tugs"]), res
            wait_until(lambda: loop.snapshot.closure, 3)
            loop.call(SetGoal(x=sc.mission.start[0] + 1.0, y=sc.mission.start[1], psi=sc.mission.start[2]))
            wait_until(lambda: max(t["thrust"] for t in ts.state()["tugs"]) > 0.05, 5, what="thrust")
            gate = threading.Event()
            real_read = plant.read
            plant.read = lambda: (gate.wait(10), real_read())[1]
            wait_until(lambda: all(t["thrust"] == 0.0 for t in ts.state()["tugs"]), 3, interval=0.01,
                       what="zero thrust")
            # The zeros came from the console's fail-safe, before the tugs' own 1 s dead-man could trip.
            assert not any(t["deadman"] for t in ts.state()["tugs"])
            assert not wd.status().ok
            plant.read = real_read
            gate.set()
            wait_until(lambda: wd.status().ok, 5)
            wait_until(lambda: max(t["thrust"] for t in ts.state()["tugs"]) > 0.0, 5, what="thrust back")
        finally:
            wd.stop()
            loop.stop()
            plant.close()


@pytest.mark.hil
def test_link_deadman_zeroes_the_fleet_when_the_loop_stops_sending(tmp_path):
    from console.live.fleet import load_fleet
    from console.live.link import FleetLink

    f = write_fleet(tmp_path / "fleet.toml")
    with Tugsim(f["path"]) as ts:
        link = FleetLink(load_fleet(f["path"])).start()
        try:
            wait_until(lambda: all(s.link == "OK" for s in link.status()), 5)
            link.arm().result(5)
            t_end = time.monotonic() + 0.4
            while time.monotonic() < t_end:
                link.send_setpoints([2.0] * 6, force=True)
                time.sleep(0.05)
            assert ts.state()["tugs"][0]["thrust"] == pytest.approx(2.0)
            stopped = time.monotonic()
            wait_until(lambda: all(t["thrust"] == 0.0 for t in ts.state()["tugs"]), 2, interval=0.01)
            # Not before the console's dead-man delay; and the console's, not tugsim's own 1 s dead-man (below).
            assert time.monotonic() - stopped > 0.4
            n = link.zero_setpoints
            wait_until(lambda: link.zero_setpoints >= n + 5, 2, what="zeros keep coming at setpoint_hz")
            assert not any(t["deadman"] for t in ts.state()["tugs"])
            assert any("console dead-man" in e[2] for e in link.drain_events())
            link.send_setpoints([1.0] * 6, force=True)      # the loop is back: its setpoints win again
            wait_until(lambda: ts.state()["tugs"][0]["thrust"] == pytest.approx(1.0), 2)
        finally:
            link.close()


@pytest.mark.unit
def test_a_stuck_recording_writer_is_let_go_before_it_can_block_the_loop(monkeypatch):
    monkeypatch.setattr(recorder_mod, "FOLDER_CHECK_S", 0.0)

    class Stuck(FakeRecorder):
        def stats(self):
            return {"queued": 10_000}

    loop = _loop(recorder=Stuck())
    s = loop.step()
    s = loop.step()
    assert any(a.startswith("recording stopped: the recording's writer is stuck") for a in s.alarms), s.alarms
    assert loop.recorder is None
