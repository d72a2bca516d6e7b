"""The placement layer of the operator scene (issue 14 item 4), kept apart from scene.py's own drawing.

Under /barge (it moves with the barge, body frame):
  * /barge/placement/heat   the heat map along the hull: what one more tug at each station would add to the
                            capability (after the worst single loss once the swarm could tolerate one;
                            console.loop.placement.heat_of), drawn just outside the hull from blue (nothing) to
                            red (the most); a sphere and a label at the best station. Recomputed on the first draw
                            after a layout change (a few ms; shared by every view through the SceneCache).
  * /barge/placement/ghost* the suggested layout on show (snapshot.proposal): translucent tugs at the suggested
                            stations, a line from each tug to its ghost, the capability before and after.
  * /barge/placement/rg*    the re-grasp proposed or under way (snapshot.regrasp): each moving tug's station (a
                            ring), its transit path along the hull, and where it is now with its progress.
The Placement GUI folder says the same in words; for a station that may command, its buttons suggest a
layout, apply the suggestion on show and accept a proposed re-grasp (the loop checks the authority).
"""

from __future__ import annotations

import math
from concurrent.futures import Future

import numpy as np

from console.loop.commands import AcceptRegrasp, ApplyPlacement, SuggestPlacement
from console.loop.placement import heat_of
from engine import Hull
from engine.placement import Perimeter

from .style import BOAT_H, BOAT_LEN, BOAT_W, DECK_Z, TUG_Z

HEAT_Z_OFF = 0.004     # m above the deck
GHOST_OPACITY = 0.45


def _yaw_wxyz(a: float) -> tuple[float, float, float, float]:
    return (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))


def heat_colors(v: np.ndarray) -> np.ndarray:
    """(M,) values in [0, 1] -> (M, 3) uint8: blue, cyan, yellow, red."""
    stops = np.array([[40, 70, 200], [40, 200, 220], [250, 220, 40], [230, 40, 30]], dtype=float)
    x = np.clip(v, 0.0, 1.0) * (len(stops) - 1)
    i = np.minimum(x.astype(int), len(stops) - 2)
    f = (x - i)[:, None]
    return (stops[i] * (1 - f) + stops[i + 1] * f).astype(np.uint8)


def perimeter_path(hull: np.ndarray, s0: float, d: float, n: int = 24) -> np.ndarray:
    """Points (n, 2) along the hull boundary from arc position s0 over the signed arc distance d."""
    per = Perimeter(Hull(hull, "hull", recenter=False))
    s = s0 + np.linspace(0.0, d, n)
    return per.point(s)


class PlacementLayer:
    """Draws the heat map, the suggestion's ghosts and the re-grasp plan for one SceneView."""

    def __init__(self, view) -> None:
        self.view = view
        self.z = DECK_Z + HEAT_Z_OFF
        self.tug_z, self.boat = TUG_Z, (BOAT_LEN, BOAT_W, BOAT_H)
        sc = view.scene
        self.heat = sc.add_line_segments("/barge/placement/heat", np.zeros((1, 2, 3), np.float32),
                                         np.zeros((1, 2, 3), np.uint8), thickness=4.0, thickness_units="screen",
                                         visible=False)
        self.best = sc.add_icosphere("/barge/placement/best", radius=0.025, color=(230, 40, 30),
                                     position=(0.0, 0.0, self.z), visible=False, cast_shadow=False)
        self.best_label = sc.add_label("/barge/placement/best/label", "", position=(0.0, 0.0, 0.05),
                                       font_screen_scale=0.6, anchor="bottom-center", visible=False)
        self.ghost_links = sc.add_line_segments("/barge/placement/ghost_links", np.zeros((1, 2, 3), np.float32),
                                                (200, 200, 255), thickness=1.5, thickness_units="screen",
                                                visible=False)
        self.rg_paths = sc.add_line_segments("/barge/placement/rg_paths", np.zeros((1, 2, 3), np.float32),
                                             (255, 140, 0), thickness=3.0, thickness_units="screen", visible=False)
        self._ghosts: dict[int, dict] = {}
        self._rg_marks: dict[int, dict] = {}
        self._heat_key: tuple | None = None
        self._prop_key: int | None = None
        self._rg_key: tuple | None = None
        self.heat_data: dict | None = None    # the heat map drawn last (heat_of's dict)
        self.text = ""
        self.md = None
        with view.gui.add_folder("Placement", order=32):
            self.md = view.gui.add_markdown("")

    # ----------------------------------------------------------------------------------------------------
    def draw(self, state) -> None:
        self._draw_heat(state)
        self._draw_proposal(state.proposal)
        self._draw_regrasp(state.regrasp)
        self._text(state)

    def _draw_heat(self, state) -> None:
        v = self.view
        tugs = tuple(state.tugs)
        hull = state.hull
        if hull is None or not tugs:
            return
        key = (tuple(map(tuple, hull)), tuple((t.id, t.x, t.y, t.alpha_deg, t.u_max, bool(t.available))
                                              for t in tugs))
        if key == self._heat_key:
            return
        self._heat_key = key
        d = v.cache.get(("heat", *key), lambda: heat_of(hull, tugs))
        self.heat_data = d
        P = np.asarray(d["points"], dtype=float)
        if P.shape[0] < 2:
            return
        g = np.asarray(d["gain_n"] if d["shown"] == "gain" else d["soft_gain_n"], dtype=float)
        top = float(g.max())
        val = g / top if top > 0 else np.zeros_like(g)
        Q = P * 1.06                       # just outside the hull (its centroid is the origin)
        a = np.column_stack([Q, np.full(len(Q), self.z)])
        b = np.roll(a, -1, axis=0)
        seg = np.stack([a, b], axis=1).astype(np.float32)
        col = heat_colors(0.5 * (val + np.roll(val, -1)))
        self.heat.points = seg
        self.heat.colors = np.stack([col, col], axis=1)
        self.heat.visible = True
        bp = d["best_point"]
        self.best.position = (float(bp[0]) * 1.06, float(bp[1]) * 1.06, self.z)
        gain = max(d["gain_n"]) if d["shown"] == "gain" else 0.0
        self.best_label.text = (f"+1 tug: +{gain:.1f} N" if d["shown"] == "gain" else "+1 tug: best here")
        self.best.visible = self.best_label.visible = True
        v.updates += 5

    def _ghost(self, tid: int) -> dict:
        g = self._ghosts.get(tid)
        if g is None:
            sc = self.view.scene
            L, W, H = self.boat
            node = sc.add_frame(f"/barge/placement/ghost{tid}", show_axes=False, origin_radius=0.0,
                                position=(0.0, 0.0, self.tug_z))
            box = sc.add_box(f"/barge/placement/ghost{tid}/boat", color=(200, 200, 255), dimensions=(L, W, H),
                             opacity=GHOST_OPACITY, position=(-L / 2 - 0.005, 0.0, 0.0), cast_shadow=False,
                             receive_shadow=False)
            label = sc.add_label(f"/barge/placement/ghost{tid}/label", f"G{tid}", position=(-L / 2, 0.0, H),
                                 font_screen_scale=0.6, anchor="bottom-center")
            g = self._ghosts[tid] = {"node": node, "box": box, "label": label}
            self.view.updates += 3
        return g

    def _draw_proposal(self, p) -> None:
        key = None if p is None else p.get("id")
        if key == self._prop_key:
            return
        self._prop_key = key
        keep = set()
        links = []
        if p is not None:
            for t in p["tugs"]:
                g = self._ghost(int(t["id"]))
                g["node"].position = (float(t["x"]), float(t["y"]), self.tug_z)
                g["node"].wxyz = _yaw_wxyz(math.radians(float(t["alpha_deg"])))
                g["node"].visible = True
                keep.add(int(t["id"]))
                links.append([[t["from_x"], t["from_y"], self.z], [t["x"], t["y"], self.z]])
        for tid, g in self._ghosts.items():
            if tid not in keep:
                g["node"].visible = False
        if links:
            self.ghost_links.points = np.array(links, np.float32)
        self.ghost_links.visible = bool(links)
        self.view.updates += 1 + len(self._ghosts)

    def _rg_mark(self, tid: int) -> dict:
        m = self._rg_marks.get(tid)
        if m is None:
            sc = self.view.scene
            st = sc.add_icosphere(f"/barge/placement/rg_station{tid}", radius=0.03, color=(255, 140, 0),
                                  wireframe=True, position=(0.0, 0.0, self.z), cast_shadow=False)
            at = sc.add_icosphere(f"/barge/placement/rg_at{tid}", radius=0.02, color=(255, 220, 0),
                                  position=(0.0, 0.0, self.z), cast_shadow=False)
            label = sc.add_label(f"/barge/placement/rg_at{tid}/label", "", position=(0.0, 0.0, 0.06),
                                 font_screen_scale=0.6, anchor="bottom-center")
            m = self._rg_marks[tid] = {"station": st, "at": at, "label": label}
            self.view.updates += 3
        return m

    def _draw_regrasp(self, rg) -> None:
        live = rg is not None and rg.get("state") in ("proposed", "moving", "halted")
        key = None if not live else (rg["id"], rg["state"], tuple((g["id"], round(g["at_x"], 4), round(g["at_y"], 4),
                                                                    g["arrived"]) for g in rg["tugs"]))
        if key == self._rg_key:
            return
        self._rg_key = key
        keep, paths = set(), []
        if live:
            hull = np.asarray(self.view._hull, dtype=float) if getattr(self.view, "_hull", None) is not None else None
            for g in rg["tugs"]:
                if not g["moving"]:
                    continue
                tid = int(g["id"])
                m = self._rg_mark(tid)
                keep.add(tid)
                m["station"].position = (float(g["x"]), float(g["y"]), self.z)
                m["at"].position = (float(g["at_x"]), float(g["at_y"]), self.z + 0.002)
                m["label"].text = (f"T{tid} on station" if g["arrived"] else
                                   f"T{tid} {100 * g['progress']:.0f} %" if rg["state"] == "moving" else f"T{tid} to move")
                for h in m.values():
                    h.visible = True
                if hull is not None:
                    pts = perimeter_path(hull, g["s0_m"], g["d_m"])
                    z = np.full((len(pts), 1), self.z + 0.001)
                    p3 = np.hstack([pts, z])
                    paths.extend(np.stack([p3[:-1], p3[1:]], axis=1).tolist())
        for tid, m in self._rg_marks.items():
            if tid not in keep:
                for h in m.values():
                    h.visible = False
        if paths:
            self.rg_paths.points = np.array(paths, np.float32)
        self.rg_paths.visible = bool(paths)
        self.view.updates += 1 + 3 * len(keep)

    def _text(self, state) -> None:
        lines = []
        d = self.heat_data
        if d is not None and d.get("points"):
            what = "capability" if d["tolerate"] == 0 else "capability after the worst single loss"
            if d["shown"] == "gain":
                lines.append(f"**Heat map** (outside the hull): one more tug adds up to **{max(d['gain_n']):.1f} N** "
                             f"to the {what} ({d['base_n']:.1f} N now); red marks the best station.")
            else:
                lines.append(f"**Heat map**: one more tug alone adds nothing to the {what} ({d['base_n']:.1f} N: "
                             f"its weakest directions are opposite pairs); coloured by how much it lifts the weak "
                             f"directions together.")
        p = state.proposal
        if p is not None:
            b, a = p["before"], p["after"]
            lines.append(f"**Suggested layout {p['id']}** (ghosts G): {'capability' if p['tolerate'] == 0 else 'after the worst loss'} "
                         f"{b['objective_n']:.1f} N -> **{a['objective_n']:.1f} N** (intact {b['capability_n']:.1f} -> "
                         f"{a['capability_n']:.1f} N); applied {p['applies']} by the station in command.")
        rg = state.regrasp
        if rg is not None and rg.get("state") in ("proposed", "moving", "halted"):
            mv = [g for g in rg["tugs"] if g["moving"]]
            prog = ", ".join(f"T{g['id']} {100 * g['progress']:.0f} %" for g in mv)
            lines.append(f"**Re-grasp {rg['id']} {rg['state']}** ({rg['why']}): capability "
                         f"{rg['capability_before_n']:.1f} -> {rg['capability_after_n']:.1f} N; {prog}")
        text = "  \n".join(lines)
        if text != self.text and self.md is not None:
            self.text = text
            self.md.content = text
            self.view.updates += 1


def build_placement_controls(cv) -> None:
    """The Placement buttons of an authorized ClientView: suggest, apply the suggestion on show, accept a
    proposed re-grasp. Results come back as the view's notifications; the loop checks the authority."""

    gui = cv.client.gui
    with gui.add_folder("Placement", order=32):
        cv.suggest_btn = gui.add_button("Suggest placement", hint="Design a layout for the tugs in the allocation "
                                                                  "(ghosts; nothing moves until applied)")
        cv.apply_btn = gui.add_button("Apply suggestion", color="green")
        cv.regrasp_btn = gui.add_button("Accept re-grasp", color="orange")

    def suggest() -> Future:
        """The Suggest button: the command, then, once the loop has taken it, the design job (seconds, off the
        loop), whose failure ("no suggestion: ...") is told like a refusal; success shows as the ghosts."""
        fut = cv._submit(cv._cmd(SuggestPlacement), "placement", None, "Suggest placement")

        def taken(f: Future) -> None:
            if not f.cancelled() and f.exception() is None and isinstance(f.result(), Future):
                cv._tell_result(f.result(), "placement", None, "Suggest placement")
        fut.add_done_callback(taken)
        return fut
    cv.suggest_placement = suggest

    async def on_suggest(ev):
        suggest()

    async def on_apply(ev):
        p = cv.loop.snapshot.proposal
        if p is None:
            cv.notify("Apply suggestion", "no suggestion on show: press Suggest placement first")
            return
        cv._submit(cv._cmd(ApplyPlacement, proposal=int(p["id"])), "placement", None, f"Apply suggestion {p['id']}")

    async def on_regrasp(ev):
        rg = cv.loop.snapshot.regrasp
        if rg is None or rg.get("state") != "proposed":
            cv.notify("Accept re-grasp", "no re-grasp is proposed")
            return
        cv._submit(cv._cmd(AcceptRegrasp, plan=int(rg["id"])), "placement", None, f"Accept re-grasp {rg['id']}")

    cv.suggest_btn.on_click(on_suggest)
    cv.apply_btn.on_click(on_apply)
    cv.regrasp_btn.on_click(on_regrasp)
