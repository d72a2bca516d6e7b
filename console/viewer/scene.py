"""The operator's 3-D view (Viser): the barge, its tugs, the goal, the plan, capability and live charts.

Two layers, so that the drawing does not care where the state comes from:

  * `SceneView` draws a `console.state.Snapshot` (the loop's, or a replayed instant made by `Snapshot.at`, the
    one declaration of what is drawn) onto a viser target: a `viser.ViserServer` (every client: the
    standalone `tugswarm replay`, tests) or one `viser.ClientHandle` (that client only: its scene and GUI
    are client-scoped). It keeps the last drawn value of every handle and touches a handle only when its
    value changed (about 45 us per handle update), and it computes capability curves only when the layout or
    the availability mask changes (through a `SceneCache` shared by the views of one scene, keyed by layout).
    Recording replay feeds it recorded states through the same `draw`.
  * `LiveScene` wires a `ControlLoop` to one `ClientView` per connected viewer client, built on connect and
    dropped on disconnect. The server scope holds no interactive element at all (any websocket client could
    write to it); each client's view lives in its own scope, whose handlers only receive that client's
    messages. A client that presented a valid one-time ticket (`issue_ticket(station)`, handed out by the
    authenticating front door in `console.viewer.proxy`) is *authorized*: gizmos, the Mission / Gains /
    Selected tug / Recordings panels and the E-STOP (button and the Escape hotkey), every command carrying its
    station. Any other client (straight to the internal port, no or a spent ticket) is a *watcher*: the same
    scene without gizmos or command controls. An update thread (25 Hz by default) reads `loop.snapshot` and
    draws it into every live view inside that client's `atomic()`; every callback only *enqueues* a command
    (`loop.submit`, never a blocking wait): futures resolve on the loop thread, whose done-callback only puts
    the result on a queue; the update thread then notifies that client of a refusal and snaps its gizmo back
    to the loop's state. Gizmo callbacks are `async def`, so viser runs them in order on its event loop.
    Replay is per client (`replay(path, station)`): those clients' views draw the recording, the others stay
    live, and a replaying client's E-STOP still latches the live loop's e-stop.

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

import asyncio
import contextlib
import enum
import io
import math
import queue
import secrets
import threading
import time
import traceback
from collections import OrderedDict, deque
from concurrent.futures import Future
from dataclasses import dataclass, fields
from typing import Any, Callable
from urllib.parse import parse_qs, urlsplit

import numpy as np
import viser

from console.loop.commands import EStop, EStopReset, Hold, Refused, SetGains, SetGoal, SetTug
from console.recording.schema import route_points
from console.recording.store import RecordingStore
from console.state import Snapshot, TugState, tug_arrays
from engine.grasp import AttainableSet, consequence_analysis
from engine.heading import compass_rounded, hdg_text, pose_text, psi_of_compass
from engine.trajectory import mission_axes

from .door import guard_scene
from .fleet import build_fleet_controls, fleet_answer
from .placement import PlacementLayer, build_placement_controls
from .replay import Replayer, ReplaySource

__all__ = ["SceneError", "SceneView", "SceneCache", "ClientView", "LiveScene", "yaw_quat", "quat_yaw",
           "planned_path", "REPLAY_REFUSAL", "start_viser", "serve_replay"]

#: Why a replaying client's commands (other than E-STOP) are refused.
REPLAY_REFUSAL = "replaying: press 'Back to live' before commanding"
#: After a gizmo's release, the browser's last throttled position update may still be on its way (s).
RELEASE_SETTLE_S = 0.2
#: Layout changes a viewer client remembers for "Undo layout" (newest undone first).
UNDO_DEPTH = 10

# Drawing constants (m) -------------------------------------------------------------------------------------
DECK_Z = 0.08          # hull height above the water
TUG_Z = 0.05           # tug gizmos / tug frames sit at this height (children are placed relative to it)
BOAT_LEN, BOAT_W, BOAT_H = 0.14, 0.07, 0.05
BAR_MAX = 0.35         # thrust bar length at u_max
BAR_W = 0.03
CAP_Z = DECK_Z + 0.01  # capability curves and wrench arrows float just above the deck

COL_HULL = (150, 110, 70)
COL_OUTLINE = (60, 40, 20)
COL_BOAT = (245, 200, 40)
COL_GREY = (150, 150, 150)
COL_BAR = (0, 240, 255)
COL_SAT = (230, 30, 30)
COL_PATH = (40, 90, 220)
COL_TRAIL = (250, 250, 250)
COL_GOAL = (40, 200, 90)
COL_DESIRED = (120, 120, 255)
COL_CAP = (90, 200, 255)   # sky blue: not the goal ghost's green (the legend names each colour)
COL_WORST = (255, 165, 0)
COL_WORST_BAD = (230, 30, 30)
COL_WCMD = (255, 60, 200)
COL_WALLOC = (255, 255, 255)
COL_ENV = (0, 150, 136)     # teal: the estimated environmental load (current and wind)
COL_ROUTE = (0, 229, 255)   # cyan: the route under way (as the dashboard's position plot draws it)

# Gizmos (m): the tug gizmos' size, and the goal gizmo's, which sits beside the goal (never on the tugs).
TUG_GIZMO = 0.22
GOAL_GIZMO_MIN = 0.3       # the goal gizmo is max(this, 0.6 x the hull's radius)
#: Directions (world, rad) the goal gizmo may sit in from the goal, in order of preference: east first (to the
#: right of the barge in the opening view, ahead of its bow at heading 0).
GOAL_HANDLE_DIRS = tuple(math.radians(a) for a in (0, 180, 90, -90, 45, -45, 135, -135))


def _pace(st) -> str:
    """The loop's pace after the mission time (serve --speed): nothing at real time."""
    if st.rate_hz <= 0 or (st.clock == "wall" and st.speed == 1.0):
        return ""
    return " (lockstep)" if st.speed is None else f" (×{st.speed:g} real time)"


class SceneError(RuntimeError):
    """The viewer cannot start as asked (e.g. its port is busy)."""


def yaw_quat(psi: float) -> tuple[float, float, float, float]:
    """wxyz of a rotation by psi (rad) about +z."""
    return (math.cos(psi / 2.0), 0.0, 0.0, math.sin(psi / 2.0))


def quat_yaw(wxyz) -> float:
    """The yaw (rad, about +z) of a wxyz quaternion."""
    w, x, y, z = (float(a) for a in wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def planned_path(plan: dict | None, n: int = 200) -> np.ndarray | None:
    """(n, 3) poses of the trapezoid described by a snapshot's `plan` dict, or None (no plan, or regulation).

    Pure: rebuilds the axes (engine.trajectory.mission_axes: the straight track line, or eq (24) per axis) from
    start, goal, velocity and acceleration (what the planner used), so it is safe from any thread and never reads
    the autopilot."""
    if not plan or plan.get("regulate") or "start" not in plan or "velocity" not in plan:
        return None

    axes = mission_axes(plan["start"], plan["goal"], plan["velocity"], plan["acceleration"],
                        bool(plan.get("synchronized", True)), plan.get("max_speed_mps"))
    T = max(ax.tf for ax in axes)
    if T <= 0.0:
        return None
    t = np.linspace(0.0, T, n)
    return np.column_stack([ax.sample_array(t)[0] for ax in axes])


def _segments(points: np.ndarray, z: float | None = None, closed: bool = False) -> np.ndarray:
    """(k, 2, 3) float32 segments of a polyline through points (m, 2 or 3)."""
    p = np.asarray(points, dtype=np.float32)
    if p.shape[1] == 2 or z is not None:
        p = np.column_stack([p[:, :2], np.full(len(p), 0.0 if z is None else z, np.float32)])
    if closed:
        p = np.vstack([p, p[:1]])
    if len(p) < 2:
        p = np.vstack([p, p]) if len(p) else np.zeros((2, 3), np.float32)
    return np.stack([p[:-1], p[1:]], axis=1).astype(np.float32)


def _prism(vertices: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a convex polygon (CCW) extruded from z = 0 to `height`."""
    v = np.asarray(vertices, dtype=np.float32)
    n = len(v)
    bottom = np.column_stack([v, np.zeros(n, np.float32)])
    top = np.column_stack([v, np.full(n, height, np.float32)])
    verts = np.vstack([bottom, top]).astype(np.float32)
    faces = [(n, n + i, n + i + 1) for i in range(1, n - 1)]          # deck (fan, CCW from above)
    faces += [(0, i + 1, i) for i in range(1, n - 1)]                 # bottom
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]                   # sides, outward for CCW
    return verts, np.array(faces, dtype=np.uint32)


def _tug_list(state: Snapshot) -> tuple[TugState, ...]:
    """The state's tugs (TugState; dicts with the same keys, e.g. from JSON, are converted)."""
    return tuple(TugState(**t) if isinstance(t, dict) else t for t in state.tugs)


def _rgb(c) -> np.ndarray:
    return np.array(c, dtype=np.uint8)


class SceneCache:
    """Computations shared by the views of one scene, keyed by what they depend on (layout, hull, plan):
    N viewer clients cost one capability analysis per layout, not N. Bounded (least recently used out);
    safe from any thread (two threads missing the same key at once both compute; the results are equal)."""

    def __init__(self, size: int = 32) -> None:
        self.size = int(size)
        self.misses = 0                     # computations made (for tests and stats)
        self._d: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key, compute: Callable[[], Any]):
        with self._lock:
            if key in self._d:
                self._d.move_to_end(key)
                return self._d[key]
        value = compute()
        with self._lock:
            self.misses += 1
            self._d[key] = value
            while len(self._d) > self.size:
                self._d.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._d.clear()


@dataclass(frozen=True)
class _CapInfo:
    key: tuple
    intact: np.ndarray        # (k, 2) curve points, m (barge frame)
    worst: np.ndarray | None  # (k, 2) or None
    worst_id: int | None
    redundant: bool
    scale: float              # m per N
    intact_set: Any
    worst_set: Any
    text: str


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
        self.history_s = float(history_s)
        self._chart_dt = 1.0 / chart_hz
        self._text_dt = 1.0 / text_hz
        self._trail_dt = 1.0 / trail_hz
        self._lock = threading.RLock()
        self.updates = 0                      # handle updates sent (cumulative)
        self._hold: set[str] = set()          # gizmo keys the update must not move (being dragged / pending)
        self._resync: dict[str, int] = {}     # gizmo key -> redraw once state.seq exceeds this
        self._last: dict[str, Any] = {}       # last drawn value per handle key
        self._tugs: dict[int, dict] = {}      # tug id -> {"node", "boat", "bar", "label"}
        self._hull_key = None
        self._cap: _CapInfo | None = None
        self._cap_tugs = None
        self._wkey: tuple | None = None
        self._plan_key: tuple | None = None
        self._trail: deque[tuple[float, float]] = deque(maxlen=int(trail_len))
        self._trail_sent = 0.0
        self._trail_dirty = False
        self._hist: deque[tuple] = deque()     # (t, wrench command/allocated per axis, drag estimate) samples
        self._hist_t = -math.inf
        self._hist_new = False
        self._chart_sent = 0.0
        self._text_sent = 0.0
        self._last_t = -math.inf
        self.warning = ""                     # the capability warning currently shown ("" = none)
        self.goal_offset = np.zeros(3)        # goal gizmo minus goal, world (m): beside the goal when interactive
        self._build_static(hull_vertices, extent, workspace)
        self._build_gui()
        self.placement = PlacementLayer(self)   # heat map, suggestion ghosts, re-grasp plan (viewer/placement.py)

    def atomic(self):
        """Group this view's updates (the target's `atomic()`)."""
        return self.target.atomic()

    # Construction -------------------------------------------------------------------------------------------
    def _build_static(self, hull_vertices, extent, workspace) -> None:
        sc = self.scene
        x0, x1, y0, y1 = extent if extent is not None else (-20.0, 20.0, -20.0, 20.0)
        w, h = x1 - x0, y1 - y0
        wv = np.array([[x0, y0, -0.02], [x1, y0, -0.02], [x1, y1, -0.02], [x0, y1, -0.02]], np.float32)
        # Kept cheap for software WebGL (measured at 1280 x 800 on 2 cores, full frame about 0.6 s -> 0.2 s):
        # no shadows (a shadow pass every frame the barge moves: 0.3-1 s), toon water (a standard-material plane
        # filling the screen: about 350 ms a frame; toon about 60 ms; a transparent one about 500 ms). viser's
        # shader grid still costs about 150 ms a frame there (nothing on a GPU); a grid of long fat-line
        # segments would be cheaper but is drawn wrongly where a segment passes behind the camera.
        sc.configure_default_lights(True, cast_shadow=False)
        sc.add_mesh_simple("/water", wv, np.array([[0, 1, 2], [0, 2, 3]], np.uint32), color=(25, 80, 140),
                           material="toon3", side="double", cast_shadow=False, receive_shadow=False)
        cell = 1.0 if max(w, h) <= 500 else 10.0
        sc.add_grid("/grid", width=w, height=h, plane="xy", position=((x0 + x1) / 2, (y0 + y1) / 2, -0.01),
                    cell_size=cell, section_size=cell * 10, cell_color=(60, 125, 190), section_color=(140, 200, 240),
                    cell_thickness=1.2, section_thickness=2.0,
                    fade_distance=max(w, h) * 2, shadow_opacity=0.0)
        if workspace is not None:
            a, b, c, d = workspace
            sc.add_line_segments("/workspace", _segments(np.array([[a, c], [b, c], [b, d], [a, d]]), 0.0, True),
                                 (255, 220, 0), thickness=3.0, thickness_units="screen")
        self.path = sc.add_line_segments("/path", _segments(np.zeros((2, 2)), 0.005), COL_PATH, thickness=3.0,
                                         thickness_units="screen", visible=False)
        self.trail = sc.add_line_segments("/trail", _segments(np.zeros((2, 2)), 0.01), COL_TRAIL, thickness=2.0,
                                          thickness_units="screen", visible=False)
        self.route = sc.add_line_segments("/route", _segments(np.zeros((2, 2)), 0.008), COL_ROUTE, thickness=2.5,
                                          thickness_units="screen", visible=False)
        self._route_labels: list = []
        self._route_key: tuple | None = None
        self.barge = sc.add_frame("/barge", show_axes=True, axes_length=0.25, axes_radius=0.008,
                                  origin_radius=0.02)
        self.desired = sc.add_frame("/desired", show_axes=False, origin_radius=0.0, visible=False)
        if self.interactive:
            self._build_goal_handle(hull_vertices)
        else:
            self.goal = sc.add_frame("/goal", show_axes=False, origin_radius=0.0, visible=False)
        self.snap_marker = sc.add_icosphere("/barge/snap", radius=0.03, color=(255, 255, 255),
                                            position=(0.0, 0.0, TUG_Z), visible=False, cast_shadow=False)
        self.cap_intact = sc.add_line_segments("/barge/cap_intact", _segments(np.zeros((2, 2)), CAP_Z), COL_CAP,
                                               thickness=2.0, thickness_units="screen", visible=False)
        self.cap_worst = sc.add_line_segments("/barge/cap_worst", _segments(np.zeros((2, 2)), CAP_Z), COL_WORST,
                                              thickness=2.0, thickness_units="screen", visible=False)
        self.wcmd = sc.add_line_segments("/barge/wrench_cmd", _segments(np.zeros((2, 2)), CAP_Z + 0.005),
                                         COL_WCMD, thickness=4.0, thickness_units="screen")
        self.walloc = sc.add_line_segments("/barge/wrench_alloc", _segments(np.zeros((2, 2)), CAP_Z + 0.01),
                                           COL_WALLOC, thickness=2.0, thickness_units="screen")
        self.env_arrow = sc.add_line_segments("/barge/environment", _segments(np.zeros((2, 2)), CAP_Z + 0.015),
                                              COL_ENV, thickness=5.0, thickness_units="screen", visible=False)
        self.env_label = sc.add_label("/barge/environment/label", "", position=(0.0, 0.0, CAP_Z + 0.02),
                                      visible=False)
        if hull_vertices is not None:
            self._draw_hull(hull_vertices)

    def _build_gui(self) -> None:
        gui = self.gui
        with gui.add_folder("Status", order=10):
            self.status_md = gui.add_markdown("waiting for the first state...")
        with gui.add_folder("Capability", order=30):
            self.cap_md = gui.add_markdown("")
            self.warn_md = gui.add_markdown("")
            self.legend = self._build_legend()
        with gui.add_folder("Charts", order=40):
            z = np.zeros(2)
            x_scale = {"x": {"time": False, "auto": True}}
            self.charts = {}
            for key, title, _unit in (("Fx", "Fx (N): commanded vs allocated", "N"),
                                     ("Fy", "Fy (N): commanded vs allocated", "N"),
                                     ("Mz", "Mz (N m): commanded vs allocated", "N m")):
                self.charts[key] = gui.add_uplot(
                    (z, z, z), ({"label": "t (s)"}, {"label": f"{key} cmd", "stroke": "#e040c0", "width": 2},
                                {"label": f"{key} alloc", "stroke": "#2090e0", "width": 2, "dash": [6, 4]}),
                    title=title, scales=x_scale, legend={"show": True}, aspect=2.0)
            self.charts["drag"] = gui.add_uplot(
                (z, z, z, z), ({"label": "t (s)"}, {"label": "X_u", "stroke": "#e04040", "width": 2},
                               {"label": "Y_v", "stroke": "#40b040", "width": 2},
                               {"label": "N_r", "stroke": "#4060e0", "width": 2}),
                title="Drag estimates (Fig. 6)", scales=x_scale, legend={"show": True}, aspect=2.0)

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
        pts = np.array([[t.x, t.y] for t in _tug_list(state)], dtype=float).reshape(-1, 2)
        return np.column_stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]])

    def _draw_goal_handle(self, state, g, has_goal: bool) -> None:
        """Place the ghost at the goal `g` and the gizmo beside it: in the direction used last while that keeps
        `goal_clearance` from every tug gizmo, else in the direction of GOAL_HANDLE_DIRS farthest from them
        (hysteresis: the gizmo does not hop about while the operator reaches for it)."""
        x, y, psi = (float(a) for a in g)
        tugs = self.tug_gizmos_world(state)
        reach = max([self.hull_radius] + [math.hypot(t.x, t.y) for t in _tug_list(state)])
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

    def _build_legend(self):
        """The Capability folder's legend: each colour drawn on and around the barge, and its units."""
        def chip(c) -> str:
            return (f'<span style="display:inline-block;width:1.4em;height:0.55em;margin-right:0.45em;'
                    f'vertical-align:middle;border:1px solid #888;background:rgb({c[0]},{c[1]},{c[2]})"></span>')

        rows = [(COL_CAP, "capability, all tugs: the largest force (N) the swarm can push in each direction, "
                          "drawn as a distance from the centre (scale above)"),
                (COL_WORST, "capability after the worst single tug loss (red: the command is outside it)"),
                (COL_WCMD, "commanded force Fx, Fy (N, same scale)"),
                (COL_WALLOC, "allocated force (N, same scale)"),
                (COL_ENV, "environmental load: the estimated force of current and wind on the barge (N, same "
                          "scale; its label: the equivalent current and where it sets)"),
                (COL_BAR, "thrust bar: thrust / u_max (red saturated, grey unavailable)"),
                (COL_GOAL, "goal (ghost; its gizmo sits beside it on the green line)"),
                (COL_DESIRED, "reference pose P_d(t)"),
                (COL_PATH, "planned path"),
                (COL_ROUTE, "route under way: its legs and numbered waypoints")]
        html = "<div style='font-size:0.8em;line-height:1.45;padding:0 0.75em'>" + "".join(
            f"<div>{chip(c)}{text}</div>" for c, text in rows) + "</div>"
        return self.gui.add_html(html)

    def _draw_cap_labels(self, cap) -> None:
        """Name the two capability curves in the scene, at their top (intact) and bottom (worst loss)."""
        sc = self.scene
        if not hasattr(self, "_cap_labels"):
            self._cap_labels = {
                "intact": sc.add_label("/barge/cap_intact_label", "", font_screen_scale=0.6, anchor="bottom-center",
                                       position=(0.0, 0.0, CAP_Z)),
                "worst": sc.add_label("/barge/cap_worst_label", "", font_screen_scale=0.6, anchor="top-center",
                                      position=(0.0, 0.0, CAP_Z), visible=False)}
            self.updates += 2
        per_m = 1.0 / cap.scale if cap.scale else 0.0
        lab = self._cap_labels
        if cap.scale > 0 and len(cap.intact):
            top = cap.intact[int(np.argmax(cap.intact[:, 1]))]
            lab["intact"].position = (float(top[0]), float(top[1]), CAP_Z)
            lab["intact"].text = f"capability, all tugs (1 m = {per_m:.1f} N)"
            self.updates += 2
        show = cap.worst is not None and cap.scale > 0
        if show:
            low = cap.worst[int(np.argmin(cap.worst[:, 1]))]
            lab["worst"].position = (float(low[0]), float(low[1]), CAP_Z)
            lab["worst"].text = f"without tug {cap.worst_id} (worst loss)"
            self.updates += 2
        lab["worst"].visible = show

    def _draw_hull(self, hull) -> None:
        if hull is self._hull_key or (self._hull_key is not None and hull == self._hull_key):
            self._hull_key = hull
            return
        self._hull_key = hull
        v = np.asarray(hull, dtype=float).reshape(-1, 2)
        self._hull = v
        self._hull_t = tuple(map(tuple, np.round(v, 9).tolist()))
        verts, faces = _prism(v, DECK_Z)
        sc = self.scene
        sc.add_mesh_simple("/barge/hull", verts, faces, color=COL_HULL, flat_shading=True, side="double",
                           cast_shadow=False, receive_shadow=False)
        sc.add_line_segments("/barge/deck", _segments(v, DECK_Z + 0.002, True), COL_OUTLINE, thickness=2.0,
                             thickness_units="screen")
        bow = float(np.max(v[:, 0]))
        sc.add_box("/barge/bow", color=(220, 60, 40), dimensions=(0.05, 0.05, 0.02),
                   position=(bow - 0.08, 0.0, DECK_Z + 0.01), cast_shadow=False, receive_shadow=False)
        ghost = _segments(v, 0.01, True)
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
            self._trail.clear()
            self._hist.clear()
            self._hist_t = -math.inf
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
        tugs = _tug_list(state)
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
                d["bar"].colors = _rgb(col)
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

    # Capability ---------------------------------------------------------------------------------------------
    def _capability(self, state) -> _CapInfo | None:
        raw = state.tugs
        if self._cap is not None and raw is self._cap_tugs:
            return self._cap
        tugs = _tug_list(state)
        key = tuple((t.id, t.x, t.y, t.alpha_deg, t.u_max, bool(t.available)) for t in tugs)
        self._cap_tugs = raw
        if self._cap is not None and self._cap.key == key:
            return self._cap
        self._cap = self.cache.get(("capability", self._hull_t, key), lambda: self._compute_capability(tugs, key))
        return self._cap

    def _compute_capability(self, tugs, key) -> _CapInfo:

        if not tugs:
            return _CapInfo(key, np.zeros((2, 2)), None, None, False, 0.0, None, None, "no tugs")
        B, u, mask = tug_arrays(tugs)
        ca = consequence_analysis(B, u, mask)
        hull = getattr(self, "_hull", None)
        R = 1.5 * (float(np.max(np.hypot(hull[:, 0], hull[:, 1]))) if hull is not None else 0.6)
        fmax = float(np.max(ca.intact.force)) if ca.intact.force.size else 0.0
        scale = R / fmax if fmax > 0 else 0.0

        def curve(c):
            th = np.radians(c.headings_deg)
            r = c.force * scale
            return np.column_stack([r * np.cos(th), r * np.sin(th)])

        intact_set = AttainableSet(B, u, mask)
        worst = worst_set = worst_id = None
        if ca.worst is not None:
            c = ca.losses[ca.worst]
            worst, worst_id = curve(c), tugs[ca.worst].id
            m2 = mask.copy()
            m2[ca.worst] = False
            worst_set = AttainableSet(B, u, m2)
        lines = [f"Intact: min force **{ca.intact.min_force():.1f} N**, moment "
                 f"+{ca.intact.moment_pos:.1f} / -{ca.intact.moment_neg:.1f} N m "
                 f"({'closure' if ca.intact.closure else 'NO closure'})"]
        if ca.worst is not None:
            c = ca.losses[ca.worst]
            lines.append(f"Worst single loss: tug {worst_id}, min force {c.min_force():.1f} N"
                         + ("" if c.closure else " - closure lost"))
        lines.append(f"Redundant: **{'yes' if ca.redundant else 'no'}** · curve scale 1 m = "
                     f"{(1 / scale if scale else 0):.1f} N")
        return _CapInfo(key, curve(ca.intact), worst, worst_id, ca.redundant, scale, intact_set, worst_set,
                        "  \n".join(lines))

    def _draw_capability(self, state) -> None:
        cap = self._capability(state)
        if cap is None:
            return
        if self._last.get("cap.drawn") != cap.key:
            self._last["cap.drawn"] = cap.key
            self.cap_intact.points = _segments(cap.intact, CAP_Z, True)
            self.updates += 1
            if cap.worst is not None:
                self.cap_worst.points = _segments(cap.worst, CAP_Z, True)
                self.updates += 1
            self._draw_cap_labels(cap)
        self._set("cap.iv", self.cap_intact, "visible", bool(cap.scale > 0))
        self._set("cap.wv", self.cap_worst, "visible", cap.worst is not None and cap.scale > 0)
        self._draw_environment(state, cap.scale)
        wc = tuple(state.wrench_command)
        wa = tuple(state.wrench_allocated)
        sc = cap.scale
        wkey = (cap.key, round(wc[0] * sc, 3), round(wc[1] * sc, 3), round(wa[0] * sc, 3), round(wa[1] * sc, 3),
                round(wc[2], 2))
        if wkey == self._wkey:
            return
        self._wkey = wkey
        for key, h, f, z in (("wcmd", self.wcmd, wkey[1:3], CAP_Z + 0.005),
                             ("walloc", self.walloc, wkey[3:5], CAP_Z + 0.01)):
            if self._last.get(key) != f:
                h.points = np.array([[[0.0, 0.0, z], [f[0], f[1], z]]], np.float32)
                self._last[key] = f
                self.updates += 1
        warn = ""
        w = np.array(wc, dtype=float)
        if cap.intact_set is not None and float(np.max(np.abs(w))) > 1e-3:  # not for rounding-noise wrenches
            if not cap.intact_set.contains(w):
                warn = "**Commanded wrench exceeds the intact capability (saturating)**"
            elif cap.worst_set is not None and not cap.worst_set.contains(w):
                warn = (f"**Warning:** the commanded wrench is outside the attainable set if tug {cap.worst_id} "
                        f"is lost (worst single loss)")
        self.warning = warn
        col = COL_WORST_BAD if warn else COL_WORST
        if self._last.get("cap.wcol") != col:
            self.cap_worst.colors = _rgb(col)
            self._last["cap.wcol"] = col
            self.updates += 1
        self._set("cap.md", self.cap_md, "content", cap.text)
        self._set("cap.warn", self.warn_md, "content", warn)

    def _draw_environment(self, state, scale: float) -> None:
        """The estimated environmental load on the barge (body frame, the capability's N-to-m scale), with the
        equivalent current as its label; hidden while the estimate is off or negligible."""
        env = getattr(state, "environment", None) or {}
        body = env.get("body")
        f = (0.0, 0.0) if not body or scale <= 0 else (round(body[0] * scale, 3), round(body[1] * scale, 3))
        on = bool(env.get("estimate_on")) and math.hypot(*f) >= 0.01
        cur, d = env.get("current_mps"), env.get("current_dir_deg")
        text = "load estimate" if cur is None or d is None else f"current {cur:.3f} m/s → {d % 360:05.1f}"
        key = (f, on, text)
        if self._last.get("env") == key:
            return
        self._last["env"] = key
        z = CAP_Z + 0.015
        if on:
            self.env_arrow.points = np.array([[[0.0, 0.0, z], [f[0], f[1], z]]], np.float32)
            self.env_label.position = (f[0], f[1], z + 0.005)
            self.env_label.text = text
        self.env_arrow.visible = on
        self.env_label.visible = on
        self.updates += 1

    # Plan, trail, charts, text -----------------------------------------------------------------------------
    def _draw_plan(self, state) -> None:
        plan = state.plan
        key = None if not plan else (tuple(plan.get("start", ())), tuple(plan.get("goal", ())),
                                     plan.get("duration_s"), tuple(plan.get("velocity", ())))
        if key == self._plan_key:
            return
        self._plan_key = key
        p = None if not plan else self.cache.get(("path", repr(sorted(plan.items()))), lambda: planned_path(plan))
        if p is None:
            self._set("path.v", self.path, "visible", False)
            return
        self.path.points = _segments(p[:, :2], 0.005)
        self.updates += 1
        self._set("path.v", self.path, "visible", True)

    def _draw_route(self, state) -> None:
        """The route under way (not a plain goal's, nor one done or aborted): its track lines and numbered
        waypoints, drawn again only when its legs change."""
        r = getattr(state, "route", None) or {}
        drawn = route_points(r) if r.get("name") != "goal" else []
        key = tuple(drawn) or None
        if key == self._route_key:
            return
        self._route_key = key
        for h in self._route_labels:
            h.visible = False
        if key is None:
            self._set("route.v", self.route, "visible", False)
            return
        pts = np.array(drawn)
        self.route.points = _segments(pts, 0.008)
        for i, (x, y) in enumerate(pts[1:]):
            if i >= len(self._route_labels):
                self._route_labels.append(self.scene.add_label(f"/route_wp/{i + 1}", str(i + 1),
                                                               position=(0.0, 0.0, 0.02)))
            h = self._route_labels[i]
            h.position = (float(x), float(y), 0.02)
            h.visible = True
        self.updates += 1 + len(pts)
        self._set("route.v", self.route, "visible", True)

    def _draw_placement(self, state) -> None:
        """The placement layer (console/viewer/placement.py); a fault there never stops the rest of the frame."""
        try:
            self.placement.draw(state)
        except Exception as e:  # noqa: BLE001 - drawn again on the next change
            self.placement.text = f"placement layer: {type(e).__name__}: {e}"

    def _draw_trail(self, state, now: float) -> None:
        x, y = float(state.pose[0]), float(state.pose[1])
        if not self._trail or math.hypot(x - self._trail[-1][0], y - self._trail[-1][1]) > 0.02:
            self._trail.append((x, y))
            self._trail_dirty = True
        if self._trail_dirty and len(self._trail) >= 2 and now - self._trail_sent >= self._trail_dt:
            self.trail.points = _segments(np.array(self._trail), 0.01)
            self.updates += 1
            self._trail_sent = now
            self._trail_dirty = False
            self._set("trail.v", self.trail, "visible", True)

    def _draw_charts(self, state, now: float) -> None:
        t = float(state.t)
        if t - self._hist_t >= 0.1:
            wc = state.wrench_command
            wa = state.wrench_allocated
            d = state.drag_estimate
            self._hist.append((t, wc[0], wa[0], wc[1], wa[1], wc[2], wa[2], d[0], d[1], d[2]))
            self._hist_t = t
            while self._hist and self._hist[0][0] < t - self.history_s:
                self._hist.popleft()
            self._hist_new = True
        if self._hist_new and len(self._hist) >= 2 and now - self._chart_sent >= self._chart_dt:
            h = np.array(self._hist, dtype=np.float64).T
            self.charts["Fx"].data = (h[0], h[1], h[2])
            self.charts["Fy"].data = (h[0], h[3], h[4])
            self.charts["Mz"].data = (h[0], h[5], h[6])
            self.charts["drag"].data = (h[0], h[7], h[8], h[9])
            self.updates += 4
            self._chart_sent = now
            self._hist_new = False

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
                self._trail.clear()
                self._hist.clear()
                self._hist_t = -math.inf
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
            self._draw_capability(state)
            self._draw_plan(state)
            self._draw_route(state)
            self._draw_placement(state)
            self._draw_trail(state, now)
            self._draw_charts(state, now)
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


class _Missing(enum.Enum):
    """The type of _MISSING: "not given", where None means something (a typed sentinel)."""
    MISSING = enum.auto()


_MISSING = _Missing.MISSING


def _tug_pose(t) -> tuple[float, float, float, bool]:
    """What a layout change of one tug sets: contact x, y (m, body), push direction (deg), enabled."""
    return (float(t.x), float(t.y), float(t.alpha_deg), bool(t.enabled))


def _same_tug_pose(a, b) -> bool:
    return (math.hypot(a[0] - b[0], a[1] - b[1]) < 1e-6 and abs(math.remainder(a[2] - b[2], 360.0)) < 1e-4
            and a[3] == b[3])


def _tug_text(t) -> str:
    """A tug's label in the 3D view: "T2" (its id), with its name beside it when that says more than tug-<id>."""
    name = t.name
    return f"T{t.id}" if not name or name == f"tug-{t.id}" else f"T{t.id} {name}"


def _tug_option(t) -> str:
    """The tug's entry in the viewer's "Selected tug" dropdown: "2 (tug-2)" (the id first)."""
    name = t.name
    return f"{t.id} ({name})" if name else str(t.id)


def _connection(server, client_id: int):
    """The websockets `ServerConnection` of a viewer client, or None.

    viser 1.1.1 exposes no public way to read a client's upgrade request (path, headers) or to close one client:
    the only place is the connection its internal `WebsockServer` keeps per live client
    (`_live_connections[client_id]`). Kept in this one function (and its two users below) so that a viser
    upgrade breaks one place; any failure returns None, which makes the client an anonymous watcher (fail
    closed)."""
    try:
        return server._websock_server._live_connections[client_id]
    except Exception:
        return None


def _request_path(server, client_id: int) -> str | None:
    """The request path (with query) of a viewer client's websocket upgrade, or None."""
    try:
        path = _connection(server, client_id).request.path
    except Exception:
        return None
    return path if isinstance(path, str) else None


def _browser_bypass(server, client_id: int) -> bool:
    """A browser straight at viser's internal port (it sent an `Origin`; the front door's relay sends none):
    a page of any site could read the mission there, so such clients are closed. True if it was closed."""
    conn = _connection(server, client_id)
    try:
        if conn is None or conn.request.headers.get("Origin") is None:
            return False
        loop = conn.loop  # viser's event loop (this callback may run in its thread pool)
        coro = conn.close(1008, "open the viewer through the console: /viewer/ on the API port")
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            asyncio.ensure_future(coro)
        else:
            asyncio.run_coroutine_threadsafe(coro, loop)
        return True
    except Exception:
        return False


_PANEL_SETTLE_MAX_S = 2.0


def _broadcast_buffer(server):
    return getattr(getattr(server, "_websock_server", None), "_broadcast_buffer", None)


def _broadcast_backlog_end(server) -> int | None:
    """The id of the last message in viser's broadcast buffer now (None if viser's internals changed)."""
    buf = _broadcast_buffer(server)
    counter = getattr(buf, "message_counter", None)
    return None if counter is None else int(counter) - 1


def _broadcast_cursor(server, client_id: int) -> int | None:
    """The id of the last broadcast message viser has sent to this client (None if unknown)."""
    cursors = getattr(_broadcast_buffer(server), "generator_cursors", None)
    try:
        value = cursors.get(client_id) if cursors is not None else None
    except Exception:
        return None
    return None if value is None else int(value)


def _embedded_of(path: str | None) -> bool:
    """Did the front door say this client is embedded in the dashboard (`embed=1` on the upstream path)?"""
    if not path:
        return False
    try:
        return parse_qs(urlsplit(path).query).get("embed") == ["1"]
    except ValueError:
        return False


def _ticket_of(path: str | None) -> str | None:
    if not path:
        return None
    try:
        vals = parse_qs(urlsplit(path).query).get("ticket") or []
    except ValueError:
        return None
    return vals[0] if len(vals) == 1 and vals[0] else None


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

    def __init__(self, live: "LiveScene", client, station: str | None, *, follow: bool = True,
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
        self._undo: deque = deque(maxlen=UNDO_DEPTH)  # layout changes made here, newest last (see undo_layout)
        self._goal_key: tuple | None = None
        snap = self.loop.snapshot
        gui = client.gui
        self.centre_btn = self._build_centre(snap)
        with gui.add_folder("View", order=60, expand_by_default=False):
            self.follow = gui.add_checkbox("camera follows barge", follow)
        if self.authorized:
            self._build_controls(snap)
            self._build_recordings()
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
                                            float(round(math.degrees(_wrap(math.radians(a0))))))
            self.tug_apply = gui.add_button("Apply push direction")
            self.tug_enabled = gui.add_checkbox("enabled", bool(snap.tugs[0].enabled) if snap.tugs else True)
            self.undo_btn = self._build_undo()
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
                self._submit_layout(tid, self._cmd(SetTug, id=tid, alpha=math.radians(float(self.tug_alpha.value))),
                                    f"Tug {tid} push direction")

        async def on_enabled(ev):
            tid = self._selected_id()
            if ev.client is None or tid is None:
                return
            self._submit_layout(tid, self._cmd(SetTug, id=tid, enabled=bool(self.tug_enabled.value)),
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

    def _build_recordings(self) -> None:
        """A Recordings panel: pick a recording of the folder and replay it in this client's view."""
        store = self.live.rec_store
        if store is None:
            return
        gui = self.client.gui
        with gui.add_folder("Recordings", order=35, expand_by_default=False):
            self.rec_dd = gui.add_dropdown("recording", ["(none yet)"], initial_value="(none yet)")
            self.rec_refresh = gui.add_button("Refresh list")
            self.rec_play = gui.add_button("Replay here")

        def names():
            return [i.name for i in store.list() if not i.damaged or i.message_count > 0] or ["(none yet)"]

        async def on_refresh(ev):
            opts = await asyncio.to_thread(names)
            self.rec_dd.options = opts
            if self.rec_dd.value not in opts:
                self.rec_dd.value = opts[-1]

        async def on_play(ev):
            name = self.rec_dd.value
            try:
                path = store.resolve(name)
                await asyncio.to_thread(self.replay, str(path))
            except Exception as e:  # a bad or vanished file: tell the operator, keep the live view
                self.notify("Replay refused", f"{name}: {e}")

        self.rec_refresh.on_click(on_refresh)
        self.rec_play.on_click(on_play)
        try:
            self.rec_dd.options = names()
            self.rec_dd.value = self.rec_dd.options[-1]
        except OSError:
            pass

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
            self.tug_alpha.value = float(round(math.degrees(_wrap(math.radians(t.alpha_deg)))))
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
        return self._tell_result(self.loop.submit(cmd), kind, key, what)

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
        elif event.phase == "end":
            if await self._settled("goal"):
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
        turned = yaw is not None and abs(_wrap(yaw - math.radians(t.alpha_deg))) > math.radians(0.5)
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
        return self._submit_layout(tug_id, cmd, what)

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

    def _build_undo(self):
        btn = self.client.gui.add_button("Undo layout", disabled=True,
                                         hint="Put back the tug of the last layout change made in this viewer")

        async def on_undo(ev):
            self.undo_layout()

        btn.on_click(on_undo)
        self._undo_shown = None
        return btn

    def _submit_layout(self, tug_id: int, cmd, what: str) -> Future:
        """Submit a change of one tug made in this viewer; once the loop accepts it, remember the tug as it was
        before and after, for "Undo layout"."""
        key = f"tug:{tug_id}"
        before = next((t for t in self.loop.snapshot.tugs if t.id == tug_id), None)
        fut = self._submit(cmd, "tug", key, what)

        def done(f: Future) -> None:  # on the loop thread: a deque append only
            if before is not None and not f.cancelled() and f.exception() is None and f.result() is not None:
                self._undo.append((tug_id, _tug_pose(before), _tug_pose(f.result()), what))

        fut.add_done_callback(done)
        return fut

    def undo_layout(self) -> Future:
        """Put the tug of the last layout change made in this viewer back as it was (contact, push direction,
        enabled). A command like the change itself: it carries this station, so the loop refuses it (409) unless
        this station is in command, and a replaying client is refused; refused too when nothing is left to undo
        or the tug was changed since by anyone (an undo never overwrites a newer change). A refused undo stays
        on the list."""

        try:
            entry = self._undo.pop()
        except IndexError:
            return self._resolved(None, "Undo layout",
                                  Refused(409, "nothing to undo: no layout change was made in this viewer"))
        tug_id, before, after, what = entry
        key = f"tug:{tug_id}"
        t = next((t for t in self.loop.snapshot.tugs if t.id == tug_id), None)
        if t is None:
            return self._resolved(key, "Undo layout", Refused(404, f"tug {tug_id} is gone: nothing to undo"))
        if not _same_tug_pose(_tug_pose(t), after):
            return self._resolved(key, "Undo layout",
                                  Refused(409, f"tug {tug_id} was changed after '{what}': not undone"))
        x, y, alpha_deg, enabled = before
        fut = self._submit(self._cmd(SetTug, id=tug_id, x=x, y=y, alpha=math.radians(alpha_deg), enabled=enabled),
                           "tug", key, f"Undo {what}")

        def done(f: Future) -> None:
            if f.cancelled() or f.exception() is not None:
                self._undo.append(entry)

        fut.add_done_callback(done)
        return fut

    def _sync_undo(self) -> None:
        last = self._undo[-1][3] if self._undo else None
        if last != self._undo_shown:
            self._undo_shown = last
            self.undo_btn.disabled = last is None
            self.undo_btn.label = "Undo layout" if last is None else f"Undo layout: {last}"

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
                    self._sync_undo()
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


def start_viser(host: str, port: int, label: str, pose) -> "viser.ViserServer":
    """The one viser start-up (live scene and standalone replay): no banner (the console prints the URL itself),
    a busy port is an error (viser would silently move to another), the first camera looks at `pose`."""
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
    actual = server.get_port()
    if port != 0 and actual != port:
        server.stop()
        raise SceneError(f"viewer port {port} on {host} is busy (viser would have moved to {actual}); "
                         f"free it or choose another viewer port")
    try:
        server.initial_camera.position = (float(pose[0]) + 0.3, float(pose[1]) - 1.3, 2.4)
        server.initial_camera.look_at = (float(pose[0]) + 0.3, float(pose[1]), 0.0)
    except Exception:  # a viser without initial_camera: keep the client's default
        pass
    return server


def serve_replay(path: str, host: str = "127.0.0.1", port: int = 8080):
    """A standalone viewer replaying `path`: returns (server, view, replayer); the caller blocks and stops."""
    src = ReplaySource(path)
    server = start_viser(host, port, "Tugswarm replay", src.state_at(src.start_s).pose)
    a = src.rec.control_arrays() if (src.end_s - src.start_s) < 1200 else None
    if a is not None and a["t"].size:
        lo, hi = a["pose"][:, :2].min(axis=0) - 5, a["pose"][:, :2].max(axis=0) + 5
        extent = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    else:
        p = np.array(src.state_at(src.start_s).pose[:2])
        extent = (p[0] - 50, p[0] + 50, p[1] - 50, p[1] + 50)
    ws = src.config.get("workspace")
    view = SceneView(server, hull_vertices=src.config.get("hull", {}).get("polygon"), extent=extent,
                     workspace=tuple(ws) if ws else None, interactive=False)
    rp = Replayer(src, view).start()
    return server, view, rp


class LiveScene:
    """The live console view of a ControlLoop: one ClientView per connected viewer client. Construct (binds
    viser to `host`:`port`, 0 = any free port; keep it on loopback behind `console.viewer_proxy`), `start()`
    the update thread, `stop()` both. Callbacks only enqueue commands; refusals come back as notifications."""

    def __init__(self, loop, host: str = "127.0.0.1", port: int = 8080, *, rate_hz: float = 25.0,
                 label: str = "Tugswarm", follow: bool = True, recordings_dir=None,
                 ticket_ttl_s: float = 10.0) -> None:

        self.loop = loop
        self.rate_hz = float(rate_hz)
        self.host = host
        self.ticket_ttl_s = float(ticket_ttl_s)
        self.cache = SceneCache()
        self._follow = bool(follow)
        self._results: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.notices: deque = deque(maxlen=50)  # (title, body) of notifications sent to any client, newest last
        self._draw_us: deque[float] = deque(maxlen=2000)
        self._draw_n: deque[int] = deque(maxlen=2000)
        self._tickets: dict[str, tuple[str, float]] = {}
        self._lock = threading.Lock()            # views, tickets
        self._views: dict[int, ClientView] = {}
        self._gone: set[int] = set()             # clients that left while their view was being built
        self.rec_store = None
        if recordings_dir is not None:
            self.rec_store = RecordingStore(recordings_dir)
        sc = loop.scenario
        snap = loop.snapshot
        self.extent = self._extent(sc, snap)
        server = start_viser(host, port, label, snap.pose)
        self.server = server
        self.port = server.get_port()
        try:
            self.door = guard_scene(self)   # viser's internal port admits only what the front door relays
            # Plain `def`: viser runs them in its thread pool, so building a view never blocks its event loop.
            server.on_client_connect(self._on_connect)
            server.on_client_disconnect(self._on_disconnect)
        except BaseException:
            server.stop()
            raise

    @staticmethod
    def _extent(sc, snap) -> tuple[float, float, float, float]:
        if sc.workspace is not None:
            a, b, c, d = sc.workspace
            m = 0.1 * max(b - a, d - c)
            return (a - m, b + m, c - m, d + m)
        pts = [tuple(sc.mission.start[:2]), tuple(snap.pose[:2])]
        if getattr(sc.mission, "goal", None) is not None:
            pts.append(tuple(sc.mission.goal[:2]))
        p = np.array(pts, dtype=float)
        lo, hi = p.min(axis=0) - 20.0, p.max(axis=0) + 20.0
        return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))

    # Tickets and clients ------------------------------------------------------------------------------------
    def issue_ticket(self, station: str) -> str:
        """A one-time ticket for a viewer connection of `station` (the front door checked the credential):
        random, single use, valid for `ticket_ttl_s` (about 10 s)."""
        if not isinstance(station, str) or not station:
            raise ValueError("a ticket needs a station")
        t = secrets.token_urlsafe(24)
        now = time.monotonic()
        with self._lock:
            for k in [k for k, (_, exp) in self._tickets.items() if exp < now]:
                del self._tickets[k]
            if len(self._tickets) > 1000:  # a flood of unredeemed tickets: drop the oldest
                for k in list(self._tickets)[:500]:
                    del self._tickets[k]
            self._tickets[t] = (station, now + self.ticket_ttl_s)
        return t

    def _redeem(self, ticket: str | None) -> str | None:
        if not ticket:
            return None
        with self._lock:
            entry = self._tickets.pop(ticket, None)
        if entry is None or entry[1] < time.monotonic():
            return None
        return entry[0]

    def _on_connect(self, client) -> None:
        station = self._redeem(_ticket_of(_request_path(self.server, client.client_id)))
        if station is None and _browser_bypass(self.server, client.client_id):
            self.notices.append(("viewer client refused", "a browser connected to viser's internal port"))
            return
        try:
            path = _request_path(self.server, client.client_id)
            cv = ClientView(self, client, station, follow=self._follow, embedded=_embedded_of(path))
            cv.draw_live(self.loop.snapshot)  # the first frame now, not at the next snapshot
            cv.on_connected()
        except Exception as e:  # e.g. the client left half way: nothing to show it
            self.notices.append(("viewer client error", f"{type(e).__name__}: {e}"))
            return
        with self._lock:
            gone = client.client_id in self._gone
            self._gone.discard(client.client_id)
            if not gone:
                self._views[client.client_id] = cv
        if gone:
            cv.close()

    def _on_disconnect(self, client) -> None:
        with self._lock:
            cv = self._views.pop(client.client_id, None)
            if cv is None:
                self._gone.add(client.client_id)
                if len(self._gone) > 10_000:
                    self._gone.clear()
        if cv is not None:
            cv.close()

    def views(self, station: str | None | _Missing = _MISSING) -> list[ClientView]:
        """The live client views (of one station when given; station=None: the watchers)."""
        with self._lock:
            vs = list(self._views.values())
        return vs if station is _MISSING else [v for v in vs if v.station == station]

    def view_of(self, client_id: int) -> ClientView | None:
        with self._lock:
            return self._views.get(client_id)

    # Replay (per client) ------------------------------------------------------------------------------------
    def replay(self, path, station: str | None = None) -> dict:
        """Replay a recording in the viewer clients of `station` (every client when None); the others stay
        live. Opens the file first (a bad one raises before any view changes). Returns what is replayed and
        the client ids showing it."""

        src = ReplaySource(path)
        targets = [v for v in self.views() if station is None or v.station == station]
        out: dict[str, Any] = {"replaying": src.name, "start_s": src.start_s, "end_s": src.end_s,
                               "damaged": src.damaged, "clients": []}
        for i, v in enumerate(targets):
            try:  # a source per client: each has its own timeline (and ReplaySource's cache is not shared)
                v.replay(source=src if i == 0 else ReplaySource(path))
                out["clients"].append(v.client_id)
            except SceneError:  # that client left meanwhile
                pass
        return out

    def end_replay(self, station: str | None = None) -> None:
        for v in self.views():
            if station is None or v.station == station:
                v.end_replay()

    @property
    def replaying(self) -> dict[int, str]:
        """client id -> the recording it replays (empty: every client is live)."""
        return {v.client_id: v.replaying for v in self.views() if v.replaying is not None}

    # The update thread --------------------------------------------------------------------------------------
    def _drain_results(self) -> None:

        while True:
            try:
                cv, kind, key, fut, what = self._results.get_nowait()
            except queue.Empty:
                return
            exc = fut.exception()
            if exc is not None:
                status = getattr(exc, "status", 500)
                reason = getattr(exc, "reason", str(exc)) if isinstance(exc, Refused) else f"{type(exc).__name__}: {exc}"
                cv.notify(f"{what}: refused ({status})", reason, color="red")
            elif kind == "fleet":   # what the tugs answered (a tug may deny an arm): said, not only on failure
                res = fut.result()
                if isinstance(res, Future):       # the loop took it; the tugs' COMMAND_ACKs are still to come
                    cv._tell_result(res, kind, key, what)
                    continue
                cv.notify(what, fleet_answer(res), color="green")
            if key is not None:
                cv.view.release(key, after_seq=self.loop.snapshot.seq)

    def notify(self, title: str, body: str, *, color: str = "red", station: str | None | _Missing = _MISSING) -> None:
        """A notification to every client (or those of one station)."""
        self.notices.append((title, body))
        for v in self.views(station):
            try:
                v.client.add_notification(title, body, auto_close_seconds=8.0, color=color)
            except Exception:  # a client that just left
                pass

    def update_once(self) -> int:
        """Process results and draw the latest snapshot into every live client view once (the update thread's
        step; tests call it). Returns the handle updates made."""
        self._drain_results()
        snap = self.loop.snapshot
        total = 0
        t0 = time.perf_counter()
        for v in self.views():
            try:
                total += v.draw_live(snap)
            except Exception as e:  # one client (e.g. just leaving) must not stop the others' updates
                if not v.closed:
                    self.notices.append(("scene update error", f"client {v.client_id}: {type(e).__name__}: {e}"))
        dt = (time.perf_counter() - t0) * 1e6
        if total:
            self._draw_us.append(dt)
            self._draw_n.append(total)
        return total

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        nxt = time.perf_counter()
        last_seq = -1
        last_n = -1
        while not self._stop.is_set():
            try:
                seq = self.loop.snapshot.seq
                with self._lock:
                    n = len(self._views)
                if seq != last_seq or n != last_n or not self._results.empty():
                    last_seq, last_n = seq, n
                    self.update_once()
            except Exception as e:  # the view must not die on one bad state
                traceback.print_exc()
                self.notices.append(("scene update error", f"{type(e).__name__}: {e}"))
            nxt += period
            d = nxt - time.perf_counter()
            if d > 0:
                self._stop.wait(d)
            else:
                nxt = time.perf_counter()

    def start(self) -> "LiveScene":
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="scene-update", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        for v in self.views():
            v.close()
        self.server.stop()

    def stats(self) -> dict:
        """Cost of the scene updates that changed something (all clients): per update (us) and per handle
        update (us), and how many clients are connected."""
        clients = len(self.views())
        if not self._draw_us:
            return {"updates": 0, "clients": clients}
        a = np.array(self._draw_us)
        n = np.array(self._draw_n, dtype=float)
        return {"updates": int(a.size), "update_us_p50": float(np.percentile(a, 50)),
                "update_us_p99": float(np.percentile(a, 99)), "update_us_mean": float(a.mean()),
                "handles_per_update": float(n.mean()), "us_per_handle": float(a.sum() / n.sum()),
                "clients": clients}
