"""Issue 14 item 3, the live half of re-grasp, end to end against real processes: tugsim and the console with
its MavlinkPlant and REST API on uvicorn, over loopback UDP.

A tug is killed mid-mission; the remaining five have no force closure; the console proposes a re-grasp (the
plan engine.plan_regrasp gives for the same layout, computed here independently), the station in command accepts
it (another station is refused), every moving tug is sent its station (SET_POSITION_TARGET_LOCAL_NED) and pushes
nothing while tugsim moves it along the hull at the fleet's tug_speed, the barge holds with what remains, and once
tugsim reports each tug on station (LOCAL_POSITION_NED) the mission resumes with the new layout and reaches the goal.
"""

import math
import time

import numpy as np
import pytest
from live_harness import TANK6, Tugsim, arm_all, running_live_console, wait_until, write_fleet

from console.live.fleet import load_fleet
from engine import load_scenario, plan_regrasp

pytestmark = pytest.mark.hil

KILL = 4          # system 4: the fourth tug (index 3), the only one pushing toward +x
SPEED = 0.25      # m/s along the hull


def _state(c, **kw):
    return c.get("/api/state", **kw).json()


def test_killed_tug_regrasp_accepted_tugsim_transits_mission_resumes(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml", layout=TANK6, console={"tug_speed": SPEED})
    fleet = load_fleet(f["path"])
    sc = load_scenario(fleet.scenario)
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (_svc, c, _):
        wait_until(lambda: (st := _state(c))["live"] is not None and st["live"]["tracker_ok"]
                   and all(t["link"] == "OK" for t in st["tugs"]), 10, what="links and tracker up")
        arm_all(c, 30)
        wait_until(lambda: _state(c)["closure"]["ok"], 10, what="closure once armed")
        s0 = _state(c)
        goal = (s0["pose"][0] + 0.5, s0["pose"][1] + 0.3, 10.0)
        r = c.post("/api/goal", json={"x": goal[0], "y": goal[1], "psi_deg": goal[2]})
        assert r.status_code == 200, r.text
        wait_until(lambda: math.hypot(*(np.subtract(_state(c)["pose"][:2], s0["pose"][:2]))) > 0.05, 10,
                   what="the barge under way")
        before = _state(c)
        ts.kill(KILL)

        # The proposal: an alarm, an event, GET /api/regrasp; the plan is engine.plan_regrasp's for this layout.
        # (a deadline: the loss is detected within a second; the plan is a worker's job beside the loop)
        rg = wait_until(lambda: (g := c.get("/api/regrasp").json())["state"] == "proposed" and g, 20,
                        what="re-grasp proposed")
        s = _state(c)
        assert s["mode"] == "safe" and any(a.startswith("re-grasp proposed after losing tug(s) 4") for a in s["alarms"])
        assert any(e["message"].startswith(f"re-grasp {rg['id']} proposed (no force closure") for e in s["events"])
        layout = fleet.layout(sc.hull)
        mask = np.array([t["id"] != KILL for t in before["tugs"]])
        ref = plan_regrasp(sc.hull, layout, mask, speed=SPEED, seed=sc.sensor.seed)
        assert [g["id"] for g in rg["tugs"]] == [before["tugs"][i]["id"] for i in ref.tugs] == [1, 2, 3, 5, 6]
        moving = [g["id"] for g in rg["tugs"] if g["moving"]]
        # movers: a transit along the hull, or a contact the plan puts on the hull's outline (this fleet's tank
        # contacts are the paper's polar ones: some lie off the yard-patrol hull)
        want_moving = [before["tugs"][i]["id"] for j, i in enumerate(ref.tugs) if abs(ref.d[j]) > 1e-9 or math.hypot(
            ref.points[j][0] - before["tugs"][i]["x"], ref.points[j][1] - before["tugs"][i]["y"]) > 1e-6]
        assert moving == want_moving and any(abs(g["d_m"]) > 0.05 for g in rg["tugs"])
        for g, p, i in zip(rg["tugs"], ref.points, ref.tugs):   # movers to the plan's stations; the rest stay
            want = p if g["moving"] else (before["tugs"][i]["x"], before["tugs"][i]["y"])
            np.testing.assert_allclose([g["x"], g["y"]], want, atol=1e-9)
        assert rg["capability_before_n"] == 0.0 and rg["capability_after_n"] > 0.9 * ref.capability_after > 0
        assert moving and KILL not in moving

        # Only the station in command accepts; goals wait for the re-grasp.
        cred = c.post("/api/session", json={"station": "other", "credential": True}).json()["credential"]
        r = c.post("/api/regrasp/accept", json={"plan": rg["id"]}, headers={"Authorization": f"Bearer {cred}"})
        assert r.status_code == 409 and "in command" in r.json()["error"]
        r = c.post("/api/regrasp/accept", json={"plan": rg["id"]})
        assert r.status_code == 200 and r.json()["state"] == "moving", r.text

        # In transit: tugsim moves them (pushing nothing), the console keeps them out of the allocation.
        far = [g["id"] for g in rg["tugs"] if abs(g["d_m"]) > 0.05]     # the others get there at once
        ts_state = wait_until(lambda: (st := ts.state()) and all(
            t["transit"] is not None for t in st["tugs"] if t["id"] in far) and st, 3, what="tugsim transits")
        for t in ts_state["tugs"]:
            if t["id"] in far:
                assert t["thrust"] == 0.0 and t["counters"]["stations"] >= 1
        s = _state(c)
        assert s["regrasp"]["state"] == "moving"
        assert all(not t["available"] and t["thrust"] == 0.0 for t in s["tugs"] if t["id"] in far)
        assert c.post("/api/goal", json={"x": 1.0, "y": 1.0}).status_code == 409
        # progress is reported on the way
        wait_until(lambda: any(0.0 < g["progress"] < 1.0 for g in _state(c)["regrasp"]["tugs"] if g["moving"]), 5,
                   interval=0.02, what="progress reported")

        # Done: tugsim has the tugs on their stations; the console's layout is the plan's; the mission resumes.
        longest = max(abs(g["d_m"]) for g in rg["tugs"]) / SPEED
        s = wait_until(lambda: (st := _state(c))["regrasp"]["state"] == "done" and st, longest + 10,
                       what="re-grasp done")
        ts_state = ts.state()
        for g in rg["tugs"]:
            t = next(t for t in ts_state["tugs"] if t["id"] == g["id"])
            tc = next(t for t in s["tugs"] if t["id"] == g["id"])
            assert t["transit"] is None and math.hypot(t["x"] - g["x"], t["y"] - g["y"]) < 1e-6
            assert (tc["x"], tc["y"]) == (g["x"], g["y"]) and tc["available"]
        assert s["closure"]["ok"] and s["mode"] == "track" and s["goal"][:2] == list(goal[:2])
        assert not any(a.startswith(("re-grasp", "SAFE STATE")) for a in s["alarms"]), s["alarms"]
        assert any("mission resumed" in e["message"] for e in s["events"])
        # the barge reaches the goal with the new layout
        plan = s["plan"]
        wait_until(lambda: math.hypot(*(np.subtract(_state(c)["pose"][:2], goal[:2]))) < 0.05,
                   plan["duration_s"] + 20, interval=0.1, what="goal reached after the re-grasp")


def test_suggested_layout_applied_live_moves_the_tugs(tmp_path):
    """A suggestion applied to a live fleet: the tugs go to the suggested stations along the hull (matched in
    their order around it), tugsim's physics push from there, the layout tolerates any single loss."""
    f = write_fleet(tmp_path / "fleet.toml", layout=TANK6, console={"tug_speed": 0.5})
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (_svc, c, _):
        wait_until(lambda: (st := _state(c))["live"] is not None and st["live"]["tracker_ok"]
                   and all(t["link"] == "OK" for t in st["tugs"]), 10, what="links and tracker up")
        arm_all(c, 30)
        wait_until(lambda: _state(c)["closure"]["ok"], 10, what="closure once armed")
        r = c.post("/api/placement/suggest")
        # The answer waits 10 s for the design job (beside two CPU burners it took longer: 504, the job goes on).
        assert r.status_code in (200, 504), r.text
        if r.status_code == 504:
            assert "still being designed" in r.json()["error"], r.text
        p = wait_until(lambda: c.get("/api/placement").json()["proposal"], timeout=120, what="the suggestion")
        assert p["tolerate"] == 1 and p["after"]["objective_n"] > 0 and p["applies"].startswith("by moving")
        r = c.post("/api/placement/apply", json={"proposal": p["id"]})
        assert r.status_code == 200 and r.json()["regrasp"]["state"] == "moving", r.text
        rg = _state(c)["regrasp"]
        assert rg["why"] == f"suggested layout {p['id']}"
        wait_until(lambda: any(t["transit"] is not None for t in ts.state()["tugs"]), 10, what="a transit")
        # the e-stop always wins: the transits stop where they are, and go on after the reset
        assert c.post("/api/estop").status_code == 200
        s = wait_until(lambda: (st := _state(c))["regrasp"]["state"] == "halted" and st, 10, what="re-grasp halted")
        assert any("halted by the e-stop" in a for a in s["alarms"])
        wait_until(lambda: all(t["transit"] is None for t in ts.state()["tugs"]), 10, what="tugsim tugs stopped")
        here = {t["id"]: (t["x"], t["y"]) for t in ts.state()["tugs"]}
        time.sleep(0.5)
        assert {t["id"]: (t["x"], t["y"]) for t in ts.state()["tugs"]} == here
        assert c.post("/api/estop/reset").status_code == 200
        wait_until(lambda: _state(c)["regrasp"]["state"] in ("moving", "done"), 10, what="re-grasp resumed")
        longest = max(abs(g["d_m"]) for g in rg["tugs"]) / 0.5
        s = wait_until(lambda: (st := _state(c))["regrasp"]["state"] == "done" and st, longest + 10,
                       what="tugs on the suggested stations")
        ghosts = sorted((round(g["x"], 6), round(g["y"], 6)) for g in p["tugs"])
        assert sorted((round(t["x"], 6), round(t["y"], 6)) for t in s["tugs"]) == ghosts
        assert sorted((round(t["x"], 6), round(t["y"], 6)) for t in ts.state()["tugs"]) == ghosts
        assert s["closure"]["ok"] and all(t["available"] for t in s["tugs"])
        assert s["mode"] == "hold" and any("re-grasp" in e["message"] and "holding" in e["message"]
                                           for e in s["events"])   # after an e-stop: hold, never resume alone
        # now a single loss leaves closure: no safe state; five tugs cannot tolerate another loss whatever their
        # layout (six at least), so no re-grasp is proposed either
        ts.kill(4)
        s = wait_until(lambda: (st := _state(c))["tugs"][3]["link"] == "LOST" and st, 10, what="tug 4 LOST")
        time.sleep(0.5)
        s = _state(c)
        assert s["closure"]["ok"] and s["mode"] != "safe" and s["regrasp"]["state"] == "done", s["regrasp"]
