"""A 4-leg route in a running console (real uvicorn, the loop's thread, recording on): refusals naming the leg,
pause, resume, skip, done; the events and the /route channel read back from the MCAP file (issue 21 item 4)."""

import math
from importlib import resources

import pytest
from serverutil import HARBOUR, running_console, wait_until

from console.loop.clock import WallClock
from console.recording.reader import Recording

pytestmark = pytest.mark.process

def harbour(tmp_path):
    """paper-sim, quicker on its feet (short legs take seconds), with an area and a quay."""
    text = (resources.files("engine") / "scenarios" / "paper-sim.toml").read_text()
    text = text.replace("max_acceleration = [0.1, 0.1, 0.0175]", "max_acceleration = [0.5, 0.5, 0.2]")
    text = text.replace("max_velocity = [1.0, 1.0, 0.1]", "max_velocity = [1.0, 1.0, 0.5]")
    p = tmp_path / "fast-harbour.toml"
    p.write_text(text + HARBOUR)
    return p


def test_four_leg_route_with_pause_resume_skip_events_and_recording(tmp_path):
    path = harbour(tmp_path)
    # 10x real time: the route (17 s of sim) in under 2 s; pause and skip still land within their legs (a command
    # is a few ms of wall time, tens of sim ms), and the sim's numbers do not depend on the clock's pace.
    with running_console(tmp_path, scenario=str(path), rate_hz=50, clock=WallClock(speed=10)) as (_svc, c, _base):
        assert c.get("/api/route").json()["state"] is None
        # Refused whole, naming the first failing leg and why: leg 2 runs through the quay; leg 1 off the area.
        r = c.post("/api/route", json={"waypoints": [{"x": 2.0, "y": -6.0}, {"x": 9.0, "y": -6.0}]})
        assert r.status_code == 422 and r.json()["error"].startswith("leg 2 ") and "quay" in r.json()["error"]
        r = c.post("/api/route", json={"waypoints": [{"x": 19.9, "y": 0.0}]})
        assert r.status_code == 422 and r.json()["error"].startswith("leg 1 ") and "operating area" in r.json()["error"]
        r = c.post("/api/route", json={"waypoints": [{"x": 1.0, "y": 0.0, "speed_mps": -1}]})
        assert r.status_code == 422 and "speed_mps" in r.json()["error"]
        assert c.get("/api/route").json()["state"] is None and c.get("/api/state").json()["mode"] == "hold"
        wps = [{"x": 2.0, "y": 0.0, "psi_deg": 0.0, "hold_s": 0.5}, {"x": 2.0, "y": 2.0, "speed_mps": 0.5},
               {"x": 0.0, "y": 2.0, "psi_deg": 20.0}, {"x": 0.0, "y": 0.0, "psi_deg": 0.0}]
        r = c.post("/api/route", json={"waypoints": wps, "name": "square"})
        assert r.status_code == 200, r.text
        body = r.json()
        assert [g["length_m"] for g in body["legs"]] == pytest.approx([2.0, 2.0, 2.0, 2.0])
        assert body["legs"][1]["from"] == pytest.approx({"x": 2.0, "y": 0.0, "psi_deg": 0.0})
        assert body["eta_s"] == pytest.approx(sum(g["duration_s"] for g in body["legs"]) + 0.5)
        assert body["legs"][1]["duration_s"] > body["legs"][0]["duration_s"]   # its 0.5 m/s limit
        g = c.get("/api/route").json()
        assert g["state"] == "running" and g["leg"] == 1 and len(g["legs"]) == 4 and g["name"] == "square"
        assert 0 < g["distance_to_go_m"] <= 8.0 + 1e-6 and g["eta_s"] > 0
        # Pause on leg 1, then resume onto it.
        wait_until(lambda: c.get("/api/state").json()["t"] > 1.0, timeout=20)
        p = c.post("/api/route/pause")
        assert p.status_code == 200 and p.json()["state"] == "paused"
        assert c.get("/api/state").json()["mode"] == "hold"
        assert c.post("/api/route/pause").json()["state"] == "paused"
        r = c.post("/api/route/resume")
        assert r.status_code == 200 and r.json()["state"] == "running" and r.json()["leg"] == 1
        assert c.post("/api/route/resume").status_code == 409
        # Leg 1 done, its hold, then leg 2: skip it (to waypoint 3).
        wait_until(lambda: c.get("/api/route").json()["leg"] == 2, timeout=40, what="leg 2")
        s = c.post("/api/route/skip")
        assert s.status_code == 200 and s.json()["leg"] == 3 and s.json()["state"] == "running"
        st = c.get("/api/state").json()
        assert st["mode"] == "track" and st["goal"][:2] == pytest.approx([0.0, 2.0])
        wait_until(lambda: c.get("/api/route").json()["state"] == "done", timeout=60, what="route done")
        done = c.get("/api/route").json()
        assert done["leg"] == 4 and done["distance_to_go_m"] == 0.0 and done["eta_s"] == 0.0
        wait_until(lambda: math.hypot(*c.get("/api/state").json()["pose"][:2]) < 0.3, timeout=20)
        assert c.post("/api/route/skip").status_code == 409
        assert c.delete("/api/route").status_code == 409
        texts = [e["message"] for e in c.get("/api/state").json()["events"] if e["kind"] == "route"]
        for word in ("of 4 legs", "paused", "resumed", "skipped to leg 3", "leg 4 of 4", "done"):
            assert any(word in t for t in texts), (word, texts)
        # A second route, aborted.
        assert c.post("/api/route", json={"waypoints": [{"x": 1.0, "y": 1.0}]}).status_code == 200
        a = c.delete("/api/route")
        assert a.status_code == 200 and a.json()["state"] == "aborted"
        assert c.get("/api/state").json()["mode"] == "hold"
        files = sorted((tmp_path / "recordings").glob("*.mcap"))
    rec = Recording.open(files[-1])
    msgs = [m for _, m in rec.messages("/route")]
    changes = [m["change"] for m in msgs]
    assert changes[:3] == ["loaded", "paused", "resumed"]
    for ch in ("holding", "leg", "skipped", "done", "aborted"):
        assert ch in changes, changes
    assert msgs[0]["name"] == "square" and len(msgs[0]["legs"]) == 4 and msgs[changes.index("done")]["state"] == "done"
    assert any(e["kind"] == "route" and "skipped" in e["message"] for e in rec.events())
    # /route_lines draws each change for Foxglove: the square's line strip while under way, a deletion at the end.
    lines = [m for _, m in rec.messages("/route_lines")]
    assert len(lines) == len(msgs)
    first = next(ln for ln, m in zip(lines, msgs) if m.get("name") == "square")
    pts = [(p["x"], p["y"]) for p in first["entities"][0]["lines"][0]["points"]]
    assert len(pts) == 5 and pts[1:] == [(g["to"]["x"], g["to"]["y"]) for g in msgs[0]["legs"]]
    assert lines[changes.index("done")]["deletions"][0]["id"] == "route"
    # report: every leg flown of the square, on its track line (the pause split leg 1; it is one row).
    from console.recording.report import write_report
    summ = write_report(files[-1], tmp_path / "report")
    legs = [(g["route"], g["leg"]) for g in summ["route_legs"]]
    assert legs[:4] == [("square", 1), ("square", 2), ("square", 3), ("square", 4)], legs
    peak = [g["peak_cross_track_m"] for g in summ["route_legs"][:4]]
    # Legs 1, 2 and 4 on their lines; leg 3 was flown from where the skip left the barge (mid leg 2), so off
    # its planned line wp2 -> wp3, which the report says.
    assert peak[0] < 0.1 and peak[1] < 0.1 and peak[3] < 0.1 and peak[2] > 0.2, peak
    assert "Route legs flown" in (tmp_path / "report" / "summary.md").read_text()
    # Replay: the route in force at each instant comes with the recorded state (the viewer draws it).
    from console.viewer.replay import ReplaySource
    src = ReplaySource(files[-1])
    mid2 = next(g for g in summ["route_legs"] if g["leg"] == 2)
    st = src.state_at(0.5 * (mid2["t_s"] + mid2["until_s"])).route
    assert st["name"] == "square" and st["leg"] == 2 and st["state"] == "running" and len(st["legs"]) == 4, st
    assert src.state_at(src.end_s).route["state"] == "aborted"


def test_ctl_route_and_the_client(tmp_path):
    import json
    import os
    import subprocess
    import sys

    from serverutil import REPO, TOKEN

    from console.client import Console, ConsoleError

    path = harbour(tmp_path)
    with running_console(tmp_path, scenario=str(path), rate_hz=50, record=False) as (_svc, _c, base):
        env = {k: v for k, v in os.environ.items() if k != "TUGSWARM_TOKEN"} | {"TUGSWARM_TOKEN": TOKEN,
                                                                                "PYTHONPATH": str(REPO)}

        def ctl(*args):
            r = subprocess.run([sys.executable, "-m", "console.client.ctl", "--url", base, *args, "--station", "tow"],
                               env=env, capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
            return r.returncode, r.stdout, r.stderr

        f = tmp_path / "tow.json"
        f.write_text(json.dumps({"name": "tow", "waypoints": [{"x": 8.0, "y": 0.0}, {"x": 8.0, "y": 8.0},
                                                              {"x": 0.0, "y": 8.0}]}))
        rc, out, err = ctl("route", "load", str(f))
        assert rc == 0, err
        assert "route 'tow': running, leg 1 of 3" in out and "leg 2: (8, 0) -> (8, 8) m, 8.0 m" in out
        rc, out, err = ctl("route", "pause")
        assert rc == 0 and "paused" in out, err
        rc, out, err = ctl("route", "status", "--json")
        assert rc == 0 and json.loads(out)["state"] == "paused"
        rc, out, err = ctl("route", "resume")
        assert rc == 0 and "route 'tow': running, leg " in out
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps([{"x": 1.0, "y": 1.0}, {"x": 19.9, "y": 1.0}]))
        rc, out, err = ctl("route", "load", str(bad))
        assert rc == 1 and "422" in err and "leg 2" in err and "operating area" in err
        rc, out, err = ctl("route", "load")
        assert rc == 2 and "FILE.json" in err
        with Console(base, token=TOKEN, station="tow") as k:
            assert k.route().state == "running" and k.route().name == "tow"
            leg = k.route().leg
            assert k.route_control("skip").leg == leg + 1
            assert k.route_control("abort").state == "aborted"
            with pytest.raises(ConsoleError) as e:
                k.route([{"x": 1.0, "y": 19.9}])
            assert e.value.status == 422 and "leg 1" in e.value.error
            r = k.route([{"x": 1.0, "y": 1.0, "hold_s": 1.0}], name="short")
            assert r.state == "running" and r.legs[0]["hold_s"] == 1.0 and r.eta_s > 1.0
            assert k.route_plan(9.0, -6.0)["waypoints"][-1]["x"] == 9.0
