"""`SceneView`: draws a `console.state.Snapshot` onto a viser target (a server: every client; or one client).

Frames (z up, metres, angles rad unless _deg):
  /barge                     the barge at the measured pose; hull mesh, capability curves and wrench arrows
  /barge/tug<id>             each tug at its contact, rotated to its push direction (a transform gizmo when
                             interactive: drag in the plane, turn with the yaw ring; applied on release)
  /barge/tug<id>/boat, /bar  the tug and its thrust bar (length thrust/u_max, behind the tug along the push axis)
  /goal                      the goal pose (a watcher's view: its ghost); interactive: the goal gizmo, beside
                             the goal by `SceneView.goal_offset` (world frame) so it never lies on a tug gizmo
  /goal_ghost, /goal_leader  interactive: the goal's ghost outline at the goal, and the line to its gizmo
  /desired                   the reference pose P_d(t) (an outline)
  /path, /trail              the planned path (from snapshot.plan) and the actual trail (ring buffer)
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from console.state import Snapshot
from engine.heading import hdg_text, pose_text

from .capability import CapabilityLayer, SceneCache, tug_list
from .overlays import ChartsLayer, TrackLayer
from .placement import PlacementLayer
from .shapes import prism, quat_yaw, rgb, segments, yaw_quat
from .style import (
    BAR_MAX,
    BAR_W,
    BOAT_H,
    BOAT_LEN,
    BOAT_W,
    COL_BAR,
    COL_BOAT,
    COL_DESIRED,
    COL_GOAL,
    COL_GREY,
    COL_HULL,
    COL_OUTLINE,
    COL_SAT,
    COL_WATER,
    DECK_Z,
    GOAL_GIZMO_MIN,
    GOAL_HANDLE_DIRS,
    TUG_GIZMO,
    TUG_Z,
)

__all__ = ["SceneError", "SceneView"]


class SceneError(RuntimeError):
    """The viewer cannot do what it was asked (e.g. its port is busy, or the client has left)."""


class _Missing(enum.Enum):
    """The type of _MISSING: "not given", where None means something (a typed sentinel)."""
    MISSING = enum.auto()


_MISSING = _Missing.MISSING


def _pace(st) -> str:
    """The loop's pace after the mission time (serve --speed): nothing at real time."""
    if st.rate_hz <= 0 or (st.clock == "wall" and st.speed == 1.0):
        return ""
    return " (lockstep)" if st.speed is None else f" (×{st.speed:g} real time)"  # noqa: RUF001 (the times sign, as shown)


def _tug_text(t) -> str:
    """A tug's label in the 3D view: "T2" (its id), with its name beside it when that says more than tug-<id>."""
    name = t.name
    return f"T{t.id}" if not name or name == f"tug-{t.id}" else f"T{t.id} {name}"


class SceneView:
    """Draws Snapshot-like states onto a viser target: a `ViserServer` (all clients) or a `ClientHandle` (one
    client; both have `.scene`, `.gui` and `.atomic()`). `draw` is serialized by a lock (the live update thread
    and a replay thread may both draw into a view); `hold`/`release`/`preview_snap` may come from callbacks.

    interactive=True makes the tugs and the goal transform gizmos; `tug_callback(tug_id)` and `goal_callback`
    (set by the owner before the first draw) return the `async def` update callbacks to attach to them.
    `cache` (a SceneCache) shares capability and path computations with other views.
    """

    def __init__(self, server, *, hull_vertices=None, extent=None, workspace=None, interactive: bool = False,
                 tug_callback: Callable[[int], Callable] | None = None, goal_callback: Callable | None = None,
                 history_s: float = 15.0, trail_len: int = 2000, chart_hz: float = 5.0, text_hz: float = 4.0,
                 trail_hz: float = 4.0, cache: SceneCache | None = None) -> None:
        self.target = server
        self.server = server                  # the target (kept under its old name for callers)
        self.scene = server.scene
        self.gui = server.gui
        self.cache = cache if cache is not None else SceneCache()
        self._hull_t: tuple = ()
        self.interactive = interactive
        self.tug_callback = tug_callback
        self.goal_callback = goal_callback
        self._text_dt = 1.0 / text_hz
        self._lock = threading.RLock()
        self.updates = 0                      # handle updates sent (cumulative)
        self._hold: set[str] = set()          # gizmo keys the update must not move (being dragged / pending)
        self._resync: dict[str, int] = {}     # gizmo key -> redraw once state.seq exceeds this
        self._last: dict[str, Any] = {}       # last drawn value per handle key
        self._tugs: dict[int, dict] = {}      # tug id -> {"node", "boat", "bar", "label"}
        self._hull_key = None
        self._text_sent = 0.0
        self._last_t = -math.inf
        self.goal_offset = np.zeros(3)        # goal gizmo minus goal, world (m): beside the goal when interactive
        self._build_static(hull_vertices, extent, workspace)
        self._build_gui()
        self.track = TrackLayer(self, trail_len=trail_len, trail_dt=1.0 / trail_hz)   # path, route, trail
        self.charts = ChartsLayer(self, history_s=history_s, chart_dt=1.0 / chart_hz)
        self.placement = PlacementLayer(self)   # heat map, suggestion ghosts, re-grasp plan (viewer/placement.py)

    def atomic(self):
        """Group this view's updates (the target's `atomic()`)."""
        return self.target.atomic()

    # Construction -------------------------------------------------------------------------------------------
    def _build_static(self, hull_vertices, extent, workspace) -> None:
        sc = self.scene
        x0, x1, y0, y1 = extent if extent is not None else (-20.0, 20.0, -20.0, 20.0)
        w, h = x1 - x0, y1 - y0
        # Kept cheap for software WebGL (measured at 1280 x 800 on 2 cores, full frame about 0.6 s -> 0.2 s):
        # no shadows (a shadow pass every frame the barge moves: 0.3-1 s); the water is the grid's own plane colour,
        # one full-screen pass with the lines (a separate toon-lit water plane under the grid was a second one:
        # 2.0 -> 2.9 frames/s moving, benchmarks/viewer_frame.py; a standard-material plane cost about 350 ms a
        # frame, a transparent one about 500 ms). The colour is the one the lit water plane was drawn in. The grid
        # fades over 20x the water's size, so the water stays opaque to its edges (the lines fade only a little).
        # A grid of fat-line segments is no cheaper there (0.8 frames/s) and is drawn wrongly behind the camera.
        # No environment map: viser's default one is turned into a PMREM in the first frame, which on software
        # WebGL holds the page 8-12 s each time the viewer is opened (2.7 s without it, same machine). A sky/water
        # hemisphere light gives the fill light the map gave.
        sc.configure_default_lights(True, cast_shadow=False)
        sc.configure_environment_map(None)
        sc.add_light_hemisphere("/fill", sky_color=(255, 255, 255), ground_color=(60, 100, 140), intensity=4.0)
        cell = 1.0 if max(w, h) <= 500 else 10.0
        sc.add_grid("/grid", width=w, height=h, plane="xy", position=((x0 + x1) / 2, (y0 + y1) / 2, -0.01),
                    cell_size=cell, section_size=cell * 10, cell_color=(60, 125, 190), section_color=(140, 200, 240),
                    cell_thickness=1.2, section_thickness=2.0, plane_color=COL_WATER, plane_opacity=1.0,
                    fade_distance=max(w, h) * 20, shadow_opacity=0.0)
        if workspace is not None:
            a, b, c, d = workspace
            sc.add_line_segments("/workspace", segments(np.array([[a, c], [b, c], [b, d], [a, d]]), 0.0, True),
                                 (255, 220, 0), thickness=3.0, thickness_units="screen")
        self.barge = sc.add_frame("/barge", show_axes=True, axes_length=0.25, axes_radius=0.008,
                                  origin_radius=0.02)
        self.desired = sc.add_frame("/desired", show_axes=False, origin_radius=0.0, visible=False)
        if self.interactive:
            self._build_goal_handle(hull_vertices)
        else:
            self.goal = sc.add_frame("/goal", show_axes=False, origin_radius=0.0, visible=False)
        self.snap_marker = sc.add_icosphere("/barge/snap", radius=0.03, color=(255, 255, 255),
                                            position=(0.0, 0.0, TUG_Z), visible=False, cast_shadow=False)
        self.capability = CapabilityLayer(self)   # curves, force arrows, environment, the Capability folder
        if hull_vertices is not None:
            self._draw_hull(hull_vertices)

    def _build_gui(self) -> None:
        gui = self.gui
        with gui.add_folder("Status", order=10):
            self.status_md = gui.add_markdown("waiting for the first state...")

    # Helpers ------------------------------------------------------------------------------------------------
    def _set(self, key: str, handle, attr: str, value, same: Callable[[Any, Any], bool] | None = None) -> bool:
        """Assign handle.attr = value unless the last value drawn under key equals it."""
        old = self._last.get(key, _MISSING)
        if old is not _MISSING:
            if same is not None:
                if same(old, value):
                    return False
            elif isinstance(value, np.ndarray):
                if isinstance(old, np.ndarray) and old.shape == value.shape and np.array_equal(old, value):
                    return False
            elif old == value:
                return False
        setattr(handle, attr, value)
        self._last[key] = value
        self.updates += 1
        return True

    def hold(self, key: str) -> None:
        """Stop moving gizmo `key` ("goal" or "tug:<id>") from the state, e.g. while it is dragged."""
        with self._lock:
            self._hold.add(key)
            self._resync.pop(key, None)

    def release(self, key: str, after_seq: int = -1) -> None:
        """Let gizmo `key` follow the state again, redrawing it from the first state with seq > after_seq."""
        with self._lock:
            self._hold.discard(key)
            self._resync[key] = after_seq

    def held(self, key: str) -> bool:
        return key in self._hold

    def preview_snap(self, point_body) -> None:
        """Show where a dragged tug would land on the hull (None hides the marker)."""
        if point_body is None:
            self.snap_marker.visible = False
        else:
            self.snap_marker.position = (float(point_body[0]), float(point_body[1]), TUG_Z)
            self.snap_marker.visible = True

    # The goal gizmo beside the goal, the legend, where the barge was drawn (issue 13) ------------------------
    def _build_goal_handle(self, hull_vertices) -> None:
        """The goal as an interactive view draws it: a ghost outline at the goal (`/goal_ghost`) and the gizmo
        (`/goal`) beside it, `goal_offset` away (world frame) with a leader line between. When holding, the goal
        is the barge's own pose: a gizmo there lay on the tug gizmos and grabbed the wrong one. Dragging the gizmo
        drags the goal as far; turning it turns the goal about its own centre (the offset does not turn)."""
        v = np.asarray(hull_vertices if hull_vertices is not None else [[-0.6, -0.2], [0.6, 0.2]], float)
        v = v.reshape(-1, 2)
        self.hull_radius = float(np.max(np.hypot(v[:, 0], v[:, 1])))
        self.goal_gizmo = max(GOAL_GIZMO_MIN, 0.6 * self.hull_radius)
        # Each gizmo reaches about its scale from its centre: centres this far apart cannot overlap.
        self.goal_clearance = self.goal_gizmo + TUG_GIZMO + 0.1 * self.hull_radius
        self._goal_dir = GOAL_HANDLE_DIRS[0]
        d = self.hull_radius + 1.1 * self.goal_clearance
        self.goal_offset = np.array([d * math.cos(self._goal_dir), d * math.sin(self._goal_dir), 0.0])
        sc = self.scene
        self.goal = sc.add_transform_controls("/goal", scale=self.goal_gizmo, active_axes=(True, True, False),
                                              depth_test=False, line_width=3.0, visible=True)
        if self.goal_callback is not None:
            self.goal.on_update(self.goal_callback)
        self.goal_ghost = sc.add_frame("/goal_ghost", show_axes=False, origin_radius=0.0)
        self.goal_leader = sc.add_line_segments("/goal_leader", np.zeros((1, 2, 3), np.float32), COL_GOAL,
                                                thickness=1.5, thickness_units="screen")

    def tug_gizmos_world(self, state) -> np.ndarray:
        """(n, 2) world positions of the state's tug contacts (where their gizmos are drawn), m."""
        x, y, psi = (float(a) for a in state.pose)
        c, s = math.cos(psi), math.sin(psi)
        pts = np.array([[t.x, t.y] for t in tug_list(state)], dtype=float).reshape(-1, 2)
        return np.column_stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]])

    def _draw_goal_handle(self, state, g, has_goal: bool) -> None:
        """Place the ghost at the goal `g` and the gizmo beside it: in the direction used last while that keeps
        `goal_clearance` from every tug gizmo, else in the direction of GOAL_HANDLE_DIRS farthest from them
        (hysteresis: the gizmo does not hop about while the operator reaches for it)."""
        x, y, psi = (float(a) for a in g)
        tugs = self.tug_gizmos_world(state)
        reach = max([self.hull_radius] + [math.hypot(t.x, t.y) for t in tug_list(state)])
        dist = reach + 1.1 * self.goal_clearance  # holding (goal = pose): clear of every tug with a margin

        def clearance(a: float) -> float:
            if not len(tugs):
                return math.inf
            return float(np.min(np.hypot(tugs[:, 0] - x - dist * math.cos(a), tugs[:, 1] - y - dist * math.sin(a))))

        if clearance(self._goal_dir) < self.goal_clearance:
            self._goal_dir = max(GOAL_HANDLE_DIRS, key=clearance)
        off = (dist * math.cos(self._goal_dir), dist * math.sin(self._goal_dir))
        self.goal_offset = np.array([off[0], off[1], 0.0])
        tol = 1e-9 if has_goal else 0.01  # no goal: the ghost sits on the barge, redrawn only when it moved 1 cm

        def same(a, b):
            return math.hypot(a[0] - b[0], a[1] - b[1]) < tol

        q = tuple(round(a, 5) for a in yaw_quat(psi))
        hp = (round(x + off[0], 3), round(y + off[1], 3), 0.0)
        self._set("goal.pos", self.goal, "position", hp, same=same)
        self._set("goal.q", self.goal, "wxyz", q)
        self._set("ghost.pos", self.goal_ghost, "position", (round(x, 3), round(y, 3), 0.0), same=same)
        self._set("ghost.q", self.goal_ghost, "wxyz", q)
        self._draw_leader((x, y), hp)

    def _draw_leader(self, a, b) -> None:
        seg = np.array([[[a[0], a[1], 0.01], [b[0], b[1], 0.01]]], np.float32)
        self._set("ghost.leader", self.goal_leader, "points", np.round(seg, 3))

    def goal_from_handle(self, position, wxyz) -> tuple[float, float, float]:
        """The goal (x, y, psi) a goal gizmo at `position` (world) turned to `wxyz` stands for."""
        p = np.asarray(position, dtype=float).reshape(-1)
        off = self.goal_offset if self.interactive else np.zeros(3)
        return float(p[0] - off[0]), float(p[1] - off[1]), quat_yaw(wxyz)

    def preview_goal(self, position, wxyz) -> tuple[float, float, float]:
        """While the goal gizmo is dragged: move the ghost (and the leader) to the goal it stands for."""
        with self._lock:
            x, y, psi = self.goal_from_handle(position, wxyz)
            if self.interactive:
                self.goal_ghost.position = (x, y, 0.0)
                self.goal_ghost.wxyz = yaw_quat(psi)
                self._last.pop("ghost.pos", None)  # the next free draw puts it back from the state
                self._last.pop("ghost.q", None)
                self._draw_leader((x, y), tuple(np.asarray(position, dtype=float).reshape(-1)[:2]))
            return x, y, psi

    def drawn_pose(self) -> tuple[float, float, float] | None:
        """The barge pose last drawn (live or replayed), or None before the first draw."""
        p, q = self._last.get("barge.pos"), self._last.get("barge.q")
        return None if p is None or q is None else (float(p[0]), float(p[1]), quat_yaw(q))

    def _draw_hull(self, hull) -> None:
        if hull is self._hull_key or (self._hull_key is not None and hull == self._hull_key):
            self._hull_key = hull
            return
        self._hull_key = hull
        v = np.asarray(hull, dtype=float).reshape(-1, 2)
        self._hull = v
        self._hull_t = tuple(map(tuple, np.round(v, 9).tolist()))
        verts, faces = prism(v, DECK_Z)
        sc = self.scene
        sc.add_mesh_simple("/barge/hull", verts, faces, color=COL_HULL, flat_shading=True, side="double",
                           cast_shadow=False, receive_shadow=False)
        sc.add_line_segments("/barge/deck", segments(v, DECK_Z + 0.002, True), COL_OUTLINE, thickness=2.0,
                             thickness_units="screen")
        bow = float(np.max(v[:, 0]))
        sc.add_box("/barge/bow", color=(220, 60, 40), dimensions=(0.05, 0.05, 0.02),
                   position=(bow - 0.08, 0.0, DECK_Z + 0.01), cast_shadow=False, receive_shadow=False)
        ghost = segments(v, 0.01, True)
        # Interactive: the ghost is its own frame and the gizmo sits beside it (`_build_goal_handle`).
        sc.add_line_segments("/goal_ghost/outline" if self.interactive else "/goal/outline", ghost, COL_GOAL,
                             thickness=2.0, thickness_units="screen")
        sc.add_line_segments("/desired/outline", ghost, COL_DESIRED, thickness=1.5, thickness_units="screen")
        self.updates += 5

    # The tug set ---------------------------------------------------------------------------------------------
    def _tug_nodes(self, tug_id: int) -> dict:
        d = self._tugs.get(tug_id)
        if d is not None:
            return d
        sc = self.scene
        name = f"/barge/tug{tug_id}"
        if self.interactive:
            node = sc.add_transform_controls(name, scale=TUG_GIZMO, active_axes=(True, True, False), depth_test=False,
                                             line_width=2.5, position=(0.0, 0.0, TUG_Z))
            if self.tug_callback is not None:
                node.on_update(self.tug_callback(tug_id))
        else:
            node = sc.add_frame(name, show_axes=False, origin_radius=0.0, position=(0.0, 0.0, TUG_Z))
        boat = sc.add_box(f"{name}/boat", color=COL_BOAT, dimensions=(BOAT_LEN, BOAT_W, BOAT_H),
                          position=(-BOAT_LEN / 2 - 0.005, 0.0, 0.0), cast_shadow=False, receive_shadow=False)
        bar = sc.add_line_segments(f"{name}/bar", np.zeros((1, 2, 3), np.float32), COL_BAR, thickness=BAR_W)
        label = sc.add_label(f"{name}/label", f"T{tug_id}", position=(-BOAT_LEN / 2, 0.0, BOAT_H),
                             font_screen_scale=0.7, anchor="bottom-center")
        d = {"node": node, "boat": boat, "bar": bar, "label": label}
        self._tugs[tug_id] = d
        self.updates += 4
        return d

    def _drop_tug(self, tug_id: int) -> None:
        d = self._tugs.pop(tug_id, None)
        if d is None:
            return
        d["node"].remove()  # removes the children too
        self._hold.discard(f"tug:{tug_id}")
        self._resync.pop(f"tug:{tug_id}", None)
        for k in [k for k in self._last if k.startswith(f"tug{tug_id}.")]:
            del self._last[k]
        self.updates += 1

    def reset_history(self) -> None:
        """Forget the trail, chart histories and last-drawn values (the state source changed: replay <-> live)."""
        with self._lock:
            self.track.clear()
            self.charts.clear()
            self._last_t = -math.inf
            self._last.clear()

    def tug_node(self, tug_id: int):
        """The scene handle of a tug (a TransformControlsHandle when interactive)."""
        return self._tugs[tug_id]["node"]

    def bar_length(self, tug_id: int) -> float:
        """The drawn thrust bar length (m) of a tug (BAR_MAX * thrust / u_max)."""
        p = self._last.get(f"tug{tug_id}.bar")
        return 0.0 if p is None else float(abs(p[0, 1, 0] - p[0, 0, 0]))

    def bar_color(self, tug_id: int) -> tuple | None:
        return self._last.get(f"tug{tug_id}.barcol")

    def _gizmo_free(self, key: str, seq: int) -> tuple[bool, bool]:
        """(may move, must redraw) for a gizmo key at state seq."""
        if key in self._hold:
            return False, False
        after = self._resync.get(key)
        if after is not None and seq > after:
            del self._resync[key]
            return True, True
        return True, False

    def _draw_tugs(self, state, seq: int) -> None:
        tugs = tug_list(state)
        ids = {t.id for t in tugs}
        for tid in list(self._tugs):
            if tid not in ids:
                self._drop_tug(tid)
        for t in tugs:
            d = self._tug_nodes(t.id)
            k = f"tug{t.id}"
            free, force = self._gizmo_free(f"tug:{t.id}", seq)
            if free:
                alpha = math.radians(t.alpha_deg)
                pos = (round(float(t.x), 5), round(float(t.y), 5), TUG_Z)
                q = tuple(round(a, 7) for a in yaw_quat(alpha))
                if force:
                    self._last.pop(k + ".pos", None)
                    self._last.pop(k + ".q", None)
                self._set(k + ".pos", d["node"], "position", pos)
                self._set(k + ".q", d["node"], "wxyz", q)
            ok = bool(t.available)
            frac = 0.0 if t.u_max <= 0 else min(max(float(t.thrust) / float(t.u_max), 0.0), 1.0)
            frac = round(frac * 200.0) / 200.0
            if self._last.get(k + ".frac") != frac:
                self._last[k + ".frac"] = frac
                x0 = -BOAT_LEN - 0.01
                seg = np.array([[[x0, 0.0, 0.0], [x0 - BAR_MAX * frac, 0.0, 0.0]]], np.float32)
                self._set(k + ".bar", d["bar"], "points", seg)
            col = COL_GREY if not ok else (COL_SAT if t.saturated else COL_BAR)
            if self._last.get(k + ".barcol") != col:
                d["bar"].colors = rgb(col)
                self._last[k + ".barcol"] = col
                self.updates += 1
            self._set(k + ".boat", d["boat"], "color", COL_BOAT if ok else COL_GREY)
            # Live tugs: the label carries the link state and arming, so a lost or stale tug reads at a glance.
            link = t.link
            text = _tug_text(t)
            if link not in ("sim", "replay"):
                armed = t.armed
                text += f" {link}" + ("" if armed is None else (" armed" if armed else " disarmed"))
                if not t.accepted:
                    text += " (accept?)"
            elif not t.enabled:
                text += " off"
            self._set(k + ".label", d["label"], "text", text)

    # Placement, text -----------------------------------------------------------------------------
    def _draw_placement(self, state) -> None:
        """The placement layer (console/viewer/placement.py); a fault there never stops the rest of the frame."""
        try:
            self.placement.draw(state)
        except Exception as e:
            self.placement.text = f"placement layer: {type(e).__name__}: {e}"

    def status_text(self, state: Snapshot) -> str:
        x, y, psi = state.pose
        goal = state.goal
        g = "none" if goal is None else pose_text(*goal)
        alarms = tuple(state.alarms)
        margin = state.closure_margin
        lines = [
            f"**Mode** {state.mode} · t = {state.t:.1f} s{_pace(state.stats)} · plant {state.plant}",
            f"**Pose** x {x:.2f} m, y {y:.2f} m, {hdg_text(psi)}",
            f"**Goal** {g}",
            f"**Closure** {'yes' if state.closure else '**NO**'} (margin {margin:.3f})",
            "**Alarms** " + ("none" if not alarms else " · ".join(f"⚠ {a}" for a in alarms)),
        ]
        st = state.stats
        if st.rate_hz > 0:  # a replayed instant has no loop
            lines.append(f"**Loop** {st.rate_hz:g} Hz · tick p50 {st.tick_ms_p50:.2f} ms, p99 {st.tick_ms_p99:.2f} ms"
                         f" · late {st.late_ticks} · queue {st.queue_depth}")
        return "  \n".join(lines)

    # The frame ----------------------------------------------------------------------------------------------
    def draw(self, state: Snapshot, now: float | None = None, *, text_now: bool = False) -> int:
        """Draw one state (live, or a replayed instant: `Snapshot.at`); returns the number of handle updates it made.
        The status text goes at most every `_text_dt` s, or now with `text_now` (a replay's start or jump: the
        panel must not show the live state meanwhile)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            n0 = self.updates
            seq = int(state.seq)
            t = float(state.t)
            if t < self._last_t:  # time went backwards (reset or a replay seek): start the histories over
                self.track.clear()
                self.charts.clear()
            self._last_t = t
            hull = state.hull
            if hull:
                self._draw_hull(hull)
            x, y, psi = (float(a) for a in state.pose)
            self._set("barge.pos", self.barge, "position", (round(x, 4), round(y, 4), 0.0))
            self._set("barge.q", self.barge, "wxyz", tuple(round(a, 5) for a in yaw_quat(psi)))
            pd = state.pose_desired
            mode = state.mode
            if pd is not None:
                self._set("des.pos", self.desired, "position", (round(pd[0], 4), round(pd[1], 4), 0.0))
                self._set("des.q", self.desired, "wxyz", tuple(round(a, 5) for a in yaw_quat(pd[2])))
                self._set("des.v", self.desired, "visible", mode in ("track", "regulate"))
            self._draw_goal(state, seq)
            self._draw_tugs(state, seq)
            self.capability.draw(state)
            self.track.draw(state, now)
            self._draw_placement(state)
            self.charts.draw(state, now)
            if text_now or now - self._text_sent >= self._text_dt:
                self._text_sent = now
                self._set("status", self.status_md, "content", self.status_text(state))
            return self.updates - n0

    def _draw_goal(self, state, seq: int) -> None:
        free, force = self._gizmo_free("goal", seq)
        if not free:
            return
        goal = state.goal
        g = goal if goal is not None else state.pose
        if force:
            self._last.pop("goal.pos", None)
            self._last.pop("goal.q", None)
        if self.interactive:
            self._draw_goal_handle(state, g, goal is not None)
            return
        pos = (round(float(g[0]), 3), round(float(g[1]), 3), 0.0)
        self._set("goal.pos", self.goal, "position", pos,
                  same=lambda a, b: math.hypot(a[0] - b[0], a[1] - b[1]) < (1e-9 if goal is not None else 0.01))
        self._set("goal.q", self.goal, "wxyz", tuple(round(a, 5) for a in yaw_quat(float(g[2]))))
        if not self.interactive:
            self._set("goal.v", self.goal, "visible", goal is not None)
