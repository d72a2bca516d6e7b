"""Replay in the operator scene: the drawn state is the recorded state at the scrubbed time."""

import time

import numpy as np
import pytest

from console.recording import Recorder
from console.replay import ReplaySource, serve_replay
from engine import Simulation, load_scenario
from serverutil import wait_until
from viserclient import ViserTestClient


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


def test_scrubbing_draws_recorded_pose_and_thrust(recording):
    p, sim = recording
    server, view, rp = serve_replay(str(p), port=0)
    try:
        for t in (0.0, 4.2, 12.0, 25.55, 29.99, 7.0):
            rp.seek(t)
            rp.draw_once()
            pose, thrust = _expected(sim, t)
            np.testing.assert_allclose(view.barge.position[:2], pose[:2], atol=1e-4)
            from console.scene import quat_yaw
            assert quat_yaw(view.barge.wxyz) == pytest.approx(pose[2], abs=1e-4)
            for i in range(6):
                # Bars are drawn in steps of 0.5 % of u_max.
                assert view.bar_length(i) == pytest.approx(thrust[i] / 50.0 * 0.35, abs=0.35 * 0.0025 + 1e-9)
        # Beyond the end clamps to the last tick.
        rp.seek(1e6)
        st = rp.draw_once()
        assert st.t == pytest.approx(30.0)
    finally:
        rp.stop()
        server.stop()


def test_play_at_speed_and_jump_to_event(recording):
    p, _ = recording
    server, view, rp = serve_replay(str(p), port=0)
    try:
        rp.set_speed(10.0)
        rp.seek(0.0)
        rp.toggle()
        time.sleep(0.6)
        rp.toggle()
        assert 3.0 < rp.t < 9.0  # about 6 s of sim time in 0.6 s at 10x
        with pytest.raises(ValueError):
            rp.set_speed(50.0)
        assert "12.0 s [goal]" in rp.events_dd.options[0]
        rp.seek(rp._event_times[0])
        assert rp.draw_once().t == pytest.approx(12.0)
    finally:
        rp.stop()
        server.stop()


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


def test_replay_in_headless_browser(recording, page, artifacts):
    p, sim = recording
    server, view, rp = serve_replay(str(p), port=0)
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


def test_replay_in_the_live_console_over_rest(recording, tmp_path):
    import shutil

    from serverutil import running_console
    p, sim = recording
    with running_console(tmp_path, rate_hz=50, viewer=True) as (svc, c, base):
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


def test_recordings_panel_in_the_live_viewer(recording, tmp_path):
    import shutil

    from serverutil import running_console
    p, sim = recording
    with running_console(tmp_path, rate_hz=50, viewer=True) as (svc, c, base):
        shutil.copy(p, tmp_path / "recordings" / "older.mcap")
        viewer, scene = connect(svc.scene)  # the Recordings panel is this client's (an authorized one)
        import asyncio
        import threading
        from types import SimpleNamespace

        def click(handle):
            ev = SimpleNamespace(client=None, client_id=None, target=handle)
            th = threading.Thread(target=lambda: [asyncio.run(cb(ev)) for cb in handle._impl.update_cb])
            th.start()
            th.join()

        click(scene.rec_refresh)
        assert "older.mcap" in scene.rec_dd.options
        scene.rec_dd.value = "older.mcap"
        click(scene.rec_play)
        assert scene.replaying == "older.mcap" and svc.scene.replaying == {scene.client_id: "older.mcap"}
        scene.end_replay()
        viewer.close()
