"""The Viser scene: handles follow the loop's snapshot, gizmo releases become commands (accepted or refused and
snapped back), a busy port is an error, and a real headless Chromium drags a tug and the goal with the mouse."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from serverutil import wait_until
from viserclient import ViserTestClient, click, drag

from console.loop.commands import Refused, SetGoal
from console.loop.control import ControlLoop
from console.state import Snapshot, TugState
from console.viewer.scene import (
    BAR_MAX,
    COL_BAR,
    COL_GREY,
    COL_SAT,
    TUG_Z,
    LiveScene,
    SceneError,
    SceneView,
    planned_path,
    quat_yaw,
    yaw_quat,
)
from engine import load_scenario


def run_coroutine(coro):
    """asyncio.run in a fresh thread: the session's playwright keeps an event loop running in this one."""
    out = {}

    def target():
        out["v"] = asyncio.run(coro)

    th = threading.Thread(target=target)
    th.start()
    th.join()
    return out.get("v")

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"


def connect(scene, station=None):
    """A websocket client on the scene's (internal) viser port, with a one-time ticket for `station` (None: an
    anonymous watcher, with the door ticket the front door's relay would bring); returns (client, its ClientView) once the scene has built that view."""
    before = {v.client_id for v in scene.views()}
    q = f"?door={scene.door.issue()}" if station is None else f"?ticket={scene.issue_ticket(station)}"
    c = ViserTestClient(f"ws://127.0.0.1:{scene.port}/{q}").wait_connected()
    cv = wait_until(lambda: next((v for v in scene.views() if v.client_id not in before), None), timeout=20.0)
    assert cv.station == station and cv.authorized == (station is not None)
    return c, cv


class _Live(tuple):
    """(loop, scene, client view), with the websocket client beside it."""

    def __new__(cls, *items, client):
        obj = super().__new__(cls, items)
        obj.client = client
        return obj


@pytest.fixture
def live():
    """A running 50 Hz paper-sim loop (with a workspace, to test refusals), a LiveScene on a free port whose
    update thread is NOT started (tests call `scene.update_once()` to step it deterministically) and one
    authorized viewer client (station "api"): yields (loop, scene, that client's ClientView); `live.client` is
    that client's websocket, for driving the view as a browser does (gizmo drags, GUI input)."""
    sc = load_scenario("paper-sim").with_(workspace=(-20.0, 120.0, -20.0, 120.0))
    loop = ControlLoop(sc, rate_hz=50).start()
    scene = LiveScene(loop, port=0)
    client = None
    try:
        client, cv = connect(scene, "api")
        yield _Live(loop, scene, cv, client=client)
    finally:
        if client is not None:
            client.close()
        scene.stop()
        loop.stop()


def step_until(scene, pred, timeout=3.0):
    """Run the scene's update step until pred() holds."""
    def once():
        scene.update_once()
        return pred()
    return wait_until(once, timeout, 0.02)


def tug(snap, tid):
    return next(t for t in snap.tugs if t.id == tid)


# Handles follow the snapshot ---------------------------------------------------------------------------------
@pytest.mark.process
def test_barge_frame_and_thrust_bars_follow_the_snapshot(live):
    loop, _scene, cv = live
    loop.call(SetGoal(x=5.0, y=3.0, psi=0.4, source="test"))
    wait_until(lambda: math.hypot(*loop.snapshot.pose[:2]) > 1e-3 and max(t.thrust for t in loop.snapshot.tugs) > 0)
    snap = loop.snapshot
    cv.view.draw(snap)
    v = cv.view
    assert np.allclose(v.barge.position, (snap.pose[0], snap.pose[1], 0.0), atol=1e-4)
    assert abs(quat_yaw(v.barge.wxyz) - snap.pose[2]) < 1e-4
    for t in snap.tugs:
        assert np.allclose(v.tug_node(t.id).position, (t.x, t.y, TUG_Z), atol=1e-5)
        assert abs(math.remainder(quat_yaw(v.tug_node(t.id).wxyz) - math.radians(t.alpha_deg), 2 * math.pi)) < 1e-5
        assert abs(v.bar_length(t.id) - BAR_MAX * t.thrust / t.u_max) <= BAR_MAX / 200 + 1e-6
        assert v.bar_color(t.id) == (COL_SAT if t.saturated else COL_BAR)
    # The goal ghost sits at the goal and its gizmo beside it (clear of the tugs), the planned path is shown.
    assert np.allclose(v.goal_ghost.position[:2], (5.0, 3.0), atol=1e-3)
    assert np.allclose(v.goal.position[:2] - v.goal_offset[:2], (5.0, 3.0), atol=1e-3)
    assert np.linalg.norm(v.goal_offset[:2]) > v.goal_clearance
    assert v.track.path.visible


@pytest.mark.process
def test_saturated_and_lost_tugs_are_coloured_and_any_snapshot_like_state_draws(live):
    loop, _scene, cv = live
    snap = loop.snapshot
    tugs = list(snap.tugs)
    tugs[0] = replace(tugs[0], thrust=tugs[0].u_max, saturated=True)
    tugs[1] = replace(tugs[1], thrust=0.5 * tugs[1].u_max)
    tugs[2] = replace(tugs[2], available=False, enabled=False, thrust=0.0)
    fake = replace(snap, tugs=tuple(tugs), seq=snap.seq + 10_000)
    v = cv.view
    v.draw(fake)
    assert v.bar_color(tugs[0].id) == COL_SAT and abs(v.bar_length(tugs[0].id) - BAR_MAX) < 1e-6
    assert v.bar_color(tugs[1].id) == COL_BAR and abs(v.bar_length(tugs[1].id) - 0.5 * BAR_MAX) < 1e-6
    assert v.bar_color(tugs[2].id) == COL_GREY

    # A replayed instant is a Snapshot too (Snapshot.at: no loop, no stats): SceneView draws it the same way.
    import viser
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        view = SceneView(server, hull_vertices=snap.hull, interactive=False)
        rec = Snapshot.at(1.0, (1.0, 2.0, 0.5), wrench_command=(1.0, 0.0, 0.0), wrench_allocated=(1.0, 0.0, 0.0),
                          drag_estimate=(4.0, 10.0, 1.0), tugs=tuple(tugs), closure_margin=0.5, hull=snap.hull)
        assert view.draw(rec) > 0
        assert np.allclose(view.barge.position, (1.0, 2.0, 0.0))
        assert view.draw(rec) == 0  # nothing changed: no handle touched
    finally:
        server.stop()


@pytest.mark.process
def test_capability_is_recomputed_only_when_the_layout_changes_and_warns(live, monkeypatch):
    import console.viewer.capability as scene_mod
    loop, scene, cv = live
    calls = []
    real = scene_mod.consequence_analysis
    monkeypatch.setattr(scene_mod, "consequence_analysis", lambda *a, **k: calls.append(1) or real(*a, **k))
    cv.view.capability.forget()
    scene.cache.clear()
    snap = loop.snapshot
    for i in range(20):
        cv.view.draw(replace(snap, seq=snap.seq + i, wrench_command=(0.1 * i, 0.0, 0.0)))
    assert len(calls) == 1
    # A second client's view (a watcher) draws the same layout from the scene's shared cache: no new analysis.
    watcher, wv = connect(scene, None)
    try:
        for i in range(5):
            wv.view.draw(replace(snap, seq=snap.seq + i, wrench_command=(0.1 * i, 0.0, 0.0)))
        assert len(calls) == 1 and wv.view.capability.info is cv.view.capability.info
    finally:
        watcher.close()
    # The paper's layout has no redundancy: a force in a heading the worst single loss cannot produce at all,
    # at half what the intact swarm can, is attainable now but not after that loss.
    from engine.hull import effectiveness_matrix
    B = effectiveness_matrix([[t.x, t.y] for t in snap.tugs], np.radians([t.alpha_deg for t in snap.tugs]))
    ca = real(B, [t.u_max for t in snap.tugs])
    k = int(np.flatnonzero((ca.losses[ca.worst].force < 1e-9) & (ca.intact.force > 1.0))[0])
    h = math.radians(ca.intact.headings_deg[k])
    f = 0.5 * ca.intact.force[k]
    cv.view.draw(replace(snap, seq=snap.seq + 100, wrench_command=(f * math.cos(h), f * math.sin(h), 0.0)))
    assert "worst single loss" in cv.view.capability.warning
    cv.view.draw(replace(snap, seq=snap.seq + 101, wrench_command=(0.0, 0.0, 0.0)))
    assert cv.view.capability.warning == ""
    tugs = list(snap.tugs)
    tugs[0] = replace(tugs[0], available=False)
    cv.view.draw(replace(snap, seq=snap.seq + 102, tugs=tuple(tugs)))
    assert len(calls) == 2


@pytest.mark.process
def test_planned_path_matches_the_autopilot_trajectory(live):
    loop, _scene, _cv = live
    plan = loop.call(SetGoal(x=30.0, y=-10.0, psi=1.0, source="test"))
    p = planned_path(plan, n=50)
    traj = loop.autopilot.trajectory
    t = traj.t0 + np.linspace(0.0, traj.duration, 50)
    assert np.allclose(p, traj.sample_array(t)[0], atol=1e-9)


# Gizmo releases ------------------------------------------------------------------------------------------------
@pytest.mark.process
def test_tug_release_snaps_to_the_hull_with_the_inward_normal(live):
    loop, scene, cv = live
    hull = loop.scenario.hull
    dropped = (0.3, 0.5, TUG_Z)  # outside the hull: snapped back along the ray from the centroid
    fut = cv._on_tug_released(3, dropped)
    assert cv.view.held("tug:3")  # the update does not move the gizmo while the command is pending
    fut.result(2.0)
    th = math.atan2(0.5, 0.3)
    bx, by = hull.boundary_point(th)
    t = wait_until(lambda: (lambda t: t if abs(t.x - bx) < 1e-9 else None)(tug(loop.snapshot, 3)))
    assert abs(t.y - by) < 1e-9 and abs(math.radians(t.theta_deg) - th) < 1e-9
    assert abs(math.remainder(math.radians(t.alpha_deg) - hull.inward_normal(th), 2 * math.pi)) < 1e-9
    node = cv.view.tug_node(3)
    step_until(scene, lambda: np.allclose(node.position, (bx, by, TUG_Z), atol=1e-4))
    assert not cv.view.held("tug:3")
    assert not cv.notices


@pytest.mark.process
def test_tug_drag_over_the_wire_and_yaw_ring(live):
    """The path a browser takes: drag start, update (a turn with the yaw ring), end, as viser messages."""
    loop, scene, _cv = live
    t1 = tug(loop.snapshot, 2)
    owner = live.client.scene_owner("/barge/tug2")
    drag(live.client, "/barge/tug2", owner, (t1.x, t1.y, TUG_Z), math.radians(t1.alpha_deg - 10.0))
    t = step_until(scene, lambda: (lambda t: t if abs(math.remainder(t.alpha_deg - (t1.alpha_deg - 10.0), 360.0))
                                   < 1e-3 else None)(tug(loop.snapshot, 2)), timeout=10.0)
    assert (round(t.x, 9), round(t.y, 9)) == (round(t1.x, 9), round(t1.y, 9))  # a turn keeps the contact


@pytest.mark.process
def test_closure_breaking_drag_is_refused_and_the_gizmo_snaps_back(live):
    loop, scene, cv = live
    before = tug(loop.snapshot, 4)  # the only tug pushing +x (ids 1..6 in the scenario's order)
    node = cv.view.tug_node(4)
    drag(live.client, "/barge/tug4", live.client.scene_owner("/barge/tug4"), (0.7, 0.05, TUG_Z),
         math.radians(before.alpha_deg))
    step_until(scene, lambda: any("409" in title and "closure" in body for title, body in cv.notices), timeout=10.0)
    step_until(scene, lambda: np.allclose(node.position, (before.x, before.y, TUG_Z), atol=1e-6))
    assert tug(loop.snapshot, 4) == replace(before, thrust=tug(loop.snapshot, 4).thrust,
                                            saturated=tug(loop.snapshot, 4).saturated)
    # The release path itself answers the refusal (what the notice above was made from).
    with pytest.raises(Refused) as e:
        cv._on_tug_released(4, (0.7, 0.05, TUG_Z)).result(2.0)
    assert e.value.status == 409 and "closure" in e.value.reason


@pytest.mark.process
def test_goal_release_sets_the_goal_and_outside_the_workspace_is_refused(live):
    loop, scene, cv = live
    fut = cv._on_goal_released((3.0, 2.0, 0.0), yaw_quat(0.3))
    plan = fut.result(2.0)
    assert plan["goal"][:2] == [3.0, 2.0]
    wait_until(lambda: loop.snapshot.goal is not None)
    assert np.allclose(loop.snapshot.goal, (3.0, 2.0, 0.3)) and loop.snapshot.mode == "track"
    step_until(scene, lambda: np.allclose(cv.view.goal.position[:2] - cv.view.goal_offset[:2], (3.0, 2.0),
                                          atol=1e-3))
    assert (cv.gx.value, cv.gy.value) == (3.0, 2.0)  # the numeric entry shows the gizmo's goal

    drag(live.client, "/goal", live.client.scene_owner("/goal"), (500.0, 0.0, 0.0), 0.0)
    step_until(scene, lambda: any("422" in title and "workspace" in body for title, body in cv.notices), timeout=10.0)
    step_until(scene, lambda: np.allclose(cv.view.goal.position[:2] - cv.view.goal_offset[:2], (3.0, 2.0),
                                          atol=1e-3))
    assert np.allclose(loop.snapshot.goal, (3.0, 2.0, 0.3))
    assert any("422" in title for title, _ in cv.notices)


@pytest.mark.process
def test_gui_buttons_only_enqueue_commands(live):
    """Go (numeric goal entry), E-stop, E-stop reset, Hold and the gain sliders, pressed as the browser does."""
    loop, scene, cv = live

    def press(label):
        click(live.client, live.client.gui_uuid(label))

    # The heading field is a compass heading: 090 (east) is psi 0; 060 is psi 30 deg.
    cv.gx.value, cv.gy.value, cv.gpsi.value = 4.0, -2.0, 90.0
    press("Go")
    wait_until(lambda: loop.snapshot.goal is not None and np.allclose(loop.snapshot.goal, (4.0, -2.0, 0.0)))
    cv.gpsi.value = 60.0
    press("Go")
    wait_until(lambda: np.allclose(loop.snapshot.goal, (4.0, -2.0, math.radians(30.0))))
    press("E-STOP")
    wait_until(lambda: loop.snapshot.estop and loop.snapshot.mode == "estop")
    press("E-stop reset")
    wait_until(lambda: not loop.snapshot.estop and loop.snapshot.mode == "hold")
    # The panel's goal fields follow each new goal (the reset's hold point) on the scene's next step; let that
    # happen first, or it could overwrite what is typed next before the Go click reaches the server.
    step_until(scene, lambda: cv._goal_key == tuple(round(float(a), 6) for a in loop.snapshot.goal))
    cv.gx.value = 500.0  # outside the workspace: refused, reported
    press("Go")
    step_until(scene, lambda: any("422" in title for title, _ in cv.notices))
    # Slider moves made by the server itself (syncing from the snapshot) send nothing; an operator's do.
    cv.kp.value = 7.5
    time.sleep(0.1)
    assert loop.snapshot.gains["kp"] == 10.0

    click(live.client, live.client.gui_uuid("kp"), 6.5)  # the operator moves the slider in the browser
    wait_until(lambda: loop.snapshot.gains["kp"] == 6.5)


@pytest.mark.process
def test_update_thread_runs_and_stops():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50).start()
    scene = LiveScene(loop, port=0).start()
    clients = []
    try:
        c1, watcher = connect(scene, None)
        c2, operator = connect(scene, "api")
        clients += [c1, c2]
        loop.call(SetGoal(x=2.0, y=0.0, psi=0.0, source="test"))
        for v in (watcher, operator):  # the update thread draws into every client's view
            wait_until(lambda v=v: v.view.barge.position[0] > 0.01, timeout=10.0)
        assert scene.stats()["updates"] > 0 and scene.stats()["clients"] == 2
        c1.close()  # a client that leaves loses its view; the others go on
        wait_until(lambda: scene.view_of(watcher.client_id) is None, timeout=10.0)
        assert watcher.closed and scene.views() == [operator]
        x = operator.view.barge.position[0]
        wait_until(lambda: operator.view.barge.position[0] > x + 0.01, timeout=10.0)
    finally:
        for c in clients:
            c.close()
        scene.stop()
        loop.stop()
    assert not scene._thread.is_alive()


@pytest.mark.process
def test_busy_port_is_an_error_naming_the_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = s.getsockname()[1]
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50)
    try:
        with pytest.raises(SceneError, match=str(port)):
            LiveScene(loop, host="127.0.0.1", port=port)
    finally:
        s.close()


# A real browser --------------------------------------------------------------------------------------------
# Where to grab one axis arrow of a PivotControls gizmo, and where to drop it, in page pixels. The arrow is the
# gizmo's invisible picking cylinder (drei's AxisArrow) whose direction, in the gizmo parent's frame (the barge
# for a tug, the world for the goal), best matches `dir`; positions go through the same camera three.js renders.
JS_ARROW_DRAG = """([name, parentName, dir, dist, frac]) => {
  const m = window.__viserMutable; const cam = m.camera; const rect = m.canvas.getBoundingClientRect();
  const g = m.nodeRefFromName[name]; const par = m.nodeRefFromName[parentName];
  if (!g || !par) return null;
  m.scene.updateWorldMatrix(true, true);
  const V = cam.position.constructor;
  const toLocal = (w) => par.worldToLocal(w.clone());
  const toWorld = (l) => par.localToWorld(l.clone());
  const scr = (w) => { const n = w.clone().project(cam);
    return [rect.left + (n.x * 0.5 + 0.5) * rect.width, rect.top + (-n.y * 0.5 + 0.5) * rect.height]; };
  const O = new V(); g.getWorldPosition(O); const Ol = toLocal(O);
  let best = null, bestDot = -2;
  g.traverse((o) => {
    if (o.isMesh && o.geometry && o.geometry.type === 'CylinderGeometry') {
      const C = new V(); o.getWorldPosition(C); const Cl = toLocal(C);
      const dx = Cl.x - Ol.x, dy = Cl.y - Ol.y, dz = Cl.z - Ol.z; const L = Math.hypot(dx, dy, dz);
      const dot = (dx * dir[0] + dy * dir[1]) / L;
      if (dot > bestDot) { bestDot = dot; best = {L: L, d: [dx / L, dy / L, dz / L]}; }
    } });
  if (!best) return null;
  const k = 2 * frac * best.L;  // the cylinder's centre is half way along the arrow
  const Gl = new V(Ol.x + best.d[0] * k, Ol.y + best.d[1] * k, Ol.z + best.d[2] * k);
  const Tl = new V(Gl.x + dir[0] * dist, Gl.y + dir[1] * dist, Gl.z);
  const s = scr(toWorld(Gl)), e = scr(toWorld(Tl));
  const el = document.elementFromPoint(s[0], s[1]);
  return {start: s, end: e, dot: bestDot, onCanvas: el === m.canvas};
}"""


JS_FRAME_MS = """() => new Promise((done) => {
  let n = 0; const t0 = performance.now();
  const f = () => { if (++n >= 5) done((performance.now() - t0) / 5); else requestAnimationFrame(f); };
  requestAnimationFrame(f); })"""


def wait_for_frames(page, below_ms=250.0, timeout=90.0):
    """Wait until the page renders frames in under `below_ms`: software WebGL compiles shaders and builds the
    first frames slowly (0.2-0.5 s each), and every mouse move waits for a frame."""
    t0 = time.time()
    ms = math.inf
    while time.time() - t0 < timeout:
        ms = page.evaluate(JS_FRAME_MS)
        if ms < below_ms:
            return ms
    raise AssertionError(f"the viewer still takes {ms:.0f} ms per frame after {timeout:g} s")


def mouse_drag_arrow(page, name, parent, direction, dist):
    """Press on the gizmo's arrow, move `dist` metres along `direction` (parent frame), release."""
    r = None
    for frac in (0.8, 0.9, 0.7, 0.6):  # a point of the arrow not covered by a label or another overlay
        r = page.evaluate(JS_ARROW_DRAG, [name, parent, list(direction), dist, frac])
        assert r is not None, f"gizmo {name} not found in the three.js scene"
        if r["onCanvas"] and r["dot"] > 0.99:
            break
    assert r["onCanvas"] and r["dot"] > 0.99, f"no free point on the arrow of {name}: {r}"
    (sx, sy), (ex, ey) = r["start"], r["end"]
    page.mouse.move(sx, sy)
    page.mouse.down()
    # Five moves on the way (each waits for a frame: about 0.5 s in software WebGL): the gizmo follows the
    # pointer's ray, not the sum of the steps, so more steps only cost time.
    page.mouse.move(ex, ey, steps=5)
    # As a hand does: rest at the end before letting go, so the gizmo (moved on the page's animation frames,
    # slow in software WebGL) has reached the pointer when the release is sent.
    for _ in range(3):
        page.evaluate(JS_FRAME_MS)
        page.mouse.move(ex, ey)
    page.mouse.up()


@pytest.fixture
def rest_api():
    """The REST API on a free port (uvicorn in a thread) for a loop given by the test."""
    from console.api.app import create_app
    from console.server import ApiThread

    servers = []

    def run(loop, token):
        servers.append(ApiThread(create_app(loop, token=token)))
        return servers[-1].base

    yield run
    for api in servers:
        api.stop()

@pytest.mark.browser
def test_browser_drags_a_tug_and_the_goal(page, rest_api):
    import urllib.parse

    import httpx

    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50).start()
    # follow=False: a camera following the barge (which drifts when a tug moves) would move the gizmos under the
    # mouse between computing where to press and pressing.
    scene = LiveScene(loop, port=0, follow=False).start()
    token = "scene-test-token-123"
    base = rest_api(loop, token)
    # An authorized client: viser's page told (its `websocket` parameter) to connect with a one-time ticket, as
    # the front door (console/door/relay.py, tested in test_viewer_security.py) does upstream.
    ws = f"ws://127.0.0.1:{scene.port}/?ticket={scene.issue_ticket('dashboard-0000abcd')}"
    try:
        page.goto(f"http://127.0.0.1:{scene.port}/?websocket={urllib.parse.quote(ws, safe='')}")
        page.wait_for_function("() => window.__viserMutable != null && "
                               "!document.body.innerText.includes('Connecting...')", timeout=20_000)
        page.wait_for_function("() => ['/barge', '/goal', '/barge/tug3'].every("
                               "(n) => window.__viserMutable.nodeRefFromName[n] != null)", timeout=20_000)
        wait_for_frames(page)

        # Tug 2 (at (0, 0.19), pushing -y) dragged 0.15 m along the barge's +x: its local y arrow.
        mouse_drag_arrow(page, "/barge/tug3", "/barge", (1.0, 0.0), 0.15)   # tug 3: the gizmo node carries its id
        t2 = wait_until(lambda: (lambda t: t if t.x > 0.05 else None)(tug(loop.snapshot, 3)), timeout=5.0)
        assert abs(t2.x - 0.15) < 0.04 and abs(t2.y - 0.19) < 1e-9, t2  # on the top edge, snapped
        assert abs(t2.theta_deg - math.degrees(math.atan2(t2.y, t2.x))) < 1e-9
        assert abs(t2.alpha_deg - (-90.0)) < 1e-9  # the inward normal of that edge

        # The goal gizmo (at the barge, no goal yet) dragged 1 m along the world x axis.
        mouse_drag_arrow(page, "/goal", "", (1.0, 0.0), 1.0)
        goal = wait_until(lambda: loop.snapshot.goal, timeout=5.0)
        assert abs(goal[0] - 1.0) < 0.25 and abs(goal[1]) < 1e-6 and abs(goal[2]) < 1e-6, goal
        assert loop.snapshot.mode == "track"

        r = httpx.get(f"{base}/api/state", headers={"Authorization": f"Bearer {token}"}, timeout=5.0)
        assert r.status_code == 200, r.text
        st = r.json()
        rt2 = next(t for t in st["tugs"] if t["id"] == 3)
        assert abs(rt2["x"] - t2.x) < 1e-9 and abs(rt2["alpha_deg"] + 90.0) < 1e-9
        assert np.allclose(st["goal"], goal)
        assert not scene.notices  # nothing was refused
        assert [v.station for v in scene.views()] == ["dashboard-0000abcd"]

        # Cost with one browser connected, the barge moving: the loop's tick and the scene's update.
        time.sleep(2.0)
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "scene.png"))
        perf = {"scene": scene.stats(), "loop": loop.snapshot.stats.as_dict()}
        (ARTIFACTS / "scene-perf.json").write_text(json.dumps(perf, indent=2))
        print("\nscene perf:", json.dumps(perf))
        # 50 Hz = 20 ms: the loop's typical tick keeps its period with a browser drawing the scene. A tick's time
        # is wall time, so beside other processes its tail is the OS's scheduling (a p99 of 26 ms beside two
        # CPU-bound processes): the tail is held to three periods, which a scene update holding the GIL for
        # periods would still break.
        assert perf["loop"]["tick_ms_p50"] < 20.0, perf["loop"]
        assert perf["loop"]["tick_ms_p99"] < 60.0, perf["loop"]
    finally:
        scene.stop()
        loop.stop()


@pytest.mark.process
def test_tug_labels_show_link_state():
    """Live tugs: the label reads the link state and arming; a sim tug shows just its name."""
    import viser
    server = viser.ViserServer(port=0, verbose=False)
    try:
        view = SceneView(server, hull_vertices=[[-1, -0.5], [1, -0.5], [1, 0.5], [-1, 0.5]])
        base = dict(x=1.0, y=0.0, theta_deg=0.0, alpha_deg=180.0, u_max=5.0, thrust=1.0, saturated=False,
                    enabled=True, available=True)
        state = Snapshot.at(0.0, (0.0, 0.0, 0.0), tugs=(
            TugState(id=1, name="tug-1", link="sim", **base),
            TugState(id=2, name="tug-2", link="LOST", armed=False, accepted=False, **(base | {"available": False})),
            TugState(id=7, name="bow", link="OK", armed=True, accepted=True, **base)))
        view.draw(state)
        texts = {i: view._tugs[i]["label"].text for i in (1, 2, 7)}
        # The id (a live tug's system id); the name beside it when it says more than tug-<id>.
        assert texts == {1: "T1", 2: "T2 LOST disarmed (accept?)", 7: "T7 bow OK armed"}
    finally:
        server.stop()


@pytest.mark.browser
def test_browser_drag_through_the_front_door(page, tmp_path):
    """The operator's real path: sign in (session cookie), open /viewer/ on the API port (the relay), drag the goal
    gizmo. The release waits for the browser's last throttled update, so the goal is where the mouse let go."""
    from console.server import ApiThread, build, close_services

    token = "scene-front-door-token"
    svc = build(load_scenario("paper-sim"), rate_hz=50, host="127.0.0.1", viewer_port=0, recordings_dir=tmp_path,
                record=False, viewer=True, token=token)
    api = ApiThread(svc.app)
    try:
        r = page.context.request.post(api.base + "/api/session", headers={"Authorization": f"Bearer {token}"})
        assert r.status == 200
        station = r.json()["station"]
        # A cookie session opens the viewer as itself with a one-time pass (what the dashboard asks for).
        r = page.context.request.post(api.base + "/api/viewer/pass", headers={"X-Tugswarm-CSRF": r.json()["csrf"]})
        assert r.status == 200, r.text()
        page.goto(api.base + "/viewer/")
        page.wait_for_function("() => window.__viserMutable != null && "
                               "!document.body.innerText.includes('Connecting...')", timeout=30_000)
        page.wait_for_function("() => ['/barge', '/goal'].every("
                               "(n) => window.__viserMutable.nodeRefFromName[n] != null)", timeout=30_000)
        wait_for_frames(page)
        view = wait_until(lambda: (svc.scene.views(station) or [None])[0], timeout=10.0)
        view.follow.value = False  # the camera must not move the gizmo under the mouse
        mouse_drag_arrow(page, "/goal", "", (1.0, 0.0), 1.0)
        goal = wait_until(lambda: svc.loop.snapshot.goal, timeout=15.0)
        assert abs(goal[0] - 1.0) < 0.25 and abs(goal[1]) < 1e-6, goal
        assert svc.loop.snapshot.command["station"] == station
    finally:
        api.stop()
        close_services(svc)


@pytest.mark.process
def test_a_stalled_loop_refuses_the_viewers_goal_but_not_its_estop(live):
    """One gateway for REST and the viewer (console/loop/gateway.py): while the watchdog reports a stall, a goal
    released in the viewer is refused 503 with the watchdog's reason (shown to that client) and never reaches the
    loop; the viewer's E-STOP still goes in."""
    from types import SimpleNamespace

    from console.loop.watchdog import WatchdogStatus

    loop, scene, cv = live
    stalled = WatchdogStatus(False, "control loop stalled: no tick for 1.00 s (limit 0.50 s)", 1.0)
    scene.gateway.watchdog = SimpleNamespace(status=lambda: stalled)
    fut = cv._on_goal_released((3.0, 2.0, 0.0), yaw_quat(0.3))
    with pytest.raises(Refused) as e:
        fut.result(2.0)
    assert e.value.status == 503 and "stalled" in e.value.reason
    step_until(scene, lambda: any("503" in title and "stalled" in body for title, body in cv.notices))
    assert loop.snapshot.goal is None and loop.snapshot.mode == "hold"
    click(live.client, live.client.gui_uuid("E-STOP"))
    wait_until(lambda: loop.snapshot.estop and loop.snapshot.mode == "estop")
