"""Hardware in the loop on loopback: `tugsim` (a real process, MAVLink over UDP) and the console with its
MavlinkPlant (server.build(live=...), the REST API on uvicorn), optionally through MAVProxy as the router.

The mission is the tank-hil scenario (fleets/tank-hil-scenario.toml): the paper's tank barge and pumps, a 6.6 s
trapezoid, so each run takes seconds. "As in simulation": the barge's true pose (from tugsim) a fixed time after
the goal is within 5 cm of the headless Simulation of the same scenario at the same time.
"""

import math
import threading
import time

import numpy as np
import pytest
from live_harness import (
    TANK12,
    TANK_SCENARIO,
    Mavproxy,
    Tugsim,
    arm_all,
    free_udp_ports,
    mavproxy_path,
    running_live_console,
    wait_until,
    write_fleet,
)

from console.live.fleet import load_fleet
from console.recording import Recording
from engine import Simulation, load_scenario
from engine.scenario import Fault

pytestmark = pytest.mark.hil

GOAL = {"x": 2.6, "y": 3.3, "psi_deg": 10.0}
SETTLE_S = 3.0


def _sim_pose(fleet_path, elapsed: float, faults=()):
    fl = load_fleet(fleet_path)
    sc = fl.apply(load_scenario(TANK_SCENARIO)).with_(faults=tuple(faults))
    sim = Simulation(sc, duration=elapsed)
    sim.run()
    return sim.log.pose[sim.log.n - 1]


def _ready_and_armed(c, timeout=8.0):
    wait_until(lambda: (s := c.get("/api/state").json())["live"] is not None and s["live"]["tracker_ok"]
               and all(t["link"] == "OK" for t in s["tugs"]), timeout, what="links and tracker up")
    arm_all(c)
    wait_until(lambda: c.get("/api/state").json()["closure"]["ok"], 10, what="closure once armed")


def _goal(c, loop):
    r = c.post("/api/goal", json=GOAL)
    assert r.status_code == 200, r.text
    return loop.snapshot.t, r.json()


class FirstSnapshot:
    """Watches the loop's snapshots (every 2 ms) and records the first one that satisfies pred, with the
    CLOCK_MONOTONIC time it was seen (tugsim's kill time is on the same clock)."""

    def __init__(self, loop, pred):
        self.loop, self.pred, self.hit = loop, pred, None
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self):
        t0 = time.monotonic()
        while self.hit is None and time.monotonic() - t0 < 5:
            s = self.loop.snapshot
            if self.pred(s):
                self.hit = (time.monotonic(), s)
                return
            time.sleep(0.002)

    def wait(self):
        self._th.join(6)
        assert self.hit is not None, "never happened"
        return self.hit


def _assert_goal_as_simulated(ts, loop, fleet_path, t_goal, plan, faults=()):
    elapsed = plan["duration_s"] + SETTLE_S
    wait_until(lambda: loop.snapshot.t >= t_goal + elapsed, elapsed + 5, interval=0.005)
    truth = np.array(ts.state()["pose"])
    ref = _sim_pose(fleet_path, elapsed, faults)
    gap = math.hypot(*(truth[:2] - ref[:2]))
    err = math.hypot(truth[0] - GOAL["x"], truth[1] - GOAL["y"])
    ref_err = math.hypot(ref[0] - GOAL["x"], ref[1] - GOAL["y"])
    assert gap < 0.05, (truth, ref)
    assert err < ref_err + 0.05 and abs(math.degrees(truth[2]) - GOAL["psi_deg"]) < 3.0, (truth, ref)
    return truth, gap


def _kill_and_detect(ts, loop, index):
    watch = FirstSnapshot(loop, lambda s: s.tugs[index].link == "LOST")
    killed = ts.kill(index + 1)
    seen, snap = watch.wait()
    assert seen - killed < 1.0, f"LOST detected {seen - killed:.3f} s after the kill"
    t = snap.tugs[index]
    assert not t.available and t.thrust == 0.0            # this very tick's allocation excludes it
    return seen - killed, snap


def test_six_tugs_goal_as_simulated_then_loss_safe_state_then_accept(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (svc, c, _):
        loop = svc.loop
        _ready_and_armed(c)
        s = c.get("/api/state").json()
        assert s["plant"] == "live" and s["mode"] == "hold" and s["tugs"][0]["system_id"] == 1
        t_goal, plan = _goal(c, loop)
        truth, gap = _assert_goal_as_simulated(ts, loop, f["path"], t_goal, plan)

        # The paper's layout has no redundancy: one loss leaves no closure -> the safe state.
        dt, snap = _kill_and_detect(ts, loop, 1)
        assert snap.mode == "safe" and not snap.closure
        # System 2 was killed: it is tug 2 everywhere (its system id), named beside it.
        assert any(a.startswith("SAFE STATE") for a in snap.alarms) and "tug(s) LOST: 2 (tug-2)" in snap.alarms
        r = c.post("/api/goal", json={"x": 3.0, "y": 3.0, "psi_deg": 0.0})
        assert r.status_code == 409 and "safe state" in r.json()["error"]
        r = c.post("/api/tugs/2/accept")
        assert r.status_code == 409 and r.json()["error"].startswith("tug 2 (tug-2) is LOST"), r.text  # still LOST
        time.sleep(1.0)
        held = np.array(ts.state()["pose"])
        assert math.hypot(*(held[:2] - truth[:2])) < 0.05                # held with what remains

        # It comes back: link OK, but out of the allocation until the operator accepts it (and it is re-armed).
        ts.restart(2)
        wait_until(lambda: (t := c.get("/api/state").json()["tugs"][1])["link"] == "OK" and not t["accepted"], 3)
        s = c.get("/api/state").json()
        assert not s["tugs"][1]["available"] and s["mode"] == "safe"
        assert "tug(s) back, waiting for acceptance: 2 (tug-2)" in s["alarms"]
        r = c.post("/api/tugs/2/accept")
        assert r.status_code == 200 and r.json()["accepted"] and r.json()["arm"]["result"] == "ACCEPTED", r.text
        assert r.json()["id"] == 2 and r.json()["arm"]["id"] == 2 and r.json()["arm"]["system_id"] == 2
        s = wait_until(lambda: (st := c.get("/api/state").json())["closure"]["ok"] and st, 3)
        assert s["tugs"][1]["available"] and s["mode"] == "hold" and not s["live"]["safe"]
        assert not any(a.startswith("SAFE STATE") for a in s["alarms"])
        assert c.post("/api/goal", json={"x": 2.6, "y": 3.2, "psi_deg": 10.0}).status_code == 200
        kinds = [e["message"] for e in s["events"]]
        assert any("LOST" in m for m in kinds) and any("SAFE STATE" in m for m in kinds)
        assert any("accepted back" in m for m in kinds)
        assert any(m.startswith("tug 2 (tug-2, system 2) LOST") for m in kinds), kinds
        assert any(m.startswith("tug 2 (tug-2) accepted back") for m in kinds), kinds
        rec_path = svc.recorder.path
    rec = Recording.open(rec_path)
    a = rec.control_arrays()
    assert "link" in a and (a["link"][:, 1] == "LOST").any() and a["link"][-1, 1] == "OK"
    assert rec.config["mode"] == "serve-live" and rec.tug_ids() == [1, 2, 3, 4, 5, 6]   # column 1 is tug 2
    msgs = [e["message"] for e in rec.events()]
    assert any("Arming motors" in m for m in msgs)                       # STATUSTEXT reaches /events
    print(f"six tugs: live vs simulated {gap * 100:.2f} cm; loss detected in {dt * 1000:.0f} ms")


def test_twelve_redundant_signed_tugs_keep_going_after_a_loss(tmp_path):
    key = tmp_path / "fleet.key"
    key.write_text("5a" * 32)
    f = write_fleet(tmp_path / "fleet.toml", layout=TANK12, key_file=key)
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (svc, c, _):
        loop = svc.loop
        _ready_and_armed(c)
        t_goal, plan = _goal(c, loop)
        wait_until(lambda: loop.snapshot.t >= t_goal + 2.0, 5, interval=0.005)
        t_kill = loop.snapshot.t - t_goal
        dt, snap = _kill_and_detect(ts, loop, 4)
        assert snap.closure and snap.mode == "track" and not any(a.startswith("SAFE") for a in snap.alarms)
        _truth, gap = _assert_goal_as_simulated(ts, loop, f["path"], t_goal, plan,
                                               faults=[Fault(4, t_kill + dt)])
        s = c.get("/api/state").json()
        assert s["mode"] in ("track", "on_station") and s["tugs"][4]["link"] == "LOST" and s["closure"]["ok"]
        assert s["live"]["signing"]["accepted"] > 500 and s["live"]["signing"]["rejected_total"] == 0
        assert all(sum(t["rejected"].values()) == 0 for t in ts.state()["tugs"])
    print(f"twelve tugs: live vs simulated (same loss) {gap * 100:.2f} cm; loss detected in {dt * 1000:.0f} ms")


def test_through_mavproxy(tmp_path):
    if mavproxy_path() is None:
        pytest.fail("MAVProxy is not installed: pip install pymavlink pyserial && pip install --no-deps MAVProxy")
    console_port, master_port = free_udp_ports(2)
    key = tmp_path / "fleet.key"
    key.write_text("c3" * 32)   # signed end to end: MAVProxy forwards the frames as they are
    f = write_fleet(tmp_path / "fleet.toml", router=(console_port, master_port), key_file=key)
    with Mavproxy(master_port, console_port, cwd=tmp_path) as mp, Tugsim(f["path"]) as ts, \
            running_live_console(f["path"], tmp_path) as (svc, c, _):
        loop = svc.loop
        try:
            _ready_and_armed(c, timeout=20.0)   # MAVProxy takes a moment to start
        except AssertionError:
            raise AssertionError("no link through MAVProxy:\n" + "\n".join(mp.lines[-20:])) from None
        eps = c.get("/api/state").json()["live"]["endpoints"]
        assert list(eps) == [f"udpin:127.0.0.1:{console_port}"]            # one router link for everything
        t_goal, plan = _goal(c, loop)
        _truth, gap = _assert_goal_as_simulated(ts, loop, f["path"], t_goal, plan)
        dt, snap = _kill_and_detect(ts, loop, 3)
        assert snap.mode == "safe" and not snap.closure
        sig = c.get("/api/state").json()["live"]["signing"]
        assert sig["accepted"] > 500 and sig["rejected_total"] == 0, sig
    print(f"through MAVProxy: live vs simulated {gap * 100:.2f} cm; loss detected in {dt * 1000:.0f} ms")


def test_frozen_tracker_zero_thrust_then_hold(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml")
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (svc, c, _):
        loop = svc.loop
        _ready_and_armed(c)
        _goal(c, loop)
        time.sleep(1.5)
        watch = FirstSnapshot(loop, lambda s: any(a.startswith("tracker") for a in s.alarms))
        frozen = ts.post("/tracker/freeze")["mono"]
        seen, snap = watch.wait()
        assert seen - frozen < 1.0 and all(t.thrust == 0.0 for t in snap.tugs)
        assert c.post("/api/goal", json=GOAL).status_code == 409
        time.sleep(0.3)
        assert all(t["command"] == 0.0 for t in ts.state()["tugs"])          # the tugs got zero setpoints
        ts.post("/tracker/unfreeze")
        s = wait_until(lambda: (st := c.get("/api/state").json())["live"]["tracker_ok"] and st, 2)
        assert s["mode"] == "hold" and not any(a.startswith("tracker") for a in s["alarms"])
        assert any("pose fresh again" in e["message"] for e in s["events"])
        assert c.post("/api/goal", json=GOAL).status_code == 200
