"""What the scene draws over the water besides the barge: the planned path, the route under way and the trail
(`TrackLayer`), and the Charts folder's histories of force and drag estimates (`ChartsLayer`). Each is composed
into a `SceneView` and draws through its `_set` (a handle touched only when its value changed)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from console.recording.schema import route_points

from .shapes import planned_path, segments
from .style import COL_PATH, COL_ROUTE, COL_TRAIL

__all__ = ["ChartsLayer", "TrackLayer"]


class TrackLayer:
    """The planned path (from snapshot.plan), the route under way with numbered waypoints, and the trail of the
    barge (a ring buffer, sent at most every `trail_dt` s)."""

    def __init__(self, view, *, trail_len: int = 2000, trail_dt: float = 0.25) -> None:
        self.view = view
        sc = view.scene
        self.path = sc.add_line_segments("/path", segments(np.zeros((2, 2)), 0.005), COL_PATH, thickness=3.0,
                                         thickness_units="screen", visible=False)
        self.trail = sc.add_line_segments("/trail", segments(np.zeros((2, 2)), 0.01), COL_TRAIL, thickness=2.0,
                                          thickness_units="screen", visible=False)
        self.route = sc.add_line_segments("/route", segments(np.zeros((2, 2)), 0.008), COL_ROUTE, thickness=2.5,
                                          thickness_units="screen", visible=False)
        self.route_labels: list = []
        self._route_key: tuple | None = None
        self._plan_key: tuple | None = None
        self._trail: deque[tuple[float, float]] = deque(maxlen=int(trail_len))
        self._trail_dt = float(trail_dt)
        self._trail_sent = 0.0
        self._trail_dirty = False

    def clear(self) -> None:
        self._trail.clear()

    def draw(self, state, now: float) -> None:
        self._draw_plan(state)
        self._draw_route(state)
        self._draw_trail(state, now)

    def _draw_plan(self, state) -> None:
        v = self.view
        plan = state.plan
        key = None if not plan else (tuple(plan.get("start", ())), tuple(plan.get("goal", ())),
                                     plan.get("duration_s"), tuple(plan.get("velocity", ())))
        if key == self._plan_key:
            return
        self._plan_key = key
        p = None if not plan else v.cache.get(("path", repr(sorted(plan.items()))), lambda: planned_path(plan))
        if p is None:
            v._set("path.v", self.path, "visible", False)
            return
        self.path.points = segments(p[:, :2], 0.005)
        v.updates += 1
        v._set("path.v", self.path, "visible", True)

    def _draw_route(self, state) -> None:
        """The route under way (not a plain goal's, nor one done or aborted): its track lines and numbered
        waypoints, drawn again only when its legs change."""
        v = self.view
        r = getattr(state, "route", None) or {}
        drawn = route_points(r) if r.get("name") != "goal" else []
        key = tuple(drawn) or None
        if key == self._route_key:
            return
        self._route_key = key
        for h in self.route_labels:
            h.visible = False
        if key is None:
            v._set("route.v", self.route, "visible", False)
            return
        pts = np.array(drawn)
        self.route.points = segments(pts, 0.008)
        for i, (x, y) in enumerate(pts[1:]):
            if i >= len(self.route_labels):
                self.route_labels.append(v.scene.add_label(f"/route_wp/{i + 1}", str(i + 1),
                                                           position=(0.0, 0.0, 0.02)))
            h = self.route_labels[i]
            h.position = (float(x), float(y), 0.02)
            h.visible = True
        v.updates += 1 + len(pts)
        v._set("route.v", self.route, "visible", True)

    def _draw_trail(self, state, now: float) -> None:
        v = self.view
        x, y = float(state.pose[0]), float(state.pose[1])
        if not self._trail or math.hypot(x - self._trail[-1][0], y - self._trail[-1][1]) > 0.02:
            self._trail.append((x, y))
            self._trail_dirty = True
        if self._trail_dirty and len(self._trail) >= 2 and now - self._trail_sent >= self._trail_dt:
            self.trail.points = segments(np.array(self._trail), 0.01)
            v.updates += 1
            self._trail_sent = now
            self._trail_dirty = False
            v._set("trail.v", self.trail, "visible", True)


class ChartsLayer:
    """The Charts folder: commanded vs allocated Fx, Fy, Mz and the drag estimates (Fig. 6) over the last
    `history_s` s of mission time, sampled every 0.1 s and sent at most every `chart_dt` s."""

    def __init__(self, view, *, history_s: float = 15.0, chart_dt: float = 0.2) -> None:
        self.view = view
        self.history_s = float(history_s)
        self._chart_dt = float(chart_dt)
        self._hist: deque[tuple] = deque()     # (t, wrench command/allocated per axis, drag estimate) samples
        self._hist_t = -math.inf
        self._hist_new = False
        self._chart_sent = 0.0
        gui = view.gui
        with gui.add_folder("Charts", order=40):
            z = np.zeros(2)
            x_scale = {"x": {"time": False, "auto": True}}
            self.charts = {}
            for key, title in (("Fx", "Fx (N): commanded vs allocated"), ("Fy", "Fy (N): commanded vs allocated"),
                               ("Mz", "Mz (N m): commanded vs allocated")):
                self.charts[key] = gui.add_uplot(
                    (z, z, z), ({"label": "t (s)"}, {"label": f"{key} cmd", "stroke": "#e040c0", "width": 2},
                                {"label": f"{key} alloc", "stroke": "#2090e0", "width": 2, "dash": [6, 4]}),
                    title=title, scales=x_scale, legend={"show": True}, aspect=2.0)
            self.charts["drag"] = gui.add_uplot(
                (z, z, z, z), ({"label": "t (s)"}, {"label": "X_u", "stroke": "#e04040", "width": 2},
                               {"label": "Y_v", "stroke": "#40b040", "width": 2},
                               {"label": "N_r", "stroke": "#4060e0", "width": 2}),
                title="Drag estimates (Fig. 6)", scales=x_scale, legend={"show": True}, aspect=2.0)

    def clear(self) -> None:
        self._hist.clear()
        self._hist_t = -math.inf

    def draw(self, state, now: float) -> None:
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
            self.view.updates += 4
            self._chart_sent = now
            self._hist_new = False
