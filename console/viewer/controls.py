"""`ClientView`: one viewer client's own view and, when it is authorized, its controls (Mission, Gains,
Selected tug, Recordings, E-STOP); every command carries its station and only enqueues (never waits)."""

from __future__ import annotations

import asyncio
import math
import threading
import time
from collections import deque
from concurrent.futures import Future
from dataclasses import fields
from typing import TYPE_CHECKING

import numpy as np

from console.loop.commands import EStop, EStopReset, Hold, Refused, SetGains, SetGoal, SetTug
from engine.heading import compass_rounded, pose_text, psi_of_compass
from engine.ops import wrap_angle

from .drawing import SceneError, SceneView
from .fleet import build_fleet_controls
from .panels import UNDO_DEPTH, LayoutUndo, build_recordings_panel
from .placement import build_placement_controls
from .replay import Replayer, ReplaySource
from .sessions_conn import _broadcast_backlog_end, _broadcast_cursor
from .shapes import quat_yaw, yaw_quat

if TYPE_CHECKING:
    from .sessions import LiveScene

__all__ = ["RELEASE_SETTLE_S", "REPLAY_REFUSAL", "UNDO_DEPTH", "ClientView"]

#: How long a client waits for viser's broadcast replay before minimizing its panel again anyway (s).
_PANEL_SETTLE_MAX_S = 2.0

#: Why a replaying client's commands (other than E-STOP) are refused.
REPLAY_REFUSAL = "replaying: press 'Back to live' before commanding"
#: After a gizmo's release, the browser's last throttled position update may still be on its way (s).
RELEASE_SETTLE_S = 0.2


def _tug_option(t) -> str:
    """The tug's entry in the viewer's "Selected tug" dropdown: "2 (tug-2)" (the id first)."""
    name = t.name
    return f"{t.id} ({name})" if name else str(t.id)





_STATION_FIELD: dict[type, bool] = {}


def _with_station(cls, station: str | None, **kw):
    """cls(**kw), with station=<station> when the command dataclass has that field (console.commands.Command
    gains it with command authority; until then commands carry no station)."""
    has = _STATION_FIELD.get(cls)
    if has is None:
        has = _STATION_FIELD[cls] = any(f.name == "station" for f in fields(cls))
    if has and station is not None:
        kw["station"] = station
    return cls(**kw)


class ClientView:
    """One viewer client's view of a LiveScene: its own SceneView in the client's scope, and for an authorized
    client (station not None) the gizmos and command controls. Built by LiveScene when the client connects."""

    def __init__(self, live: LiveScene, client, station: str | None, *, follow: bool = True,
                 embedded: bool = False) -> None:
        self.live = live
        self.loop = live.loop
        self.client = client
        self.client_id = client.client_id
        self.station = station
        self.authorized = station is not None
        self.notices: deque = deque(maxlen=50)   # (title, body) sent to this client, newest last
        self.replayer: Replayer | None = None     # while this client replays
        self.lock = threading.RLock()             # a live draw vs a switch to or from replay
        self.closed = False
        self._follow_at: np.ndarray | None = None
        self._follow_sent = 0.0
        self._tug_ids: tuple = ()
        self._sel_key: tuple | None = None
        self._drag_gen: dict[str, int] = {}       # gizmo key -> drags begun (a release waits, then checks)
        self.embedded = bool(embedded)            # shown inside the dashboard (its panel starts minimized)
        self._replay_end: int | None = None       # viser's last broadcast message id when this client connected
        self._panel_settled_at: float | None = None   # embedded: minimize again by then at the latest
        self.camera_target: tuple[float, float] | None = None   # where centre_camera last pointed it (x, y)
        self._goal_key: tuple | None = None
        snap = self.loop.snapshot
        gui = client.gui
        self.centre_btn = self._build_centre(snap)
        with gui.add_folder("View", order=60, expand_by_default=False):
            self.follow = gui.add_checkbox("camera follows barge", follow)
        if self.authorized:
            self._build_controls(snap)
            if self.live.rec_store is not None:
                self.rec_dd = build_recordings_panel(self, self.live.rec_store)
            build_placement_controls(self)
            if snap.plant == "live":
                build_fleet_controls(self)
        sc = self.loop.scenario
        self.view = SceneView(client, hull_vertices=snap.hull, extent=live.extent, workspace=sc.workspace,
                              interactive=self.authorized,
                              tug_callback=self._tug_cb if self.authorized else None,
                              goal_callback=self._goal_cb if self.authorized else None, cache=live.cache)

    # GUI controls (authorized clients only) ---------------------------------------------------------------
    def _build_controls(self, snap) -> None:
        gui = self.client.gui
        with gui.add_folder("Mission", order=20):
            g = snap.goal if snap.goal is not None else snap.pose
            self.gx = gui.add_number("goal x (m)", float(round(g[0], 3)), step=0.1)
            self.gy = gui.add_number("goal y (m)", float(round(g[1], 3)), step=0.1)
            self.gpsi = gui.add_number("heading (HDG, deg)", compass_rounded(g[2], 2), step=1.0, min=0.0, max=360.0,
                                        hint="compass heading: 000 north, 090 east (clockwise)")
            self.regulate = gui.add_checkbox("regulate (no trapezoid)", False)
            self.go = gui.add_button("Go", color="green", icon=None)
            self.hold_btn = gui.add_button("Hold")
            self.estop_btn = gui.add_button("E-STOP", color="red", hint="Latch the e-stop (also: Escape)")
            self.reset_btn = gui.add_button("E-stop reset", color="gray")
        with gui.add_folder("Gains", order=25):
            kp, kr = float(snap.gains["kp"]), float(snap.gains["kr"])
            self.kp = gui.add_slider("kp", 0.0, max(20.0, 2 * kp), 0.01, kp)
            self.kr = gui.add_slider("kr", 0.0, max(10.0, 2 * kr), 0.01, kr)
        with gui.add_folder("Selected tug", order=27):
            ids = [_tug_option(t) for t in snap.tugs] or ["-"]
            self.tug_sel = gui.add_dropdown("tug", ids, initial_value=ids[0])
            a0 = snap.tugs[0].alpha_deg if snap.tugs else 0.0
            self.tug_alpha = gui.add_slider("push direction (deg)", -180.0, 180.0, 1.0,
                                            float(round(math.degrees(wrap_angle(math.radians(a0))))))
            self.tug_apply = gui.add_button("Apply push direction")
            self.tug_enabled = gui.add_checkbox("enabled", bool(snap.tugs[0].enabled) if snap.tugs else True)
            self.undo = LayoutUndo(self)
            self.undo_btn = self.undo.button
        self._tug_ids = tuple(ids)
        # Escape anywhere in the viewer page (outside text inputs: viser's hotkeys skip those) latches the e-stop.
        self.estop_key = gui.add_command("E-STOP", description="Latch the e-stop", hotkey="escape")


        async def on_go(ev):
            self.submit_goal(float(self.gx.value), float(self.gy.value), psi_of_compass(float(self.gpsi.value)),
                             bool(self.regulate.value))

        async def on_hold(ev):
            self._submit(self._cmd(Hold), "hold", None, "Hold")

        async def on_estop(ev):
            self.estop()

        async def on_reset(ev):
            self._submit(self._cmd(EStopReset), "estop", None, "E-stop reset")

        async def on_gain(ev):
            if ev.client is None:  # our own sync from the snapshot
                return
            self._submit(self._cmd(SetGains, kp=float(self.kp.value), kr=float(self.kr.value)), "gains", None,
                         "Gains")

        async def on_sel(ev):
            self._sync_selected(force=True)

        async def on_apply(ev):
            tid = self._selected_id()
            if tid is not None:
                self.undo.submit(tid, self._cmd(SetTug, id=tid, alpha=math.radians(float(self.tug_alpha.value))),
                                    f"Tug {tid} push direction")

        async def on_enabled(ev):
            tid = self._selected_id()
            if ev.client is None or tid is None:
                return
            self.undo.submit(tid, self._cmd(SetTug, id=tid, enabled=bool(self.tug_enabled.value)),
                                f"Tug {tid} {'enable' if self.tug_enabled.value else 'disable'}")

        self._EStop = EStop
        self.go.on_click(on_go)
        self.hold_btn.on_click(on_hold)
        self.estop_btn.on_click(on_estop)
        self.estop_key.on_trigger(on_estop)
        self.reset_btn.on_click(on_reset)
        self.kp.on_update(on_gain)
        self.kr.on_update(on_gain)
        self.tug_sel.on_update(on_sel)
        self.tug_apply.on_click(on_apply)
        self.tug_enabled.on_update(on_enabled)

    def _selected_id(self) -> int | None:
        try:
            return int(str(self.tug_sel.value).split()[0])   # "2 (tug-2)": the id first
        except (TypeError, ValueError, IndexError):
            return None

    def _sync_selected(self, force: bool = False) -> None:
        snap = self.loop.snapshot
        ids = tuple(_tug_option(t) for t in snap.tugs) or ("-",)
        if ids != self._tug_ids:
            self._tug_ids = ids
            self.tug_sel.options = ids
            if self.tug_sel.value not in ids:
                self.tug_sel.value = ids[0]
            force = True
        tid = self._selected_id()
        t = next((t for t in snap.tugs if t.id == tid), None)
        if t is None:
            return
        key = (t.id, round(t.alpha_deg, 3), t.enabled)
        if force or key != self._sel_key:
            self._sel_key = key
            self.tug_alpha.value = float(round(math.degrees(wrap_angle(math.radians(t.alpha_deg)))))
            self.tug_enabled.value = bool(t.enabled)

    # Commands -----------------------------------------------------------------------------------------------
    def _cmd(self, cls, **kw):
        return _with_station(cls, self.station, source="viewer", **kw)

    def _submit(self, cmd, kind: str, key: str | None, what: str) -> Future:
        """Enqueue a command; its result comes back through the scene's results queue (never blocks).
        Watchers command nothing; a replaying client only its E-STOP (the e-stop always wins)."""

        if not self.authorized or self.closed:
            return self._resolved(key, what, exc=Refused(403, "this viewer is watching only: sign in to command"))
        if self.replayer is not None and not isinstance(cmd, EStop):
            return self._resolved(key, what, exc=Refused(409, REPLAY_REFUSAL))
        return self._tell_result(self.live.gateway.submit(cmd), kind, key, what)

    def _tell_result(self, fut: Future, kind: str, key: str | None, what: str) -> Future:
        """Have the scene's update thread tell this client how `fut` ends (a failure as a red notification)."""
        fut.add_done_callback(lambda f: self.live._results.put((self, kind, key, f, what)))
        return fut

    def _resolved(self, key, what, exc=None, result=None) -> Future:
        fut: Future = Future()
        if exc is not None:
            fut.set_exception(exc)
        else:
            fut.set_result(result)
        self.live._results.put((self, "local", key, fut, what))
        return fut

    def estop(self) -> Future:
        """Latch the live loop's e-stop (also while this client replays a recording)."""

        return self._submit(self._cmd(EStop), "estop", None, "E-stop")

    def submit_goal(self, x: float, y: float, psi: float, regulate: bool = False) -> Future:

        return self._submit(self._cmd(SetGoal, x=x, y=y, psi=psi, regulate=regulate), "goal", "goal",
                            f"Goal {pose_text(x, y, psi)}")

    def _tug_cb(self, tug_id: int):
        key = f"tug:{tug_id}"

        async def cb(event) -> None:
            h = event.target
            if event.phase == "start":
                self._drag_gen[key] = self._drag_gen.get(key, 0) + 1
                self.view.hold(key)
            elif event.phase == "update":
                if key not in self.view._hold:
                    self.view.hold(key)
                p = np.asarray(h.position, dtype=float)
                if p[:2].any():
                    self.view.preview_snap(self.loop.scenario.hull.project(p[:2])[1])
            elif event.phase == "end":
                if not await self._settled(key):
                    return
                self.view.preview_snap(None)
                self._on_tug_released(tug_id, tuple(h.position), tuple(h.wxyz))
        return cb

    async def _goal_cb(self, event) -> None:
        h = event.target
        if event.phase == "start":
            self._drag_gen["goal"] = self._drag_gen.get("goal", 0) + 1
        if event.phase in ("start", "update"):
            if "goal" not in self.view._hold:
                self.view.hold("goal")
            if event.phase == "update":  # the ghost follows the gizmo (which sits beside the goal)
                self.view.preview_goal(tuple(h.position), tuple(h.wxyz))
        elif event.phase == "end" and await self._settled("goal"):
            x, y, psi = self.view.goal_from_handle(tuple(h.position), tuple(h.wxyz))
            self._on_goal_released((x, y, 0.0), yaw_quat(psi))

    async def _settled(self, key: str) -> bool:
        """After a gizmo's release, wait RELEASE_SETTLE_S for the browser's last throttled position update (it
        can arrive after the drag-end message, most of all through the relay on a busy machine); False if a new
        drag of the same gizmo began meanwhile (that drag's release decides)."""
        gen = self._drag_gen.get(key, 0)
        await asyncio.sleep(RELEASE_SETTLE_S)
        return self._drag_gen.get(key, 0) == gen

    def _on_tug_released(self, tug_id: int, position, wxyz=None) -> Future:
        """A tug gizmo was released at `position` (barge frame): snap it to the hull along its ray and ask for
        that contact with the inward-normal push direction; a yaw-ring turn (wxyz) asks for that push direction.
        Returns the command's Future; the gizmo follows the loop's answer (snaps back on refusal)."""

        key = f"tug:{tug_id}"
        self.view.hold(key)
        snap = self.loop.snapshot
        t = next((t for t in snap.tugs if t.id == tug_id), None)
        if t is None:
            return self._resolved(key, f"Tug {tug_id}", Refused(404, f"no tug with id {tug_id}"))
        p = np.asarray(position, dtype=float).reshape(-1)
        moved = math.hypot(p[0] - t.x, p[1] - t.y) > 1e-3
        yaw = None if wxyz is None else quat_yaw(wxyz)
        turned = yaw is not None and abs(wrap_angle(yaw - math.radians(t.alpha_deg))) > math.radians(0.5)
        if moved:
            if math.hypot(p[0], p[1]) < 1e-6:
                return self._resolved(key, f"Tug {tug_id}",
                                      Refused(422, "the tug was dropped on the barge's centre: no ray to the hull"))
            theta, _ = self.loop.scenario.hull.project(p[:2])
            cmd = self._cmd(SetTug, id=tug_id, theta=float(theta), snap_normal=not turned,
                            alpha=yaw if turned else None)
            what = f"Tug {tug_id} move to {math.degrees(theta):.0f} deg"
        elif turned:
            assert yaw is not None   # turned implies a yaw
            cmd = self._cmd(SetTug, id=tug_id, alpha=float(yaw))
            what = f"Tug {tug_id} push direction {math.degrees(yaw):.0f} deg"
        else:
            return self._resolved(key, f"Tug {tug_id}", result=None)
        return self.undo.submit(tug_id, cmd, what)

    def _on_goal_released(self, position, wxyz=None, regulate: bool | None = None) -> Future:
        """The goal gizmo was released at `position` (world): ask for that goal (the loop validates it, as
        for REST); on refusal the gizmo goes back to the current goal."""
        self.view.hold("goal")
        p = np.asarray(position, dtype=float).reshape(-1)
        snap = self.loop.snapshot
        psi = quat_yaw(wxyz) if wxyz is not None else (snap.goal[2] if snap.goal is not None else snap.pose[2])
        reg = bool(self.regulate.value) if regulate is None else regulate
        self.gx.value, self.gy.value = float(round(p[0], 3)), float(round(p[1], 3))
        self.gpsi.value = compass_rounded(psi, 2)
        return self.submit_goal(float(p[0]), float(p[1]), float(psi), reg)

    def notify(self, title: str, body: str, *, color: str = "red") -> None:
        self.notices.append((title, body))
        self.live.notices.append((title, body))
        try:
            self.client.add_notification(title, body, auto_close_seconds=8.0, color=color)
        except Exception:  # a client that just left
            pass

    # Camera, embedding, layout undo, goal fields (issue 13) -----------------------------------------------
    def _build_centre(self, snap):
        """"Centre on barge": a button at the top of the panel (every client: it moves only this client's camera),
        and the key C for an operator's client (watchers get no commands at all)."""
        gui = self.client.gui
        hull = np.asarray(snap.hull if snap.hull else [(0.6, 0.2)], dtype=float).reshape(-1, 2)
        self._camera_r = max(0.3, float(np.max(np.hypot(hull[:, 0], hull[:, 1]))))
        btn = gui.add_button("Centre on barge", order=1, hint="Point the camera at the barge"
                             + (" (also: key C)" if self.authorized else ""))

        async def on_centre(ev):
            self.centre_camera()

        btn.on_click(on_centre)
        if self.authorized:
            gui.add_command("Centre on barge", description="Point the camera at the barge",
                            hotkey="C").on_trigger(on_centre)
        return btn

    def centre_camera(self, pose=None) -> tuple[float, float] | None:
        """Point this client's camera at the barge: at `pose`, else where this client's view last drew it (live
        or replayed), else the loop's. From behind and above, at a distance scaled to the hull (for paper-sim
        the view the scene opens with). Returns the point looked at (None: the client cannot be moved now)."""
        if pose is None:
            view = getattr(self, "view", None)
            pose = view.drawn_pose() if view is not None else None
        if pose is None:
            pose = self.loop.snapshot.pose
        x, y, r = float(pose[0]), float(pose[1]), self._camera_r
        try:
            cam = self.client.camera
            cam.position = (x, y - 2.2 * r, 4.0 * r)
            cam.look_at = (x, y, 0.0)   # after position: position moves look_at along with it
        except (AssertionError, ValueError, AttributeError, RuntimeError):  # no camera yet, or the client left
            return None
        self._follow_at = np.array([x, y, 0.0])  # "follow" goes on from here
        self.camera_target = (x, y)
        return self.camera_target

    def on_connected(self) -> None:
        """Right after the first frame: the camera on the barge where it is now (not where the scenario began),
        and, inside the dashboard, the panel minimized so that the scene shows (one click opens it)."""
        self.centre_camera(self.loop.snapshot.pose)
        if self.embedded:
            self._minimize_panel()
            # The server's default layout (panel expanded) reaches this client in viser's broadcast replay, on
            # another task than this client's own messages, and the browser applies whichever arrives last: the
            # minimize is said again once that replay has gone out (see _settle_panel).
            self._replay_end = _broadcast_backlog_end(self.live.server)
            self._panel_settled_at = time.monotonic() + _PANEL_SETTLE_MAX_S

    def _minimize_panel(self) -> None:
        try:
            self.client.gui.main_panel.minimize()
        except Exception:  # a client that just left
            pass

    def _settle_panel(self) -> None:
        """Once per embedded client: minimize again after the broadcast replay has been sent to it (or, should
        viser's cursor not be readable, after _PANEL_SETTLE_MAX_S)."""
        if self._panel_settled_at is None:
            return
        sent = _broadcast_cursor(self.live.server, self.client_id)
        if (sent is not None and self._replay_end is not None and sent >= self._replay_end) \
                or time.monotonic() >= self._panel_settled_at:
            self._panel_settled_at = None
            self._minimize_panel()

    def undo_layout(self) -> Future:
        """Undo this viewer's last layout change (console.viewer.panels.LayoutUndo.undo)."""
        return self.undo.undo()

    def _sync_goal_fields(self, snap) -> None:
        """The Mission panel's goal fields show the active goal each time it changes (set from the dashboard,
        the API or a gizmo); what the operator types stays until then."""
        g = snap.goal
        key = None if g is None else tuple(round(float(a), 6) for a in g)
        if key == self._goal_key:
            return
        self._goal_key = key
        if g is not None:
            self.gx.value = float(round(g[0], 3))
            self.gy.value = float(round(g[1], 3))
            self.gpsi.value = compass_rounded(g[2], 2)

    # Drawing (the scene's update thread) ------------------------------------------------------------------
    def draw_live(self, snap) -> int:
        """Draw the live snapshot unless this client replays (then its replay thread draws)."""
        with self.lock:
            if self.replayer is not None or self.closed:
                return 0
            with self.client.atomic():
                n = self.view.draw(snap)
                if self.authorized:
                    self._sync_gui(snap)
                    self._sync_goal_fields(snap)
                    self.undo.sync()
        self._follow(snap)
        self._settle_panel()
        return n

    def _sync_gui(self, snap) -> None:
        g = snap.gains
        if abs(self.kp.value - g["kp"]) > 1e-9 and self.kp.update_timestamp < time.time() - 1.0:
            self.kp.value = float(g["kp"])
        if abs(self.kr.value - g["kr"]) > 1e-9 and self.kr.update_timestamp < time.time() - 1.0:
            self.kr.value = float(g["kr"])
        self._sync_selected()

    def _follow(self, snap) -> None:
        """Shift this client's camera by the barge's displacement when `follow` is on (at most 5 Hz)."""
        now = time.monotonic()
        if not self.follow.value or now - self._follow_sent < 0.2 or self.view._hold:
            return
        p = np.array([snap.pose[0], snap.pose[1], 0.0])
        if self._follow_at is None:
            self._follow_at = p
            return
        d = p - self._follow_at
        if math.hypot(d[0], d[1]) < 0.05:
            return
        self._follow_at = p
        self._follow_sent = now
        try:
            self.client.camera.position = self.client.camera.position + d
        except (AssertionError, ValueError, AttributeError):  # no camera reported yet, or the client left
            pass

    def _follow_replay(self, state, jumped: bool) -> None:
        if jumped:
            self._follow_sent = 0.0     # a jump moves the camera at once, not after the 5 Hz limit
        self._follow(state)

    # Replay in this client ----------------------------------------------------------------------------------
    def replay(self, path=None, source=None) -> dict:
        """Show a recording in this client's view through the same drawing code; the live loop keeps running
        and the other clients stay live. 'Back to live' (or `end_replay`) returns. Only E-STOP is honoured
        meanwhile."""

        src = source if source is not None else ReplaySource(path)
        with self.lock:
            if self.closed:
                raise SceneError("the viewer client has left")
            old, self.replayer = self.replayer, None
            if old is not None:
                old.stop()
            self.view.reset_history()
            # The camera follows the replayed barge as it follows the live one (scrubbing included).
            self.replayer = Replayer(src, self.view, on_exit=self.end_replay, on_draw=self._follow_replay)
        self.replayer.start()
        self.centre_camera(self.view.drawn_pose())  # the recording's barge, wherever it was
        self.notify("Replay", f"showing {src.name}: press 'Back to live' to return", color="blue")
        return {"replaying": src.name, "start_s": src.start_s, "end_s": src.end_s, "damaged": src.damaged}

    def end_replay(self) -> None:
        with self.lock:
            rp, self.replayer = self.replayer, None
            if rp is not None:
                rp.stop()
                self.view.reset_history()
                self.view.release("goal", after_seq=-1)
        if rp is not None:
            self.centre_camera(self.loop.snapshot.pose)  # back on the live barge

    @property
    def replaying(self) -> str | None:
        rp = self.replayer
        return None if rp is None else rp.source.name

    def close(self) -> None:
        with self.lock:
            self.closed = True
            rp, self.replayer = self.replayer, None
        if rp is not None:
            rp.stop()
