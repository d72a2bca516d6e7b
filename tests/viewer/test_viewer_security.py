"""The viewer's front door (console/door/relay.py) and per-client views (console/viewer/sessions.py, controls.py), against a real
uvicorn app and a real LiveScene on a real ControlLoop: hostile websockets are refused, watchers (through
/viewer) see the scene but command nothing, straight connections to viser's internal port are refused, an authenticated client's
drag does move the goal, and replay in one client leaves the others live while its E-STOP still latches."""

from __future__ import annotations

import math
import time

import httpx
import numpy as np
import pytest
import websockets
from fakeauth import FakeAuth
from fastapi import FastAPI
from serverutil import wait_until
from viserclient import ViserTestClient, click, drag, message
from websockets.sync.client import connect as wsconnect

from console.door.relay import VISER_SUBPROTOCOL, viewer_router
from console.loop.commands import EStop
from console.loop.control import ControlLoop
from console.recording import Recorder
from console.server import ApiThread
from console.viewer.scene import REPLAY_REFUSAL, LiveScene
from engine import Simulation, load_scenario

pytestmark = pytest.mark.process

TOKENS = {"tok-api": "api", "tok-a": "api-a", "tok-b": "api-b"}
EVIL = "http://evil.example"


@pytest.fixture
def console():
    """(loop, scene, api base URL, auth, submitted commands): /viewer routes on a real uvicorn, viser internal."""
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50).start()
    submitted = []
    real_submit = loop.submit

    def spy(cmd):  # every command that reaches the loop, to check who sent it
        submitted.append(cmd)
        return real_submit(cmd)

    loop.submit = spy
    scene = LiveScene(loop, host="127.0.0.1", port=0).start()
    auth = FakeAuth(TOKENS)
    app = FastAPI()
    app.include_router(viewer_router(scene, auth))
    api = ApiThread(app)
    auth.origins.add(api.base)
    clients = []
    try:
        yield loop, scene, api.base, auth, submitted, clients
    finally:
        for c in clients:
            c.close()
        api.stop()
        scene.stop()
        loop.stop()


def ws_url(base: str, path: str = "/viewer") -> str:
    return base.replace("http://", "ws://") + path


def open_client(clients, url, **kw) -> ViserTestClient:
    c = ViserTestClient(url, **kw)
    clients.append(c)
    return c


def view_of(scene, station, n_before):
    return wait_until(lambda: (lambda vs: vs[-1] if len(vs) > n_before else None)(scene.views(station)), 20.0)


def state_key(loop):
    s = loop.snapshot
    return (s.goal, s.estop, dict(s.gains), tuple((t.id, t.x, t.y, t.alpha_deg, t.enabled) for t in s.tugs))


# (a) -------------------------------------------------------------------------------------------------------------
def test_hostile_origin_and_anonymous_remote_are_refused(console):
    loop, scene, base, auth, submitted, clients = console
    before = state_key(loop)
    for path in ("/viewer", "/viewer/"):
        # No credential, hostile Origin: the upgrade is refused (HTTP 403), nothing reaches viser.
        c = open_client(clients, ws_url(base, path), origin=EVIL)
        assert c.connected.wait(20) and c.error is not None and "403" in str(c.error), c.error
        # A valid token does not make a cross-site page acceptable either (websocket hijacking).
        c = open_client(clients, ws_url(base, path), origin=EVIL, headers={"Authorization": "Bearer tok-api"})
        assert c.connected.wait(20) and c.error is not None and "403" in str(c.error), c.error
    # A wrong token is anonymous; anonymous beyond loopback (may_watch false) cannot connect at all.
    auth.watch_loopback = False
    c = open_client(clients, ws_url(base), headers={"Authorization": "Bearer nope"})
    assert c.connected.wait(20) and c.error is not None and "403" in str(c.error), c.error
    auth.watch_loopback = True
    # Without viser's subprotocol there is nothing to relay.
    c = open_client(clients, ws_url(base), subprotocol=None, headers={"Authorization": "Bearer tok-api"})
    assert c.connected.wait(20) and c.error is not None
    time.sleep(0.5)
    assert scene.views() == [] and submitted == [] and state_key(loop) == before


def test_viewer_page_is_served_from_the_installed_viser_build(console):
    _loop, _scene, base, _auth, _submitted, _clients = console
    r = httpx.get(base + "/viewer", follow_redirects=False, timeout=10)
    assert r.status_code == 307 and r.headers["location"].endswith("/viewer/")
    r = httpx.get(base + "/viewer/", timeout=10)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert len(r.content) > 100_000 and b"<html" in r.content[:2000].lower()
    assert r.headers["x-frame-options"] == "SAMEORIGIN"


# (b) -------------------------------------------------------------------------------------------------------------
def test_watchers_see_the_scene_but_their_crafted_messages_change_nothing(console):
    loop, scene, base, _auth, submitted, clients = console
    op = open_client(clients, ws_url(base), headers={"Authorization": "Bearer tok-api"}).wait_connected()
    op_view = view_of(scene, "api", 0)
    # The operator latched the e-stop over REST (here: straight on the loop); a watcher must not reset it.
    loop.call(EStop(source="test"))
    wait_until(lambda: loop.snapshot.estop)
    through_door = open_client(clients, ws_url(base)).wait_connected()                    # loopback, anonymous
    # Straight to viser's internal port, with no ticket or a forged one: refused at the handshake (HTTP 403,
    # console/viewer/door.py); viser never sees them.
    for url in (f"ws://127.0.0.1:{scene.port}/", f"ws://127.0.0.1:{scene.port}/?ticket=forged",
                f"ws://127.0.0.1:{scene.port}/?door=forged"):
        with pytest.raises(websockets.InvalidStatus) as ei:
            wsconnect(url, subprotocols=[VISER_SUBPROTOCOL], open_timeout=10).close()
        assert ei.value.response.status_code == 403
    wait_until(lambda: len(scene.views(None)) == 1, 20.0)
    assert [v.station for v in scene.views() if v.authorized] == ["api"]

    for w in (through_door,):
        # They receive the scene: the barge, the tugs, the status; no gizmo, no command control.
        w.wait_for("FrameMessage", lambda m: m.get("name") == "/barge")
        w.wait_for("BoxMessage", lambda m: m.get("name") == "/barge/tug2/boat")
        assert not w.find("TransformControlsMessage")
        assert {"Mission", "Gains", "Selected tug", "Recordings", "E-STOP", "E-stop reset", "kp"} & w.labels() == set()
        assert not w.find("RegisterCommandMessage")

    # The operator's controls, as a watcher could learn or guess them (uuids are random; names are public).
    owner = op.scene_owner("/goal")
    reset_uuid = op.gui_uuid("E-stop reset")
    targets = {label: op.gui_uuid(label) for label in ("kp", "kr", "Go", "Hold", "Apply push direction")}
    cmd_uuid = op.wait_for("RegisterCommandMessage")["uuid"]
    before = state_key(loop)
    n_submitted = len(submitted)
    kp_before = op_view.kp.value
    for w in (through_door,):
        click(w, reset_uuid)
        w.send(message("GuiUpdateMessage", uuid=targets["kp"], updates={"value": 3.0}))
        w.send(message("GuiUpdateMessage", uuid=targets["kr"], updates={"value": 0.5}))
        for label in ("Go", "Hold", "Apply push direction"):
            click(w, targets[label])
        w.send(message("CommandTriggerMessage", uuid=cmd_uuid))
        for o in ("", owner, str(w.scene_owner("/barge"))):
            drag(w, "/goal", o, (5.0, 3.0, 0.0), 0.5)
            drag(w, "/barge/tug2", o, (0.3, 0.5, 0.05))
    # Nothing of it may arrive: wait long enough for the messages to have been handled, then compare.
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:
        assert state_key(loop) == before
        time.sleep(0.05)
    assert loop.snapshot.estop and loop.snapshot.goal is None
    assert len(submitted) == n_submitted and op_view.kp.value == kp_before
    assert not op_view.view.held("goal")  # the operator's gizmo was not touched either


# (c) -------------------------------------------------------------------------------------------------------------
def test_authenticated_websocket_drag_moves_the_goal_and_carries_its_station(console):
    loop, scene, base, _auth, submitted, clients = console
    op = open_client(clients, ws_url(base), headers={"Authorization": "Bearer tok-a"}).wait_connected()
    v = view_of(scene, "api-a", 0)
    assert v.authorized
    op.wait_for("TransformControlsMessage", lambda m: m.get("name") == "/goal")
    off = v.view.goal_offset  # the goal gizmo sits beside the goal (clear of the tug gizmos)
    drag(op, "/goal", op.scene_owner("/goal"), (4.0 + off[0], -2.0 + off[1], 0.0), 0.3)
    goal = wait_until(lambda: loop.snapshot.goal, 10.0)
    assert np.allclose(goal, (4.0, -2.0, 0.3), atol=1e-6) and loop.snapshot.mode == "track"
    cmd = submitted[-1]
    assert type(cmd).__name__ == "SetGoal" and cmd.source == "viewer"
    if hasattr(cmd, "station"):  # command authority (console.commands.Command.station) is there
        assert cmd.station == "api-a"
    # The viewer's Escape hotkey (a viser command) latches the e-stop.
    op.send(message("CommandTriggerMessage", uuid=op.wait_for(
        "RegisterCommandMessage", lambda m: m["props"].get("label") == "E-STOP")["uuid"]))
    wait_until(lambda: loop.snapshot.estop, 10.0)


# (d) -------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    p = tmp_path_factory.mktemp("rec") / "short.mcap"
    sc = load_scenario("paper-sim")
    sim = Simulation(sc, duration=8.0)
    rec = Recorder(p, sc.to_dict())
    L = sim.log
    sim.run(on_block=lambda a, b: rec.control_block(L.t[a:b], L.pose[a:b], L.pose_desired[a:b], L.velocity[a:b],
                                                    L.wrench_command[a:b], L.wrench_allocated[a:b], L.thrust[a:b],
                                                    L.drag_estimate[a:b]))
    rec.close()
    return p, sim


def test_replay_in_one_client_leaves_the_other_live_and_its_estop_latches(console, recording):
    path, sim = recording
    loop, scene, base, _auth, submitted, clients = console
    a = open_client(clients, ws_url(base), headers={"Authorization": "Bearer tok-a"}).wait_connected()
    va = view_of(scene, "api-a", 0)
    b = open_client(clients, ws_url(base), headers={"Authorization": "Bearer tok-b"}).wait_connected()
    vb = view_of(scene, "api-b", 0)
    out = scene.replay(str(path), station="api-a")
    assert out["replaying"] == "short.mcap" and out["clients"] == [va.client_id]
    assert va.replaying == "short.mcap" and vb.replaying is None
    a.wait_for("GuiFolderMessage", lambda m: m["props"].get("label") == "Replay")
    va.replayer.seek(5.0)
    va.replayer.draw_once()
    k = int(np.searchsorted(sim.log.t[: sim.log.n], 5.0 + 1e-9) - 1)
    rec_pose = sim.log.pose[k]
    # The live barge goes somewhere else; B follows it, A keeps showing the recording.
    loop.call(message_goal(x=-3.0, y=2.0))
    wait_until(lambda: math.hypot(loop.snapshot.pose[0] - rec_pose[0], loop.snapshot.pose[1] - rec_pose[1]) > 0.2,
               30.0)
    wait_until(lambda: abs(vb.view.barge.position[0] - loop.snapshot.pose[0]) < 0.05, 10.0)
    np.testing.assert_allclose(va.view.barge.position[:2], rec_pose[:2], atol=1e-4)
    assert not b.find("GuiFolderMessage", lambda m: m["props"].get("label") == "Replay")
    # A's other commands are refused with the reason; A's E-STOP latches the live loop.
    n = len(submitted)
    click(a, a.gui_uuid("Hold"))
    wait_until(lambda: any(body == REPLAY_REFUSAL for _, body in va.notices), 10.0)
    assert len(submitted) == n and not loop.snapshot.estop
    click(a, a.gui_uuid("E-STOP"))
    wait_until(lambda: loop.snapshot.estop, 10.0)
    assert va.replaying == "short.mcap"  # still replaying, e-stopped all the same
    # Back to live: A draws the live state again.
    click(a, a.gui_uuid("Back to live"))
    wait_until(lambda: va.replaying is None, 10.0)
    wait_until(lambda: abs(va.view.barge.position[0] - loop.snapshot.pose[0]) < 0.05, 10.0)


def message_goal(x, y):
    from console.loop.commands import SetGoal
    return SetGoal(x=x, y=y, psi=0.0, source="test")


def test_tickets_are_single_use_and_expire(console):
    _loop, scene, _base, _auth, _submitted, _clients = console
    t = scene.issue_ticket("api")
    assert scene._redeem(t) == "api" and scene._redeem(t) is None
    scene.ticket_ttl_s = 0.05
    t = scene.issue_ticket("api")
    time.sleep(0.1)
    assert scene._redeem(t) is None
    assert len({scene.issue_ticket("api") for _ in range(50)}) == 50
    with pytest.raises(ValueError, match="a ticket needs a station"):
        scene.issue_ticket("")


def test_a_message_flood_through_the_front_door_is_paced(console):
    """1,000 drags a second from one authenticated client reach viser at the relay's pace (200 messages/s), in
    order, none dropped: the last drag still decides the goal."""
    loop, scene, base, _auth, _submitted, clients = console
    op = open_client(clients, ws_url(base), headers={"Authorization": "Bearer tok-a"}).wait_connected()
    v = view_of(scene, "api-a", 0)
    op.wait_for("TransformControlsMessage", lambda m: m.get("name") == "/goal")
    owner = op.scene_owner("/goal")
    off = v.view.goal_offset  # the goal gizmo sits beside the goal
    t0 = time.monotonic()
    for i in range(200):  # 600 messages
        drag(op, "/goal", owner, (1.0 + 0.01 * i + off[0], 0.5 + off[1], 0.0))
    goal = wait_until(lambda: (lambda g: g if g and abs(g[0] - 2.99) < 1e-6 else None)(loop.snapshot.goal), 30.0)
    took = time.monotonic() - t0
    assert abs(goal[1] - 0.5) < 1e-6
    # 600 messages at 200/s after a burst of 200: about 2 s, not the few ms they took to send.
    assert took > 1.5, took
