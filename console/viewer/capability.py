"""The scene's capability layer: the attainable force around the barge (intact and after the worst single tug
loss), the commanded and allocated force, the estimated environmental load, and the Capability folder.
Curves are computed once per layout (and hull) for all the views of a scene (`SceneCache`)."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from console.state import TugState, tug_arrays
from engine.grasp import AttainableSet, consequence_analysis

from .shapes import rgb, segments
from .style import (
    CAP_Z,
    COL_BAR,
    COL_CAP,
    COL_DESIRED,
    COL_ENV,
    COL_GOAL,
    COL_PATH,
    COL_ROUTE,
    COL_WALLOC,
    COL_WCMD,
    COL_WORST,
    COL_WORST_BAD,
)

__all__ = ["CapInfo", "CapabilityLayer", "SceneCache", "compute_capability", "legend_html", "tug_list"]


def tug_list(state) -> tuple[TugState, ...]:
    """The state's tugs (TugState; dicts with the same keys, e.g. from JSON, are converted)."""
    return tuple(TugState(**t) if isinstance(t, dict) else t for t in state.tugs)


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
class CapInfo:
    key: tuple
    intact: np.ndarray        # (k, 2) curve points, m (barge frame)
    worst: np.ndarray | None  # (k, 2) or None
    worst_id: int | None
    redundant: bool
    scale: float              # m per N
    intact_set: Any
    worst_set: Any
    text: str


class CapabilityLayer:
    """The capability of one SceneView: the curves (intact, worst single loss) around the barge with their
    labels, the commanded and allocated force arrows, the estimated environmental load, and the Capability
    folder (figures, warning, legend). Curves are computed once per layout through the view's SceneCache."""

    def __init__(self, view) -> None:
        self.view = view
        sc = view.scene
        self.info: CapInfo | None = None
        self._tugs_raw = None
        self._wkey: tuple | None = None
        self.warning = ""                     # the capability warning currently shown ("" = none)
        self.cap_intact = sc.add_line_segments("/barge/cap_intact", segments(np.zeros((2, 2)), CAP_Z), COL_CAP,
                                               thickness=2.0, thickness_units="screen", visible=False)
        self.cap_worst = sc.add_line_segments("/barge/cap_worst", segments(np.zeros((2, 2)), CAP_Z), COL_WORST,
                                              thickness=2.0, thickness_units="screen", visible=False)
        self.wcmd = sc.add_line_segments("/barge/wrench_cmd", segments(np.zeros((2, 2)), CAP_Z + 0.005),
                                         COL_WCMD, thickness=4.0, thickness_units="screen")
        self.walloc = sc.add_line_segments("/barge/wrench_alloc", segments(np.zeros((2, 2)), CAP_Z + 0.01),
                                           COL_WALLOC, thickness=2.0, thickness_units="screen")
        self.env_arrow = sc.add_line_segments("/barge/environment", segments(np.zeros((2, 2)), CAP_Z + 0.015),
                                              COL_ENV, thickness=5.0, thickness_units="screen", visible=False)
        self.env_label = sc.add_label("/barge/environment/label", "", position=(0.0, 0.0, CAP_Z + 0.02),
                                      visible=False)
        self.labels = {
            "intact": sc.add_label("/barge/cap_intact_label", "", font_screen_scale=0.6, anchor="bottom-center",
                                   position=(0.0, 0.0, CAP_Z)),
            "worst": sc.add_label("/barge/cap_worst_label", "", font_screen_scale=0.6, anchor="top-center",
                                  position=(0.0, 0.0, CAP_Z), visible=False)}
        gui = view.gui
        with gui.add_folder("Capability", order=30):
            self.cap_md = gui.add_markdown("")
            self.warn_md = gui.add_markdown("")
            self.legend = gui.add_html(legend_html())

    def forget(self) -> None:
        self.info = self._tugs_raw = self._wkey = None

    def of(self, state) -> CapInfo | None:
        """The capability of the state's layout (the last one's when the tugs are the same object)."""
        raw = state.tugs
        if self.info is not None and raw is self._tugs_raw:
            return self.info
        tugs = tug_list(state)
        key = tuple((t.id, t.x, t.y, t.alpha_deg, t.u_max, bool(t.available)) for t in tugs)
        self._tugs_raw = raw
        if self.info is not None and self.info.key == key:
            return self.info
        hull = getattr(self.view, "_hull", None)
        self.info = self.view.cache.get(("capability", self.view._hull_t, key),
                                        lambda: compute_capability(tugs, key, hull))
        return self.info

    def draw(self, state) -> None:
        v = self.view
        cap = self.of(state)
        if cap is None:
            return
        if v._last.get("cap.drawn") != cap.key:
            v._last["cap.drawn"] = cap.key
            self.cap_intact.points = segments(cap.intact, CAP_Z, True)
            v.updates += 1
            if cap.worst is not None:
                self.cap_worst.points = segments(cap.worst, CAP_Z, True)
                v.updates += 1
            self._draw_labels(cap)
        v._set("cap.iv", self.cap_intact, "visible", bool(cap.scale > 0))
        v._set("cap.wv", self.cap_worst, "visible", cap.worst is not None and cap.scale > 0)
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
            if v._last.get(key) != f:
                h.points = np.array([[[0.0, 0.0, z], [f[0], f[1], z]]], np.float32)
                v._last[key] = f
                v.updates += 1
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
        if v._last.get("cap.wcol") != col:
            self.cap_worst.colors = rgb(col)
            v._last["cap.wcol"] = col
            v.updates += 1
        v._set("cap.md", self.cap_md, "content", cap.text)
        v._set("cap.warn", self.warn_md, "content", warn)

    def _draw_labels(self, cap) -> None:
        """Name the two capability curves in the scene, at their top (intact) and bottom (worst loss)."""
        v = self.view
        per_m = 1.0 / cap.scale if cap.scale else 0.0
        lab = self.labels
        if cap.scale > 0 and len(cap.intact):
            top = cap.intact[int(np.argmax(cap.intact[:, 1]))]
            lab["intact"].position = (float(top[0]), float(top[1]), CAP_Z)
            lab["intact"].text = f"capability, all tugs (1 m = {per_m:.1f} N)"
            v.updates += 2
        show = cap.worst is not None and cap.scale > 0
        if show:
            low = cap.worst[int(np.argmin(cap.worst[:, 1]))]
            lab["worst"].position = (float(low[0]), float(low[1]), CAP_Z)
            lab["worst"].text = f"without tug {cap.worst_id} (worst loss)"
            v.updates += 2
        lab["worst"].visible = show

    def _draw_environment(self, state, scale: float) -> None:
        """The estimated environmental load on the barge (body frame, the capability's N-to-m scale), with the
        equivalent current as its label; hidden while the estimate is off or negligible."""
        v = self.view
        env = getattr(state, "environment", None) or {}
        body = env.get("body")
        f = (0.0, 0.0) if not body or scale <= 0 else (round(body[0] * scale, 3), round(body[1] * scale, 3))
        on = bool(env.get("estimate_on")) and math.hypot(*f) >= 0.01
        cur, d = env.get("current_mps"), env.get("current_dir_deg")
        text = "load estimate" if cur is None or d is None else f"current {cur:.3f} m/s → {d % 360:05.1f}"
        key = (f, on, text)
        if v._last.get("env") == key:
            return
        v._last["env"] = key
        z = CAP_Z + 0.015
        if on:
            self.env_arrow.points = np.array([[[0.0, 0.0, z], [f[0], f[1], z]]], np.float32)
            self.env_label.position = (f[0], f[1], z + 0.005)
            self.env_label.text = text
        self.env_arrow.visible = on
        self.env_label.visible = on
        v.updates += 1


def compute_capability(tugs, key, hull) -> CapInfo:
    """The capability of a layout (TugStates) drawn around a hull ((k, 2) vertices or None): the curves scaled so
    the strongest direction reaches 1.5 hull radii, the attainable sets for the warnings, and the folder's text."""
    if not tugs:
        return CapInfo(key, np.zeros((2, 2)), None, None, False, 0.0, None, None, "no tugs")
    B, u, mask = tug_arrays(tugs)
    ca = consequence_analysis(B, u, mask)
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
    return CapInfo(key, curve(ca.intact), worst, worst_id, ca.redundant, scale, intact_set, worst_set,
                   "  \n".join(lines))


def legend_html() -> str:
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
    return "<div style='font-size:0.8em;line-height:1.45;padding:0 0.75em'>" + "".join(
        f"<div>{chip(c)}{text}</div>" for c, text in rows) + "</div>"
