"""Issue 12, item 1: one identity per tug, end to end against real processes (`tugsim` and the console with its
MavlinkPlant and REST API on uvicorn).

A live tug's id is its MAVLink system id: the number in the fleet file, tugsim's endpoints (/tugs/{id}/kill)
and the console's (REST paths, /api/state, events, alarms, the recording). The fleet here numbers its systems
out of layout order, so an id that were the layout index (or index + 1) would name, and accept, another tug.
"""

import time

import pytest
from live_harness import TANK6, Tugsim, arm_all, running_live_console, wait_until, write_fleet

from console.recording import Recording

pytestmark = pytest.mark.hil

SYSIDS = [5, 7, 9, 2, 11, 13]       # system 2 is the fourth tug: index 3
LOST_I = SYSIDS.index(2)


def _state(c):
    return c.get("/api/state").json()


def test_kill_system_2_names_tug_2_and_accepting_tug_2_returns_it(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml", layout=[dict(c, system_id=s) for c, s in zip(TANK6, SYSIDS)])
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (svc, c, _):
        s = wait_until(lambda: (st := _state(c))["live"] is not None and st["live"]["tracker_ok"]
                       and all(t["link"] == "OK" for t in st["tugs"]) and st, 10, what="links and tracker up")
        assert [t["id"] for t in s["tugs"]] == SYSIDS == [t["system_id"] for t in s["tugs"]]
        assert [t["name"] for t in s["tugs"]] == [f"tug-{i}" for i in SYSIDS]
        assert [t["id"] for t in ts.state()["tugs"]] == SYSIDS                 # tugsim: the same ids
        r = arm_all(c)
        assert [(t["id"], t["name"], t["result"]) for t in r.json()["tugs"]] == [
            (i, f"tug-{i}", "ACCEPTED") for i in SYSIDS]
        wait_until(lambda: _state(c)["closure"]["ok"], 10, what="closure once armed")
        assert c.get("/api/tugs/2").json()["system_id"] == 2
        assert c.get("/api/tugs/0").status_code == 404 and c.get("/api/tugs/4").status_code == 404  # no index

        # Kill system 2: the event, the alarm and the state name tug 2 (tug-2, system 2).
        ts.kill(2)
        s = wait_until(lambda: (st := _state(c))["tugs"][LOST_I]["link"] == "LOST" and st, 10, what="tug 2 LOST")
        msgs = [e["message"] for e in s["events"]]
        assert any(m.startswith("tug 2 (tug-2, system 2) LOST: no heartbeat for ") for m in msgs), msgs
        assert "tug(s) LOST: 2 (tug-2)" in s["alarms"], s["alarms"]
        assert any(m.startswith("SAFE STATE: tug(s) 2 (tug-2) lost") for m in msgs), msgs
        t2 = c.get("/api/tugs/2").json()
        assert t2["link"] == "LOST" and not t2["available"] and not t2["accepted"] and t2["name"] == "tug-2"
        assert [t["available"] for t in s["tugs"]] == [i != LOST_I for i in range(6)]
        r = c.post("/api/tugs/2/accept")
        assert r.status_code == 409 and r.json()["error"] == (
            "tug 2 (tug-2) is LOST: it can be accepted once its link is back"), r.text

        # It boots again: link OK, out of the allocation until the operator accepts tug 2.
        ts.restart(2)
        s = wait_until(lambda: (st := _state(c))["tugs"][LOST_I]["link"] == "OK" and st, 5, what="tug 2 heard")
        assert "tug(s) back, waiting for acceptance: 2 (tug-2)" in s["alarms"], s["alarms"]
        msgs = [e["message"] for e in s["events"]]
        assert any("POST /api/tugs/2/accept" in m for m in msgs), msgs
        assert not s["tugs"][LOST_I]["available"] and s["mode"] == "safe"
        # Accepting another id changes nothing for tug 2 (nothing to accept there).
        r = c.post("/api/tugs/9/accept")
        assert r.status_code == 200 and r.json()["changed"] is False and r.json()["id"] == 9
        assert not _state(c)["tugs"][LOST_I]["accepted"]

        r = c.post("/api/tugs/2/accept")
        assert r.status_code == 200, r.text
        d = r.json()
        assert (d["id"], d["name"], d["accepted"], d["changed"]) == (2, "tug-2", True, True), d
        assert (d["arm"]["id"], d["arm"]["system_id"], d["arm"]["result"]) == (2, 2, "ACCEPTED"), d
        s = wait_until(lambda: (st := _state(c))["closure"]["ok"] and st, 10, what="closure back")
        # The right tug returned to the allocation: system 2, and every other tug is as it was.
        assert [(t["id"], t["available"], t["accepted"]) for t in s["tugs"]] == [(i, True, True) for i in SYSIDS]
        assert s["mode"] == "hold" and not any(a.startswith("tug(s)") for a in s["alarms"]), s["alarms"]
        assert next(t for t in ts.state()["tugs"] if t["system_id"] == 2)["armed"]   # re-armed: the right vessel
        msgs = [e["message"] for e in s["events"]]
        assert any(m.startswith("tug 2 (tug-2) accepted back") for m in msgs), msgs
        assert c.post("/api/goal", json={"x": 2.6, "y": 3.2, "psi_deg": 10.0}).status_code == 200
        time.sleep(1.2)   # the recording is flushed every second
        rec_path = svc.recorder.path

    # The recording says which id each per-tick column is: the system ids, in layout order.
    rec = Recording.open(rec_path)
    assert rec.config["tugs"]["ids"] == SYSIDS and rec.config["tugs"]["system_ids"] == SYSIDS
    assert rec.config["tugs"]["names"] == [f"tug-{i}" for i in SYSIDS]
    assert rec.tug_ids() == SYSIDS
    a = rec.control_arrays()
    assert (a["link"][:, LOST_I] == "LOST").any() and a["link"][-1, LOST_I] == "OK"
    assert all(a["link"][-1, i] == "OK" for i in range(6))
    msgs = [e["message"] for e in rec.events()]
    assert any(m.startswith("tug 2 (tug-2, system 2) LOST") for m in msgs)
