"""The viewer as an operator station (issue 13 item 3): the camera finds the barge (a client joining late, replay
start, back to live, "Centre on barge"), the goal gizmo never lies on a tug gizmo, a layout change made in the
viewer can be undone (by the station in command only), the goal fields follow the goal, the capability curves
have a legend in colours apart from the goal's green, and the panel starts minimized inside the dashboard."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import httpx
import numpy as np
import pytest
from serverutil import run_async, wait_until
from viserclient import ViserTestClient, message

from console.loop import ControlLoop, WallClock
from console.loop.commands import Hold, SetGoal, SetTug, TakeCommand
from console.recording import Recorder
from console.viewer.scene import COL_CAP, COL_GOAL, COL_WORST, TUG_GIZMO, LiveScene, quat_yaw, yaw_quat
from engine import Simulation, load_scenario

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"  # screenshots (git-ignored)


def connect(scene, station=None, path="/"):
    before = {v.client_id for v in scene.views()}
    q = f"?door={scene.door.issue()}" if station is None else f"?ticket={scene.issue_ticket(station)}"
    c = ViserTestClient(f"ws://127.0.0.1:{scene.port}{path}{q}").wait_connected()
    cv = wait_until(lambda: next((v for v in scene.views() if v.client_id not in before), None), timeout=20.0)
    return c, cv


def look_ats(c) -> list:
    """The camera targets this client was told to look at (not the server's initial camera)."""
    return [m["look_at"] for m in c.find("SetCameraLookAtMessage", lambda m: not m.get("initial"))]


def tug(snap, tid):
    return next(t for t in snap.tugs if t.id == tid)


@pytest.fixture
def moved():
    """A 50 Hz paper-sim loop whose barge has been towed from the scenario's start (0, 0) to (2, 1) and holds
    there, and its LiveScene (update thread not started: tests step it)."""
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50, clock=WallClock(speed=20)).start()   # the tow: 20x
    scene = None
    try:
        loop.call(SetGoal(x=2.0, y=1.0, psi=0.0, station="api", source="test"))
        # holds: near the goal and at rest (passing within 1 cm it still moves at 4 cm/s; beside two burners a client
        # that joined then was pointed 2 cm from the pose the test read later)
        wait_until(lambda: math.hypot(loop.snapshot.pose[0] - 2.0, loop.snapshot.pose[1] - 1.0) < 0.01
                   and math.hypot(*loop.snapshot.velocity[:2]) < 1e-3, timeout=40)
        scene = LiveScene(loop, port=0)
        yield loop, scene
    finally:
        if scene is not None:
            scene.stop()
        loop.stop()


@pytest.fixture(scope="module")
def elsewhere(tmp_path_factory):
    """A recording of paper-experiment: its barge starts at (4.64, 0.93), far from paper-sim's."""
    p = tmp_path_factory.mktemp("rec") / "paper-experiment.mcap"
    sc = load_scenario("paper-experiment")
    sim = Simulation(sc, duration=6.0)
    rec = Recorder(p, sc.to_dict())
    L = sim.log
    sim.run(on_block=lambda a, b: rec.control_block(L.t[a:b], L.pose[a:b], L.pose_desired[a:b], L.velocity[a:b],
                                                    L.wrench_command[a:b], L.wrench_allocated[a:b], L.thrust[a:b],
                                                    L.drag_estimate[a:b]))
    rec.close()
    return p, tuple(L.pose[0])


@pytest.mark.process
def test_a_client_gets_no_environment_map_and_a_fill_light(moved):
    """viser's default environment map is turned into a PMREM in a page's first frame: on software WebGL that held
    the page 10 s each time the viewer opened (2.5 s without it). Every client is told to have none, and gets the
    hemisphere light that fills in for it."""
    _loop, scene = moved
    c, _cv = connect(scene, "api")
    env = c.wait_for("EnvironmentMapMessage")
    assert env["hdri_data"] is None, {k: v for k, v in env.items() if k != "hdri_data"}
    assert any(m.get("name") == "/fill" for m in c.find("HemisphereLightMessage"))


# The camera ------------------------------------------------------------------------------------------------
@pytest.mark.process
def test_late_client_replay_and_back_to_live_look_at_the_barge(moved, elsewhere):
    loop, scene = moved
    rec_path, rec_start = elsewhere
    x, y = loop.snapshot.pose[:2]
    # A client that joins now (watcher and operator alike) is pointed at the barge where it is, not at (0, 0).
    clients = []
    try:
        for station in (None, "api"):
            c, cv = connect(scene, station)
            clients.append(c)
            la = wait_until(lambda c=c: look_ats(c) or None, timeout=10)[-1]
            assert math.hypot(la[0] - x, la[1] - y) < 0.02 and abs(la[2]) < 1e-9, (la, (x, y))
            pos = c.find("SetCameraPositionMessage", lambda m: not m.get("initial"))[-1]["position"]
            assert pos[2] > 0.5 and math.hypot(pos[0] - x, pos[1] - y) < 3.0  # above, beside the barge
            assert cv.camera_target == pytest.approx((x, y), abs=0.02)
        # The camera the client reports back: viser's own handle now looks at the barge.
        assert np.allclose(cv.client.camera.look_at[:2], (x, y), atol=0.02)
        # Replay start: the recording's barge, at its own start; back to live: the live barge again.
        n = len(look_ats(c))
        cv.replay(str(rec_path))
        # The last look-at told is the recording's barge (a live one told just before the replay began may still
        # be arriving first on a busy machine; none may follow the replay's).
        def at_rec(L):
            return L[-1] if L and math.hypot(L[-1][0] - rec_start[0], L[-1][1] - rec_start[1]) < 0.02 else None
        try:
            wait_until(lambda: at_rec(look_ats(c)[n:]), timeout=10)
        except AssertionError:
            raise AssertionError(f"look-ats after the replay began: {look_ats(c)[n:]}, recording at {rec_start}") \
                from None
        # Scrubbing: the camera moves with the replayed barge, and the Status panel shows the replayed state
        # at once (not the live one until some later draw).
        cv.follow.value = True
        cams = len(c.find("SetCameraPositionMessage"))
        p0 = c.find("SetCameraPositionMessage")[-1]["position"]
        cv.replayer.seek(6.0)
        there = cv.replayer.draw_once().pose
        assert math.hypot(there[0] - rec_start[0], there[1] - rec_start[1]) > 1.0   # (it did move in the recording)
        p1 = wait_until(lambda: c.find("SetCameraPositionMessage")[cams:] or None, timeout=10)[-1]["position"]
        assert p1[0] - p0[0] == pytest.approx(there[0] - rec_start[0], abs=0.02)
        assert p1[1] - p0[1] == pytest.approx(there[1] - rec_start[1], abs=0.02)
        assert "t = 6.0 s" in cv.view.status_md.content, cv.view.status_md.content
        n = len(look_ats(c))
        cv.end_replay()
        # The camera ends on the live barge (a replayed frame drawn as the replay ended may be told first).
        wait_until(lambda: (new := look_ats(c)[n:]) and math.hypot(new[-1][0] - x, new[-1][1] - y) < 0.02,
                   timeout=10, what="the camera back on the live barge")
        # "Centre on barge" (button, through the protocol like a click): after the operator looked away.
        cv.client.camera.look_at = (x + 5.0, y + 5.0, 0.0)
        n = len(look_ats(c))
        c.send(message("GuiUpdateMessage", uuid=c.gui_uuid("Centre on barge"), updates={"value": True}))
        wait_until(lambda: look_ats(c)[n:] and math.hypot(look_ats(c)[-1][0] - x, look_ats(c)[-1][1] - y) < 0.02,
                   timeout=10)
    finally:
        for c in clients:
            c.close()


# The goal gizmo beside the goal ------------------------------------------------------------------------------
def _world_tugs(snap) -> np.ndarray:
    """Where the tug gizmos are in the world, computed here from the pose and the contacts."""
    x, y, psi = snap.pose
    return np.array([[x + math.cos(psi) * t.x - math.sin(psi) * t.y, y + math.sin(psi) * t.x + math.cos(psi) * t.y]
                     for t in snap.tugs])


@pytest.mark.process
def test_goal_gizmo_is_clear_of_every_tug_gizmo_when_holding(moved):
    loop, scene = moved
    loop.call(Hold(station="api", source="test"))
    c, cv = connect(scene, "api")
    try:
        v = cv.view
        reach = v.goal_gizmo + TUG_GIZMO  # each gizmo reaches about its scale from its centre
        snap = loop.snapshot
        assert snap.mode == "hold" and np.allclose(snap.goal[:2], snap.pose[:2], atol=0.01)
        poses = [snap.pose] + [(snap.pose[0], snap.pose[1], math.radians(a)) for a in range(0, 360, 30)]
        # Also a layout with a tug where the gizmo would go first (east of the barge at heading 0): it moves on.
        moved_tug = replace(snap.tugs[0], x=0.6, y=0.0)
        far = replace(snap.tugs[1], x=1.3, y=0.0)  # a tug (off the hull) right where the gizmo sat
        for tugs in (snap.tugs, (moved_tug, far, *tuple(snap.tugs[2:]))):
            for k, pose in enumerate(poses):
                st = replace(snap, pose=pose, goal=pose, tugs=tugs, seq=snap.seq + 1000 + k)
                v.draw(st)
                g = np.asarray(v.goal.position[:2])
                d = np.hypot(*(_world_tugs(st) - g).T)
                assert d.min() > reach, (pose, d.min(), reach)
                # The ghost is at the goal, and the gizmo stands for it.
                assert np.allclose(v.goal_ghost.position[:2], pose[:2], atol=1e-3)
                gx, gy, gpsi = v.goal_from_handle(v.goal.position, v.goal.wxyz)
                assert math.hypot(gx - pose[0], gy - pose[1]) < 2e-3
                assert abs(math.remainder(gpsi - pose[2], 2 * math.pi)) < 1e-4
        # What the client was sent: the gizmo beside the ghost, both named in the scene.
        assert c.scene_owner("/goal_ghost") and c.scene_owner("/goal_leader")
    finally:
        c.close()


@pytest.mark.process
def test_dragging_the_offset_gizmo_sets_the_goal_it_stands_for(moved):

    loop, scene = moved
    c, cv = connect(scene, "api")
    try:
        scene.update_once()
        v = cv.view
        start = np.asarray(v.goal.position, dtype=float)
        # The operator drags the gizmo 0.5 m east and turns it to 30 deg: the goal is 0.5 m east of where it was.
        target = start + np.array([0.5, 0.0, 0.0])
        h = type("H", (), {"position": tuple(target), "wxyz": yaw_quat(math.radians(30))})()
        ev = type("E", (), {"target": h})

        async def drag():
            for phase in ("start", "update", "end"):
                e = ev()
                e.phase = phase
                await cv._goal_cb(e)

        run_async(drag())  # on a thread of its own: a session browser may keep a loop running in this one
        # The ghost previewed the goal while dragging; the loop got the goal the gizmo stands for.
        goal = wait_until(lambda: loop.snapshot.goal if abs(loop.snapshot.goal[0] - 2.5) < 1e-6 else None, timeout=5)
        assert goal[:2] == pytest.approx((2.5, 1.0), abs=1e-3) and math.degrees(goal[2]) == pytest.approx(30, abs=1e-3)
    finally:
        c.close()


# Undo ---------------------------------------------------------------------------------------------------------
@pytest.mark.process
def test_undo_restores_the_previous_layout(moved):
    loop, scene = moved
    c, cv = connect(scene, "api")
    try:
        before = tug(loop.snapshot, 3)
        # A drag of tug 3 (at (0, 0.19)) along the top edge, released at x = 0.15: a new contact.
        cv._on_tug_released(3, (0.15, 0.19, 0.05), None).result(5)
        wait_until(lambda: abs(tug(loop.snapshot, 3).x - 0.15) < 1e-6, timeout=5)
        # Then its push direction from the panel.
        cv.tug_sel.value = "3 (tug-3)"
        wait_until(lambda: (scene.update_once() or True) and (cv._sel_key or (0,))[0] == 3, timeout=5)
        # The slider from the client, as an operator moves it: its message reaches viser's loop after the
        # dropdown's own callback (scheduled there by the selection above) has synced the slider to tug 3.
        c.send(message("GuiUpdateMessage", uuid=c.gui_uuid("push direction (deg)"), updates={"value": -80.0}))
        c.send(message("GuiUpdateMessage", uuid=c.gui_uuid("Apply push direction"), updates={"value": True}))
        wait_until(lambda: abs(tug(loop.snapshot, 3).alpha_deg + 80.0) < 1e-6, timeout=5)
        scene.update_once()
        assert not cv.undo_btn.disabled and "push direction" in cv.undo_btn.label
        undo = c.gui_uuid("Undo layout")
        # Undo (the button): the push direction first, then the move: tug 3 is as it was.
        c.send(message("GuiUpdateMessage", uuid=undo, updates={"value": True}))
        wait_until(lambda: abs(math.remainder(tug(loop.snapshot, 3).alpha_deg - before.alpha_deg, 360)) < 1e-6, 5)
        assert abs(tug(loop.snapshot, 3).x - 0.15) < 1e-6
        c.send(message("GuiUpdateMessage", uuid=undo, updates={"value": True}))
        wait_until(lambda: abs(tug(loop.snapshot, 3).x - before.x) < 1e-9, timeout=5)
        after = tug(loop.snapshot, 3)
        assert (after.x, after.y, after.enabled) == pytest.approx((before.x, before.y, before.enabled), abs=1e-9)
        assert abs(math.remainder(after.alpha_deg - before.alpha_deg, 360.0)) < 1e-9
        scene.update_once()
        assert cv.undo_btn.disabled and cv.undo_btn.label == "Undo layout"
        # Nothing left: a clear refusal, nothing changes.
        with pytest.raises(Exception, match="nothing to undo"):
            cv.undo_layout().result(5)
        # A change made since by someone else is never overwritten by an undo.
        cv._on_tug_released(3, (0.15, 0.19, 0.05), None).result(5)
        loop.call(SetTug(id=3, x=0.1, y=0.19, station="api", source="api"))
        with pytest.raises(Exception, match="changed after"):
            cv.undo_layout().result(5)
        assert tug(loop.snapshot, 3).x == pytest.approx(0.1)
    finally:
        c.close()


@pytest.mark.process
def test_undo_by_a_station_not_in_command_is_refused(moved):
    loop, scene = moved
    ca, a = connect(scene, "api")            # in command (it towed the barge)
    cb, b = connect(scene, "api-bridge")
    try:
        before = tug(loop.snapshot, 3)
        a._on_tug_released(3, (0.15, 0.19, 0.05), None).result(5)
        changed = tug(loop.snapshot, 3)
        assert abs(changed.x - 0.15) < 1e-6
        loop.call(TakeCommand(station="api-bridge", source="test"))
        # The other station has nothing of a's to undo; a, no longer in command, is refused by the loop.
        with pytest.raises(Exception, match="nothing to undo"):
            b.undo_layout().result(5)
        ca.send(message("GuiUpdateMessage", uuid=ca.gui_uuid("Undo layout"), updates={"value": True}))

        def told():
            scene.update_once()  # results reach the client's notifications through the update step
            return any("refused (409)" in t and "api-bridge is in command" in body for t, body in a.notices)

        wait_until(told, timeout=5)
        now = tug(loop.snapshot, 3)
        assert (now.x, now.y, now.alpha_deg) == (changed.x, changed.y, changed.alpha_deg)
        # The change is still there to undo once a has command again.
        loop.call(TakeCommand(station="api", source="test"))
        a.undo_layout().result(5)
        wait_until(lambda: abs(tug(loop.snapshot, 3).x - before.x) < 1e-9, timeout=5)
    finally:
        ca.close()
        cb.close()


# Panel: goal fields, legend ----------------------------------------------------------------------------------
@pytest.mark.process
def test_goal_fields_follow_the_active_goal_and_the_legend_names_the_curves(moved):
    loop, scene = moved
    c, cv = connect(scene, "api")
    try:
        loop.call(SetGoal(x=4.0, y=-2.5, psi=math.radians(135.0), station="api", source="dashboard"))
        wait_until(lambda: (scene.update_once() or True) and cv.gx.value == 4.0, timeout=5)
        assert (cv.gx.value, cv.gy.value, cv.gpsi.value) == (4.0, -2.5, 315.0)   # psi 135 deg is HDG 315
        # What the operator types stays until the goal changes again.
        cv.gx.value = 7.0
        scene.update_once()
        assert cv.gx.value == 7.0
        # The capability curves: their own colours (not the goal's green), a legend with units, labels.
        assert COL_CAP != COL_GOAL and COL_WORST != COL_GOAL
        html = cv.view.capability.legend.content
        for col in (COL_CAP, COL_WORST, COL_GOAL):
            assert f"rgb({col[0]},{col[1]},{col[2]})" in html
        assert "(N)" in html and "worst single tug loss" in html
        assert cv.view.capability.labels["intact"].text.startswith("capability, all tugs (1 m = ")
        assert "worst loss" in cv.view.capability.labels["worst"].text
    finally:
        c.close()


# Embedded in the dashboard ----------------------------------------------------------------------------------
@pytest.mark.process
def test_embedded_viewer_starts_with_its_panel_minimized(tmp_path):
    from console.server import ApiThread, build, close_services

    token = "embed-test-token-0123"
    svc = build(load_scenario("paper-sim"), rate_hz=50, host="127.0.0.1", viewer_port=0, recordings_dir=tmp_path,
                record=False, viewer=True, token=token)
    api = ApiThread(svc.app)
    clients = []
    try:
        ws = api.base.replace("http://", "ws://")
        bearer = {"Authorization": f"Bearer {token}"}
        # A frame loading /viewer/ is sent to /viewer/embed/ (the dashboard needs no flag); a tab is not.
        r = httpx.get(api.base + "/viewer/", headers={"Sec-Fetch-Dest": "iframe"})
        assert r.status_code == 307 and r.headers["location"] == "/viewer/embed/"
        assert httpx.get(api.base + "/viewer/", headers={"Sec-Fetch-Dest": "document"}).status_code == 200
        page = httpx.get(api.base + "/viewer/embed/")
        assert page.status_code == 200 and page.headers["x-frame-options"] == "SAMEORIGIN"
        for path in ("/viewer/embed", "/viewer"):
            c = ViserTestClient(ws + path, headers=bearer).wait_connected()
            clients.append(c)
            c.wait_for("FrameMessage", lambda m: m.get("name") == "/barge")
        emb, tab = clients
        wait_until(lambda: len(svc.scene.views()) == 2, timeout=20)
        # The browser applies the last of these it receives; the server's default (expanded) comes in viser's
        # broadcast replay, raced by the client's own minimize, so the scene says it again after that replay.
        def minimized_after_replay():
            msgs = emb.snapshot()
            done = [i for i, m in enumerate(msgs) if m.get("type") == "ReplayDoneMessage"]
            panel = [i for i, m in enumerate(msgs) if m.get("type") == "GuiSetPanelCollapsedMessage"]
            return bool(done and panel and panel[-1] > done[0] and msgs[panel[-1]]["collapsed"] is True)
        wait_until(minimized_after_replay, timeout=20)
        assert all(m["collapsed"] is False for m in tab.find("GuiSetPanelCollapsedMessage"))
        views = {v.embedded: v for v in svc.scene.views()}
        assert set(views) == {True, False} and all(v.authorized for v in views.values())
        assert httpx.get(api.base + "/api/viewer").json()["embed_url"].endswith("/viewer/embed/")
    finally:
        for c in clients:
            c.close()
        api.stop()
        close_services(svc)


# Screenshots in a real browser -------------------------------------------------------------------------------
JS_BARGE_NDC = """() => { const m = window.__viserMutable; const b = m.nodeRefFromName['/barge'];
  if (!b || !m.camera) return null; m.scene.updateWorldMatrix(true, true);
  const V = m.camera.position.constructor; const w = new V(); b.getWorldPosition(w); const n = w.project(m.camera);
  return [n.x, n.y]; }"""


def _centred(frame) -> bool:
    """Is the barge within 15 % of the half-width of the middle of the view?"""
    try:
        n = frame.evaluate(JS_BARGE_NDC)
    except Exception:  # the frame navigated meanwhile (the dashboard reloads it after sign-in)
        return False
    return n is not None and math.hypot(*n) < 0.15


def _viewer_ready(frame):
    frame.wait_for_function("() => window.__viserMutable != null && window.__viserMutable.camera != null && "
                            "!document.body.innerText.includes('Connecting...') && "
                            "window.__viserMutable.nodeRefFromName['/barge'] != null", timeout=60_000)


@pytest.mark.browser
def test_screenshots_standalone_and_embedded_show_the_barge(tmp_path, chromium):
    """A real Chromium opens the viewer after the barge moved away from its start: standalone and inside the
    dashboard, the barge is in the middle of the view; screenshots at 1440 x 900 in tests/artifacts/."""
    from console.server import ApiThread, build, close_services

    token = "shot-test-token-0123"
    # 10x real time: the barge reaches (2, 1) in about a second, then holds there for the pictures.
    svc = build(load_scenario("paper-sim"), rate_hz=50, host="127.0.0.1", viewer_port=0, recordings_dir=tmp_path,
                record=False, viewer=True, token=token, clock=WallClock(speed=10))
    api = ApiThread(svc.app)
    ARTIFACTS.mkdir(exist_ok=True)
    ctx = chromium.new_context(viewport={"width": 1440, "height": 900})
    try:
        loop = svc.loop
        loop.call(SetGoal(x=2.0, y=1.0, psi=math.radians(20), station="api", source="test"))
        wait_until(lambda: math.hypot(loop.snapshot.pose[0] - 2.0, loop.snapshot.pose[1] - 1.0) < 0.01, timeout=40)
        r = ctx.request.post(api.base + "/api/session", headers={"Authorization": f"Bearer {token}"})
        assert r.status == 200
        csrf = r.json()["csrf"]
        # As the dashboard does: a one-time viewer pass for the standalone page (a cookie alone only watches),
        # and the session's anti-CSRF token in the tab (the dashboard asks for its frame's pass itself).
        assert ctx.request.post(api.base + "/api/viewer/pass", headers={"X-Tugswarm-CSRF": csrf}).status == 200
        ctx.add_init_script(f"try {{ sessionStorage.setItem('tugswarm-csrf', {json.dumps(csrf)}); }} catch (_) {{}}")
        page = ctx.new_page()
        page.goto(api.base + "/viewer/")
        _viewer_ready(page)
        # The camera settles on the target over a few frames.
        wait_until(lambda: _centred(page), 60, 0.25)
        page.wait_for_timeout(1500)
        page.screenshot(path=str(ARTIFACTS / "viewer-standalone-1440x900.png"))
        page.close()  # one software-WebGL page at a time on a 2-core machine
        page = ctx.new_page()
        page.goto(api.base + "/")
        page.wait_for_selector("#conn.ok", timeout=30_000)
        # The dashboard's frame loads /viewer/ and is sent to /viewer/embed/ (it reloads once after sign-in).

        def embedded_frame():
            el = page.query_selector("#viewer")
            f = el.content_frame() if el is not None else None
            return f if f is not None and "/viewer/embed/" in f.url else None

        try:
            frame = wait_until(embedded_frame, 60, 0.25)
        except AssertionError:
            el = page.query_selector("#viewer")
            raise AssertionError(f"the dashboard's viewer frame is not at /viewer/embed/: #viewer src "
                                 f"{el and el.get_attribute('src')}, frames {[f.url for f in page.frames]}, views "
                                 f"{[(v.station, v.embedded) for v in svc.scene.views()]}") from None
        _viewer_ready(frame)
        wait_until(lambda: _centred(frame), 60, 0.25)
        views = [v for v in svc.scene.views() if v.embedded]
        assert views and views[0].authorized
        # viser draws only while its canvas is on screen: the frame is scrolled into view and given two frames.
        frame_el = page.query_selector("#viewer")
        frame_el.scroll_into_view_if_needed()
        frame.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        page.wait_for_timeout(1500)
        frame_el.screenshot(path=str(ARTIFACTS / "viewer-embedded-frame.png"))
        page.screenshot(path=str(ARTIFACTS / "viewer-embedded-1440x900.png"), full_page=True)
    finally:
        ctx.close()
        api.stop()
        close_services(svc)


@pytest.mark.unit
def test_quat_helpers_agree():
    for a in (-3.0, -1.0, 0.0, 0.7, 3.1):
        assert quat_yaw(yaw_quat(a)) == pytest.approx(a)


# The environment at the barge (issue 20 item 3) -------------------------------------------------------------
@pytest.mark.process
def test_the_estimated_environment_is_an_arrow_at_the_barge():
    """tank-current (a current and a wind, the load estimate on): once the estimate has grown, the viewer draws
    it at the barge, on the capability's scale, pointing where the load pushes (body frame), labelled with the
    equivalent current."""
    loop = ControlLoop(load_scenario("tank-current"), rate_hz=50, clock=WallClock(speed=20)).start()
    scene = LiveScene(loop, port=0)
    c = None
    try:
        c, cv = connect(scene, "api")
        env = wait_until(lambda: (e := loop.snapshot.environment) and math.hypot(*e["body"][:2]) > 0.1 and e,
                         timeout=30)
        wait_until(lambda: (scene.update_once() or True) and cv.view.capability.env_arrow.visible, timeout=10)
        (p0, p1), = cv.view.capability.env_arrow.points
        body = loop.snapshot.environment["body"]
        drawn = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
        assert abs(math.remainder(drawn - math.atan2(body[1], body[0]), 2 * math.pi)) < 0.1, (drawn, body, env)
        assert cv.view.capability.env_label.visible and cv.view.capability.env_label.text.startswith("current ")
        assert "m/s →" in cv.view.capability.env_label.text
    finally:
        if c is not None:
            c.close()
        scene.stop()
        loop.stop()


# The route in the 3D scene (issue 21) -------------------------------------------------------------------------
@pytest.mark.process
def test_the_route_under_way_is_drawn_with_numbered_waypoints():
    from console.loop.route import LoadRoute, RouteAbort, Waypoint

    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50, clock=WallClock(speed=5)).start()
    scene = LiveScene(loop, port=0)
    c = None
    try:
        c, cv = connect(scene, "api")
        wps = ((2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
        loop.call(LoadRoute(waypoints=tuple(Waypoint(x, y, 0.0) for x, y in wps), name="square", station="api",
                            source="test"))
        wait_until(lambda: (scene.update_once() or True) and cv.view.track.route.visible, timeout=10)
        seg = np.asarray(cv.view.track.route.points)
        start = loop.snapshot.route["legs"][0]["from"]
        drawn = [tuple(np.round(seg[0, 0, :2], 6))] + [tuple(np.round(s[1, :2], 6)) for s in seg]
        assert drawn == [(round(start["x"], 6), round(start["y"], 6))] + [(x, y) for x, y in wps], drawn
        labels = [h for h in cv.view.track.route_labels if h.visible]
        assert [h.text for h in labels] == ["1", "2", "3"]
        assert [tuple(h.position[:2]) for h in labels] == [(x, y) for x, y in wps]
        loop.call(RouteAbort(station="api", source="test"))
        wait_until(lambda: (scene.update_once() or True) and not cv.view.track.route.visible, timeout=10)
        assert not any(h.visible for h in cv.view.track.route_labels)
    finally:
        if c is not None:
            c.close()
        scene.stop()
        loop.stop()
