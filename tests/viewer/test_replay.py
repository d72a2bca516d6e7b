"""Replay in the operator scene: the drawn state is the recorded state at the scrubbed time."""

import time

import numpy as np
import pytest
from serverutil import wait_until
from viserclient import ViserTestClient, click

from console.recording import Recorder
from console.viewer.replay import ReplaySource
from console.viewer.scene import serve_replay
from engine import Simulation, load_scenario


def connect(scene, station="api"):
    """An authorized viewer client of the live scene (a one-time ticket for `station`) and its ClientView."""
    before = {v.client_id for v in scene.views()}
    c = ViserTestClient(f"ws://127.0.0.1:{scene.port}/?ticket={scene.issue_ticket(station)}").wait_connected()
    cv = wait_until(lambda: next((v for v in scene.views() if v.client_id not in before), None), timeout=20.0)
    return c, cv


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    p = tmp_path_factory.mktemp("rec") / "paper-sim.mcap"
    sc = load_scenario("paper-sim")
    sim = Simulation(sc, duration=30.0)
    rec = Recorder(p, sc.to_dict())
    L = sim.log
    sim.run(on_block=lambda a, b: rec.control_block(L.t[a:b], L.pose[a:b], L.pose_desired[a:b], L.velocity[a:b],
                                                    L.wrench_command[a:b], L.wrench_allocated[a:b], L.thrust[a:b],
                                                    L.drag_estimate[a:b]))
    rec.event(12.0, "tug 2 check", kind="goal")
    rec.close()
    return p, sim


def _expected(sim, t):
    k = int(np.searchsorted(sim.log.t[: sim.log.n], t + 1e-9) - 1)
    return sim.log.pose[k], sim.log.thrust[k]


@pytest.mark.process
def test_scrubbing_draws_recorded_pose_and_thrust(recording):
    p, sim = recording
    server, view, rp = serve_replay(str(p), port=0)
    try:
        for t in (0.0, 4.2, 12.0, 25.55, 29.99, 7.0):
            rp.seek(t)
            rp.draw_once()
            pose, thrust = _expected(sim, t)
            np.testing.assert_allclose(view.barge.position[:2], pose[:2], atol=1e-4)
            from console.viewer.scene import quat_yaw
            assert quat_yaw(view.barge.wxyz) == pytest.approx(pose[2], abs=1e-4)
            for i in range(6):
                # Bars are drawn in steps of 0.5 % of u_max; column i is tug i + 1 (ids are 1-based).
                assert view.bar_length(i + 1) == pytest.approx(thrust[i] / 50.0 * 0.35, abs=0.35 * 0.0025 + 1e-9)
        # Beyond the end clamps to the last tick.
        rp.seek(1e6)
        st = rp.draw_once()
        assert st.t == pytest.approx(30.0)
    finally:
        rp.stop()
        server.stop()


@pytest.mark.process
def test_play_at_speed_and_jump_to_event(recording):
    p, _ = recording
    server, _view, rp = serve_replay(str(p), port=0)
    try:
        rp.set_speed(10.0)
        rp.seek(0.0)
        t0 = time.monotonic()
        rp.toggle()
        wait_until(lambda: rp.t > 3.0, timeout=20.0, what="playback past 3 s")
        rp.toggle()
        wall = time.monotonic() - t0
        # Never faster than 10x (one extra update period of slack for the thread's first step); at 1x, 3 s of
        # sim time would need 3 s of wall time, well past what 10x takes.
        assert 3.0 < rp.t <= 10.0 * (wall + 1.0), (rp.t, wall)
        with pytest.raises(ValueError, match="speed must be"):
            rp.set_speed(50.0)
        assert "12.0 s [goal]" in rp.events_dd.options[0]
        rp.seek(rp._event_times[0])
        assert rp.draw_once().t == pytest.approx(12.0)
    finally:
        rp.stop()
        server.stop()


@pytest.mark.process
@pytest.mark.parametrize("frac", [0.1, 0.5, 0.9])
def test_cut_recording_replays(recording, tmp_path, frac):
    p, sim = recording
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * frac)])
    src = ReplaySource(cut)
    assert src.damaged and src.end_s < 30.0
    for t in np.linspace(0, 40, 9):
        s = src.state_at(float(t))
        pose, _ = _expected(sim, min(float(t), src.end_s))
        np.testing.assert_allclose(s.pose, pose, atol=1e-9)


@pytest.mark.browser
def test_replay_in_headless_browser(recording, page, artifacts):
    p, sim = recording
    server, _view, rp = serve_replay(str(p), port=0)
    try:
        rp.seek(20.0)
        rp.draw_once()
        page.goto(f"http://127.0.0.1:{server.get_port()}/")
        page.wait_for_function("() => window.__viserMutable != null && "
                               "window.__viserMutable.nodeRefFromName['/barge'] != null", timeout=20_000)
        pose, _ = _expected(sim, 20.0)

        def barge():
            xy = page.evaluate("() => { const n = window.__viserMutable.nodeRefFromName['/barge'];"
                               " return [n.position.x, n.position.y]; }")
            return xy if abs(xy[0] - pose[0]) < 1e-3 and abs(xy[1] - pose[1]) < 1e-3 else None

        assert wait_until(barge, timeout=10.0)
        # Scrub: the browser follows.
        rp.seek(5.0)
        pose, _ = _expected(sim, 5.0)
        assert wait_until(barge, timeout=10.0)
        page.screenshot(path=str(artifacts / "replay.png"))
    finally:
        rp.stop()
        server.stop()


@pytest.mark.process
def test_replay_in_the_live_console_over_rest(recording, tmp_path):
    import shutil

    from serverutil import running_console
    p, sim = recording
    with running_console(tmp_path, rate_hz=50, viewer=True) as (svc, c, _base):
        shutil.copy(p, tmp_path / "recordings" / "old.mcap")
        scene = svc.scene
        viewer, cv = connect(scene)
        try:
            r = c.post("/api/replay/old.mcap")
            assert r.status_code == 200, r.text
            assert r.json()["replaying"] == "old.mcap" and r.json()["end_s"] == pytest.approx(30.0)
            assert scene.replaying == {cv.client_id: "old.mcap"} and cv.replaying == "old.mcap"
            rp = cv.replayer
            rp.seek(15.0)
            rp.draw_once()
            pose, _ = _expected(sim, 15.0)
            np.testing.assert_allclose(cv.view.barge.position[:2], pose[:2], atol=1e-4)
            # Commands from the viewer are refused while replaying; the live loop runs on.
            t_live = svc.loop.snapshot.t
            fut = cv.submit_goal(1.0, 1.0, 0.0)
            with pytest.raises(Exception, match="replaying: press 'Back to live'"):
                fut.result(2)
            cv.end_replay()
            assert cv.replaying is None and scene.replaying == {}
            wait_until(lambda: svc.loop.snapshot.t > t_live + 0.2)
            wait_until(lambda: abs(cv.view.barge.position[0] - svc.loop.snapshot.pose[0]) < 1e-3, timeout=5)
            assert c.post("/api/replay/missing.mcap").status_code == 404
        finally:
            viewer.close()


@pytest.mark.process
def test_recordings_panel_in_the_live_viewer(recording, tmp_path):
    import shutil

    from serverutil import running_console
    p, _sim = recording
    with running_console(tmp_path, rate_hz=50, viewer=True) as (svc, _c, _base):
        shutil.copy(p, tmp_path / "recordings" / "older.mcap")
        viewer, scene = connect(svc.scene)  # the Recordings panel is this client's (an authorized one)
        click(viewer, viewer.gui_uuid("Refresh list"))      # pressed as the browser does
        wait_until(lambda: "older.mcap" in scene.rec_dd.options, timeout=10.0)
        click(viewer, viewer.gui_uuid("recording"), "older.mcap")
        wait_until(lambda: scene.rec_dd.value == "older.mcap", timeout=10.0)
        click(viewer, viewer.gui_uuid("Replay here"))
        wait_until(lambda: scene.replaying == "older.mcap", timeout=20.0)
        assert scene.replaying == "older.mcap" and svc.scene.replaying == {scene.client_id: "older.mcap"}
        scene.end_replay()
        viewer.close()


# One identity per tug (issue 12): recordings say which id each column is; older ones still replay and report.
DATA = __import__("pathlib").Path(__file__).parents[1] / "data"


@pytest.mark.process
def test_recording_names_each_column_by_tug_id(tmp_path):
    """A console run: ids 1..N in the scenario's order, an added tug gets the next free id, a removed one's id is
    not reused; /config and /scene say which id each per-tick column is; replay shows ids and names."""
    import json
    import math

    from console.loop.commands import AddTug, RemoveTug
    from console.loop.control import ControlLoop
    from console.recording import Recording
    sc = load_scenario("paper-sim")
    p = tmp_path / "ids.mcap"
    loop = ControlLoop(sc, rate_hz=50.0, recorder=Recorder(p, sc.to_dict()))
    for _ in range(5):
        loop.step()
    f = loop.submit(AddTug(theta=math.radians(200.0), u_max=20.0, force=True))
    loop.step()
    assert (f.result(0).id, f.result(0).name) == (7, "tug-7")
    f = loop.submit(RemoveTug(id=2, force=True))
    loop.step()
    f.result(0)
    for _ in range(5):
        loop.step()
    t_end = loop.snapshot.t
    loop.close_recorder()
    rec = Recording.open(p)
    assert rec.config["tugs"]["ids"] == [1, 2, 3, 4, 5, 6]
    assert rec.config["tugs"]["names"] == [f"tug-{i}" for i in range(1, 7)]
    scenes = list(rec.messages("/scene"))
    meta = [{kv["key"]: json.loads(kv["value"]) for kv in e["metadata"]}
            for _, m in scenes for e in m["entities"] if e["id"] == "tugs"]
    assert [m["tug_ids"] for m in meta] == [[1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 5, 6, 7], [1, 3, 4, 5, 6, 7]]
    assert [tg["name"] for tg in meta[-1]["layout"]] == ["tug-1", "tug-3", "tug-4", "tug-5", "tug-6", "tug-7"]
    texts = [x["text"] for _, m in scenes[-1:] for e in m["entities"] if e["id"] == "tugs" for x in e["texts"]]
    assert texts == ["tug 1", "tug 3", "tug 4", "tug 5", "tug 6", "tug 7"]
    assert rec.tug_ids() == [1, 2, 3, 4, 5, 6] and rec.tug_ids(t_end) == [1, 3, 4, 5, 6, 7]
    assert rec.control_arrays()["thrust"].shape[1] == 7
    src = ReplaySource(p)
    assert [(t.id, t.name) for t in src.state_at(0.0).tugs] == [(i, f"tug-{i}") for i in range(1, 7)]
    assert [t.id for t in src.state_at(src.end_s).tugs] == [1, 3, 4, 5, 6, 7]


@pytest.mark.process
@pytest.mark.parametrize("name", ["legacy-serve-index-ids.mcap", "legacy-simulate.mcap"])
def test_recording_made_before_tug_ids_replays_and_reports(name, tmp_path):
    """Files written by the code before one identity per tug (0-based layout indices on /scene, no tugs.ids in
    /config): the layout reads as id = index + 1, the ids the same run gets now; replay and report work."""
    from console.recording import Recording
    from console.recording.report import write_report
    p = DATA / name
    rec = Recording.open(p)
    assert "ids" not in rec.config["tugs"]
    assert rec.tug_ids() == [1, 2, 3, 4, 5, 6]
    src = ReplaySource(p)
    first = src.state_at(src.start_s)
    assert [(t.id, t.name) for t in first.tugs] == [(i, f"tug-{i}") for i in range(1, 7)]
    if name.startswith("legacy-serve"):
        # That run added a tug (old id 6) and removed old id 1: now tug 7 added, tug 2 removed.
        assert rec.tug_ids(src.end_s) == [1, 3, 4, 5, 6, 7]
        assert [t.id for t in src.state_at(src.end_s).tugs] == [1, 3, 4, 5, 6, 7]
    server, view, rp = serve_replay(str(p), port=0)
    try:
        rp.seek(src.end_s)
        rp.draw_once()
        assert {t.id for t in src.state_at(src.end_s).tugs} <= set(view._tugs)
        assert 0 not in view._tugs                     # the index never shows
    finally:
        rp.stop()
        server.stop()
    out = write_report(p, tmp_path / "report")
    assert (tmp_path / "report" / "summary.json").exists() and out
