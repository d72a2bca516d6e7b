"""The fleet link against tugsim over real loopback UDP: link state, arming with COMMAND_ACK and retries, both
setpoint profiles, STATUSTEXT, the tug-side dead-man, no commands to a LOST tug, the tracker messages."""

import math
import time

import pytest
from live_harness import TANK6, Tugsim, wait_until, write_fleet

from console.live.fleet import load_fleet
from console.live.link import FleetLink
from console.live.plant import MavlinkPlant
from console.live.wire import Endpoint
from console.live.wire import mavlink as M
from engine import load_scenario

pytestmark = pytest.mark.hil


@pytest.fixture
def fleet6(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")
    with Tugsim(f["path"]) as ts:
        link = FleetLink(load_fleet(f["path"])).start()
        try:
            wait_until(lambda: all(s.link == "OK" for s in link.status()), 5, what="links OK")
            yield link, ts, f
        finally:
            link.close()


def _events(link, needle):
    return [e for e in link.drain_events() if needle in e[2]]


def test_heartbeat_arm_setpoints_statustext(fleet6):
    link, ts, _ = fleet6
    st = link.status()
    assert all(s.seen and not s.armed and s.heartbeat_age_s < 0.5 and s.packet_loss == 0.0 for s in st)
    res = link.arm().result(5)["tugs"]
    assert [r["result"] for r in res] == ["ACCEPTED"] * 6 and all(r["attempts"] == 1 for r in res)
    wait_until(lambda: all(s.armed for s in link.status()), 2, what="armed in HEARTBEAT base_mode")
    assert all(s.last_ack == "ARM_DISARM ACCEPTED" and s.want_armed for s in link.status())
    u = [0.0, 1.0, 2.5, 5.0, 0.5, 4.0]
    for _ in range(5):
        link.send_setpoints(u, force=True)
        time.sleep(0.02)
    wait_until(lambda: all(abs(t["thrust"] - ui) < 1e-6 for t, ui in zip(ts.state()["tugs"], u)), 2,
               what="tugsim thrust = setpoint")
    time.sleep(0.1)
    ev = link.drain_events()
    assert sum("Arming motors" in e[2] and e[0] == "statustext" for e in ev) == 6
    assert all(s.setpoints >= 5 for s in link.status())
    # The stream is rate-limited to setpoint_hz (20 Hz) when not forced.
    n0 = link.status()[0].setpoints
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.5:
        link.send_setpoints(u)
        time.sleep(0.005)
    assert 8 <= link.status()[0].setpoints - n0 <= 12


def test_arm_retries_with_confirmation_then_denied(fleet6):
    link, ts, _ = fleet6
    # 350 ms each way: the first COMMAND_ACK arrives after the 0.3 s timeout, so the command is resent.
    ts.post("/faults", {"latency_ms": 350, "tugs": [2]})
    time.sleep(0.8)
    r = link.arm([1]).result(6)["tugs"][0]
    assert r["result"] == "ACCEPTED" and r["attempts"] >= 2, r
    assert ts.state()["tugs"][1]["counters"]["commands"] >= 2
    ts.post("/faults", {"latency_ms": 0, "tugs": [2]})
    ts.post("/tugs/3/refuse_arm", {"on": True})
    r = link.arm([2]).result(5)["tugs"][0]
    assert r["result"] == "DENIED" and r["attempts"] == 1 and "refused" in r["reason"]
    time.sleep(0.1)
    assert _events(link, "pre-arm") and not ts.state()["tugs"][2]["armed"]


def test_packet_drop_shows_as_packet_loss(fleet6):
    link, ts, _ = fleet6
    s0 = link.status()[4]
    ts.post("/faults", {"drop": 0.5, "tugs": [5]})
    time.sleep(3.2)
    st = link.status()
    got, lost = st[4].packets - s0.packets, st[4].packets_lost - s0.packets_lost
    assert 0.15 < lost / (got + lost) < 0.85 and st[4].packet_loss > 0.0, st[4]
    assert st[4].link in ("OK", "STALE") and all(s.packet_loss == 0.0 for i, s in enumerate(st) if i != 4)
    assert ts.state()["tugs"][4]["counters"]["dropped_out"] > 3


def test_kill_lost_within_a_second_no_commands_then_restart(fleet6):
    link, ts, _ = fleet6
    link.arm().result(5)
    killed = ts.kill(4)
    seen = wait_until(lambda: link.status()[3].link == "LOST" and time.monotonic(), 2, interval=0.002)
    assert seen - killed < 1.0, seen - killed
    assert link.status()[3].link == "LOST" and link.status()[2].link == "OK"
    n = link.status()[3].setpoints
    for _ in range(5):
        link.send_setpoints([1.0] * 6, force=True)
    assert link.status()[3].setpoints == n and link.setpoints_skipped_lost >= 5    # nothing to a LOST tug
    r = link.arm([3]).result(2)["tugs"][0]
    assert r["result"] == "SKIPPED" and "LOST" in r["reason"]
    ts.restart(4)
    wait_until(lambda: link.status()[3].link == "OK", 10, what="restarted tug heard again")
    assert not link.status()[3].armed                    # it booted disarmed
    assert _events(link, "booted")


def test_deadman_zeroes_thrust_without_setpoints_or_gcs_heartbeat(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")
    fl = load_fleet(f["path"])
    with Tugsim(f["path"]) as ts:
        link = FleetLink(fl, deadman_s=None).start()   # the console's own dead-man off: the tugs' is tested
        try:
            wait_until(lambda: all(s.link == "OK" for s in link.status()), 5)
            link.arm().result(5)
            t_end = time.monotonic() + 0.4
            while time.monotonic() < t_end:
                link.send_setpoints([2.0] * 6, force=True)
                time.sleep(0.05)
            assert ts.state()["tugs"][0]["thrust"] == pytest.approx(2.0)
            stopped = time.monotonic()                   # the console stops streaming (heartbeats go on)
            wait_until(lambda: ts.state()["tugs"][0]["thrust"] == 0.0, 2, interval=0.02)
            assert 0.9 < time.monotonic() - stopped < 1.6
            time.sleep(0.1)
            assert len(_events(link, "Dead-man: no setpoint")) == 6
        finally:
            link.close()
        # The keep-alive is the setpoint stream itself: setpoints from the console's system id without any GCS
        # heartbeat keep the thrust; the same stream from another system id (not the console) does not.
        for sysid, alive in ((255, True), (254, False)):
            ep = Endpoint(fl.tugs[0].endpoint, system_id=sysid, component_id=190).open()
            try:
                m = M.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [0.6] + [0.0] * 7)
                ep.send(M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
                t0 = time.monotonic()
                while time.monotonic() - t0 < 1.6:
                    ep.send(m)
                    ep.receive()
                    time.sleep(0.05)
                st = ts.state()["tugs"][0]
                assert st["armed"] and st["command"] == pytest.approx(0.6, abs=1e-6), st
                assert (st["thrust"] > 0.0 and not st["deadman"]) if alive else (st["thrust"] == 0.0 and st["deadman"])
            finally:
                ep.close()
            time.sleep(1.1)   # the tug's dead-man between the two


def test_rover_profile_manual_mode_manual_control_from_gcs_only(tmp_path):
    curve = [(0.0, 0.08), (1.0, 0.35), (2.5, 0.6), (5.0, 1.0)]
    f = write_fleet(tmp_path / "fleet.toml", profile="rover", thrust_curve=curve)
    fl = load_fleet(f["path"])
    with Tugsim(f["path"]) as ts:
        link = FleetLink(fl).start()
        try:
            wait_until(lambda: all(s.link == "OK" for s in link.status()), 5)
            assert all(s.mode == "HOLD" for s in link.status())      # a Rover boots in HOLD here
            res = link.arm().result(5)["tugs"]
            assert all(r["result"] == "ACCEPTED" for r in res)
            wait_until(lambda: all(s.mode == "MANUAL" and s.armed for s in link.status()), 2)
            u = [0.5, 1.0, 2.0, 2.5, 4.0, 5.0]
            for _ in range(5):
                link.send_setpoints(u, force=True)
                time.sleep(0.02)
            wait_until(lambda: ts.state()["tugs"][5]["thrust"] > 4.9, 2, what="rover thrust")
            st = ts.state()
            for t, ui in zip(st["tugs"], u):
                # z = round(1000 * command): the thrust comes back through the curve within 1/1000 of command
                assert t["thrust"] == pytest.approx(ui, abs=0.01) and t["mode"] == 0
                assert t["command"] == pytest.approx(round(1000 * fl.tugs[0].command(ui)) / 1000)
        finally:
            link.close()
        # MANUAL_CONTROL from another system id than the GCS's is ignored (MAV_GCS_SYSID).
        ep = Endpoint(fl.tugs[0].endpoint, system_id=254, component_id=190).open()
        try:
            before = ts.state()["tugs"][0]
            for _ in range(3):
                ep.send(M.MAVLink_manual_control_message(1, 0, 0, 1000, 0, 0))
                time.sleep(0.02)
            after = ts.state()["tugs"][0]
            assert after["counters"]["ignored_not_gcs"] == before["counters"]["ignored_not_gcs"] + 3
            assert after["command"] == before["command"]
        finally:
            ep.close()


@pytest.mark.parametrize("message", ["ODOMETRY", "ATT_POS_MOCAP"])
def test_tracker_messages_and_plant_velocity(tmp_path, message):
    sc = load_scenario("fleets/tank-hil-scenario.toml")
    f = write_fleet(tmp_path / "fleet.toml", tracker={"message": message, "velocity":
                                                      "tracker" if message == "ODOMETRY" else "estimate"})
    fl = load_fleet(f["path"])
    with Tugsim(f["path"], "--start", "2.0,3.0,30") as ts:
        plant = MavlinkPlant(fl, fl.apply(sc))
        try:
            wait_until(lambda: plant.link.tracker() is not None and plant.link.tracker().count > 20, 3)
            m = plant.read()
            assert m.tracker_ok and m.velocity is not None and all(math.isfinite(v) for v in m.velocity)
            assert m.pose[0] == pytest.approx(2.0, abs=0.01) and m.pose[1] == pytest.approx(3.0, abs=0.01)
            assert math.degrees(m.pose[2]) == pytest.approx(30.0, abs=1.0)
            assert (plant.link.tracker().velocity is None) == (message == "ATT_POS_MOCAP")
            assert len(m.tug_status) == 6 and m.live["tracker"]["message"] == message
            ts.post("/tracker/freeze")
            time.sleep(0.7)
            m = plant.read()
            assert not m.tracker_ok and m.tracker_age_s > 0.5
        finally:
            plant.close()
    assert len(TANK6) == 6


def test_link_benchmark_smoke():
    """benchmarks.link end to end (short): 32 tugs at 20 Hz, every link up and every setpoint measured. The
    figures are printed; the benchmark (`./dev bench link`) is where the CPU budget (10 % of a core) is measured,
    as a shared machine moves it by a few points. Here only a bound no noise reaches: a link that spins."""
    from benchmarks.link import run_bench_link
    r = run_bench_link(tugs=32, rate_hz=20.0, seconds=1.5)
    assert r["links_ok"] == 32 and r["latency_ms"]["n"] >= 32 * 20
    assert r["console_cpu_percent_of_one_core"] <= 50.0, r
    print(f"bench-link smoke: CPU {r['console_cpu_percent_of_one_core']} %, latency p50 "
          f"{r['latency_ms']['p50_ms']} ms p99 {r['latency_ms']['p99_ms']} ms")
