"""The loop's placement part (`Placement`, composed into ControlLoop as `loop.placement`; loop thread only unless
said otherwise).

Suggestions: `SuggestPlacement` designs a layout for the tugs in the allocation with engine.placement (on a
worker thread: a design takes up to a second or two and the loop must keep ticking), starting from where they
are; the result is a *proposal* (ghost tugs, the capability before and after) in every snapshot until it is
applied (`ApplyPlacement`, the station in command), replaced, or made stale by a layout change. A simulated
swarm takes the new layout at once; live tugs move to it along the hull as a re-grasp does.

Re-grasp (live): when a tug's link goes LOST and the tugs that remain have no force closure, or lost the
single-loss tolerance they had, the loop has engine.plan_regrasp design new stations for them (worker thread,
~70 ms) and *proposes* the plan: an event, an alarm, `snapshot.regrasp` (GET /api/regrasp). The station in
command accepts it (`AcceptRegrasp`, POST /api/regrasp/accept). Then every moving tug leaves the allocation
(it pushes nothing; the barge holds with what remains) and is sent its station (`plant.send_station`: MAVLink
SET_POSITION_TARGET_LOCAL_NED in the barge frame, repeated until the tug reports it is there); the loop follows
the tugs' reported positions (`TugStatus.station`) and, once every moving tug is within `ARRIVE_M` of its
station and has stopped (reported speed below `ARRIVE_V`), installs the new layout, puts the tugs back in the allocation and resumes the mission (the goal it had
before the loss, planned from where the barge is; else it holds).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable, Sequence
from concurrent.futures import Future
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from engine import Hull, Layout, RegraspPlan, Unreachable, force_closure, plan_regrasp
from engine.grasp import wrench_bound
from engine.placement import (
    Perimeter,
    default_length,
    demand_factor,
    heat_map,
    inradius,
    ordered_transit,
    place,
    transit_done,
    transit_target,
)
from engine.zones import check_transits, tug_reach

from .commands import LATCHED, AcceptRegrasp, ApplyPlacement, Install, Refused, SuggestPlacement
from .tugs import Tug

if TYPE_CHECKING:
    from .control import ControlLoop

ARRIVE_M = 0.02      # a moving tug is on station when it reports a position this close (m) to its station
ARRIVE_V = 0.01      # ... and a speed below this (m/s): it has stopped there
RESEND_S = 0.5       # a station not yet confirmed is sent again this often (s): lossy links lose some
TUG_SPEED = 0.5      # m/s along the hull, when the plant does not say (live fleets: console.tug_speed)


def _layout_key(tugs: Sequence[Tug], mask: np.ndarray) -> tuple:
    return tuple((t.id, round(t.point[0], 9), round(t.point[1], 9), round(t.alpha, 9), t.u_max, bool(m))
                 for t, m in zip(tugs, mask))


def _ids(tugs: Iterable[Tug]) -> str:
    return ", ".join(t.who for t in tugs)


def environment_demand(load_world: Any, peaks: Sequence[Any] = (), step_deg: float = 10.0) -> np.ndarray:
    """Design wrenches (k, 3) for the present environment: the estimated world-frame load (Fx, Fy, Mz; b_hat)
    as the body sees it at every heading (step_deg), each with the `peaks` (k0, 3) added (the swarm pushes
    against the load: -R(psi)^T b), and the peaks alone."""
    fx, fy, mz = (float(a) for a in load_world)
    f = math.hypot(fx, fy)
    P = np.asarray(peaks, dtype=float).reshape(-1, 3)
    if f == 0.0 and mz == 0.0:
        return P[np.linalg.norm(P, axis=1) > 0] if P.size else np.zeros((0, 3))
    b = np.deg2rad(np.arange(0.0, 360.0 - 1e-9, step_deg))
    env = -np.column_stack([f * np.cos(b), f * np.sin(b), np.full(b.size, mz)])
    out = [env, P] + ([(P[:, None, :] + env[None, :, :]).reshape(-1, 3)] if P.size else [])
    W = np.vstack([x for x in out if x.size])
    return W[np.linalg.norm(W, axis=1) > 0]


def suggest_layout(hull: Hull, layout: Layout, mask: np.ndarray, tolerate: int, seed: int = 0,
                   demand: np.ndarray | None = None) -> dict:
    """A layout designed for the tugs in `mask` (the others stay), starting from where they are: the new stations
    and the capability before and after (intact and after the worst loss of up to `tolerate` tugs). With
    `demand` (design wrenches, k x 3: e.g. environment_demand) the objective is the demand factor (how many
    times over the worst case the layout meets them), else the capability. Any thread."""

    idx = np.flatnonzero(mask)
    L = default_length(hull)
    u = layout.u_max[idx]
    per = Perimeter(hull)
    W = None if demand is None or not len(demand) else np.asarray(demand, dtype=float)
    pl = place(hull, u, tolerate=tolerate, seed=seed, initial=[(per.project(layout.points[idx]), layout.alpha[idx])],
               objective="capability" if W is None else "demand", demand=W)
    B0 = layout.B[:, idx]
    B1 = pl.layout.B
    before = {"capability_n": inradius(B0, u, L), "eq6": wrench_bound(B0, u)}
    after = {"capability_n": inradius(B1, u, L), "eq6": wrench_bound(B1, u)}
    if W is None:
        before["objective_n"], after["objective_n"] = inradius(B0, u, L, tolerate), pl.value
    else:   # the objective is a factor (x the design wrenches); objective_n stays the capability measure shown
        before["demand_factor"] = demand_factor(B0, u, W, L, tolerate)
        after["demand_factor"] = demand_factor(B1, u, W, L, tolerate)
        before["objective_n"], after["objective_n"] = inradius(B0, u, L, tolerate), inradius(B1, u, L, tolerate)
    return {"tolerate": tolerate, "objective": "capability" if W is None else "demand", "index": idx.tolist(),
            "points": pl.layout.points.tolist(), "alpha": pl.layout.alpha.tolist(), "before": before,
            "after": after, "length_m": L, "seed": seed}


class Placement:
    """The loop's placement part (`loop.placement`): suggestions and the live re-grasp; see the module docstring.
    The loop calls `reset()` with every new timeline, `tick(status)` once a tick after the live update, and
    publishes `public()`; supervision calls `regrasp_check` after a loss."""

    def __init__(self, loop: ControlLoop) -> None:
        self._loop = loop
        self.reset()

    def reset(self) -> None:
        self.proposal: dict | None = None           # the suggestion on show (public dict), or None
        self._proposal_key = None                   # the layout it was designed from
        self._proposal_n = 0
        self._suggesting = False
        self.rg: dict | None = None                 # the re-grasp proposed or under way, or None
        self._rg_n = 0
        self._rg_pending = False                    # a plan being computed
        self._last_rg: dict | None = None           # the last re-grasp done (shown until the next one)
        self._rg_plan: Any = None
        self._rg_sent: dict = {}
        self._resume: tuple | None = None           # (mode, goal) to resume after a re-grasp
        self.moving_ids: frozenset = frozenset()    # tugs in transit: out of the allocation
        self._per: tuple | None = None              # (hull, its Perimeter), made once per hull

    # Suggestions ------------------------------------------------------------------------------------------
    def suggest(self, c: SuggestPlacement) -> Any:
        lp = self._loop
        if self._suggesting:
            raise Refused(409, "a suggestion is being computed: wait for it")
        mask = lp._mask()
        n = int(mask.sum())
        k = (1 if n >= 6 else 0) if c.tolerate is None else int(c.tolerate)
        if k < 0 or k > 2:
            raise Refused(422, f"tolerate: must be 0, 1 or 2, got {k}")
        if n < 4 + 2 * k:
            raise Refused(409, f"{n} tug(s) in the allocation: a layout needs at least {4 + 2 * k} "
                               f"{'to tolerate losing ' + str(k) if k else 'for force closure'}")
        if c.objective not in ("capability", "demand"):
            raise Refused(422, f"objective: capability or demand, got {c.objective!r}")
        demand, design_load = None, None
        if c.objective == "demand":
            ctl = lp.autopilot.controller
            if not ctl.bias_on:
                raise Refused(409, "objective demand designs for the estimated environment, and the load estimate "
                                   "is off (controller.gamma_bias = 0): use objective capability")
            design_load = [float(v) for v in ctl.load_estimate]
            demand = environment_demand(design_load)
        layout, tugs, key = lp._layout(), list(lp._tugs), _layout_key(lp._tugs, mask)
        hull, seed = lp.scenario.hull, int(lp.scenario.sensor.seed)
        self._suggesting = True
        out: Future = Future()

        def work() -> Any:
            r: dict | Exception
            try:
                r = suggest_layout(hull, layout, mask, k, seed, demand=demand)
                r["design_load"] = design_load
            except Exception as e:
                r = e
            inner = lp.submit(Install(what="proposal", value=(r, tugs, key, c.source), station=c.station))
            inner.add_done_callback(lambda f: out.set_exception(f.exception()) if f.exception() is not None
                                    else out.set_result(f.result()))

        threading.Thread(target=work, name="placement-suggest", daemon=True).start()
        return out

    def _install_proposal(self, value: Any) -> dict:
        lp = self._loop
        r, tugs, key, source = value
        self._suggesting = False
        if isinstance(r, Exception):
            raise Refused(422, f"no suggestion: {r}")
        self._proposal_n += 1
        moved = []
        out_tugs = []
        for j, i in enumerate(r["index"]):
            t = tugs[i]
            x, y = r["points"][j]
            d = math.hypot(x - t.point[0], y - t.point[1])
            out_tugs.append({"id": t.id, "name": t.name, "x": x, "y": y, "alpha_deg": math.degrees(r["alpha"][j]),
                             "from_x": t.point[0], "from_y": t.point[1], "moved_m": d})
            if d > 1e-6:
                moved.append(t)
        b, a = r["before"], r["after"]
        self.proposal = {"id": self._proposal_n, "t": lp.t, "source": source, "tolerate": r["tolerate"],
                          "objective": r.get("objective", "capability"),
                          "design_load": r.get("design_load"),   # world Fx, Fy, Mz designed for (demand)
                          "tugs": out_tugs, "before": b, "after": a, "length_m": r["length_m"],
                          "applies": "at once (simulated tugs)" if lp.plant.kind == "sim" else
                          "by moving the tugs along the hull (a re-grasp)"}
        self._proposal_key = key
        what = "capability" if r["tolerate"] == 0 else f"capability after the worst loss of {r['tolerate']}"
        env = ""
        if "demand_factor" in a:   # designed for the estimated environment
            env = (f"; designed for the estimated environment: it holds {b['demand_factor']:.2f} -> "
                   f"{a['demand_factor']:.2f} x the present load at any heading")
        lp.event("placement", f"suggested layout {self._proposal_n} (from {source}): {what} "
                                f"{b['objective_n']:.1f} N -> {a['objective_n']:.1f} N (intact {b['capability_n']:.1f} "
                                f"-> {a['capability_n']:.1f} N){env}; moves tug(s) {_ids(moved) or 'none'}", 2)
        return self.proposal

    def apply(self, c: ApplyPlacement) -> Any:
        lp = self._loop

        p = self.proposal
        if p is None or p["id"] != c.proposal:
            raise Refused(409, f"no suggestion {c.proposal} on show" + (
                f" (the current one is {p['id']})" if p is not None else " (suggest one first)"))
        if self._proposal_key != _layout_key(lp._tugs, lp._mask()):
            self._drop_proposal("the layout changed since")
            raise Refused(409, f"suggestion {c.proposal} is stale: the layout changed since; suggest again")
        if lp.estop:
            raise Refused(409, LATCHED)
        if self.rg is not None:
            raise Refused(409, "a re-grasp is proposed or under way: accept it or let it finish first")
        if lp.plant.kind != "sim":
            return self._regrasp_from_proposal(p, c)
        tugs = list(lp._tugs)
        for g in p["tugs"]:
            i = lp.tugset.index(g["id"])
            tugs[i] = replace(tugs[i], point=(g["x"], g["y"]), alpha=math.radians(g["alpha_deg"]))
        self.proposal = None
        res = lp.tugset.commit(tugs, lp._link.copy(), False, f"suggested layout {p['id']} applied ({c.source})")
        return {"applied": p["id"], "tugs": [t.as_dict() for t in res], "after": p["after"]}

    def _drop_proposal(self, why: str) -> None:
        lp = self._loop
        if self.proposal is not None:
            lp.event("placement", f"suggested layout {self.proposal['id']} withdrawn: {why}", 2)
        self.proposal = None

    def install(self, c: Install) -> Any:
        if c.what == "proposal":
            return self._install_proposal(c.value)
        if c.what == "regrasp":
            return self._install_regrasp(c.value)
        raise Refused(400, f"unknown install {c.what!r}")

    # Re-grasp (live) ---------------------------------------------------------------------------------------
    def _tug_speed(self) -> float:
        lp = self._loop
        return float(lp.plant.tug_speed or TUG_SPEED)

    def regrasp_check(self, lost: list[Tug], had_tolerance: bool, before: Any = None) -> None:
        """After tugs `lost` (the loop's Tug entries) went LOST this tick: propose a re-grasp if the remaining swarm
        lost closure, or the single-loss tolerance it had while enough tugs remain to have it again."""
        lp = self._loop
        if self.rg is not None or self._rg_pending or not lp.plant.can_move_tugs:
            return
        mask = lp._mask()
        B = lp._layout().B
        closure = bool(mask.sum() >= 3 and force_closure(B[:, mask]))
        tolerant = closure and _tolerant(B, mask)
        # Lost tolerance only counts when the survivors could tolerate a loss again (6 or more tugs in the plane).
        if closure and (tolerant or not had_tolerance or int(mask.sum()) < 6):
            return
        why = "no force closure" if not closure else "no longer tolerates a single loss"
        self._rg_pending = True
        layout, tugs, hull = lp._layout(), list(lp._tugs), lp.scenario.hull
        speed, seed = self._tug_speed(), int(lp.scenario.sensor.seed)
        t0 = lp.t

        def work() -> Any:
            r: RegraspPlan | Exception
            try:
                r = plan_regrasp(hull, layout, mask, t0=t0, speed=speed, seed=seed)
            except Exception as e:
                r = e
            lp.submit(Install(what="regrasp", value=(r, tugs, _layout_key(tugs, mask), why, lost, before)))

        threading.Thread(target=work, name="regrasp-plan", daemon=True).start()

    def _install_regrasp(self, value: Any) -> dict | None:
        lp = self._loop
        r, tugs, key, why, lost, before = value
        self._rg_pending = False
        if isinstance(r, Exception):
            lp.event("regrasp", f"no re-grasp after losing tug(s) {_ids(lost)}: {r}", 4)
            return None
        if key != _layout_key(lp._tugs, lp._mask()):
            lp.event("regrasp", "re-grasp plan dropped: the tugs changed while it was computed", 3)
            return None
        # Moving: a transit along the hull, or a contact off the hull's outline that the plan puts on it (d = 0).
        moving = [j for j in range(r.tugs.size) if abs(r.d[j]) > 1e-9 or math.hypot(
            r.points[j][0] - tugs[r.tugs[j]].point[0], r.points[j][1] - tugs[r.tugs[j]].point[1]) > 1e-6]
        # Tugs that stay keep their contact as it is.
        pts = [tuple(map(float, r.points[j])) if j in moving else tugs[i].point for j, i in enumerate(r.tugs)]
        als = [float(r.alpha[j]) if j in moving else tugs[i].alpha for j, i in enumerate(r.tugs)]
        B = Layout(np.array(pts), np.array(als), np.array([tugs[i].u_max for i in r.tugs])).B
        cap_after = inradius(B, [tugs[i].u_max for i in r.tugs], default_length(lp.scenario.hull))
        self._rg_n += 1
        self.rg = {"id": self._rg_n, "state": "proposed", "t": lp.t, "why": why,
                    "lost": [t.id for t in lost], "speed_m_s": r.speed, "transit_m": r.transit_m,
                    "duration_s": r.duration, "capability_before_n": r.capability_before,
                    "capability_after_n": cap_after,
                    "tugs": [{"id": tugs[i].id, "name": tugs[i].name, "from_x": tugs[i].point[0],
                              "from_y": tugs[i].point[1], "x": pts[j][0], "y": pts[j][1],
                              "alpha_deg": math.degrees(als[j]), "s0_m": float(r.s0[j]),
                              "d_m": float(r.d[j]), "moving": j in moving, "arrived": j not in moving,
                              "progress": 0.0 if j in moving else 1.0, "at_x": tugs[i].point[0],
                              "at_y": tugs[i].point[1]}
                             for j, i in enumerate(r.tugs)],
                    "perimeter_m": r.perimeter, "resume": before}
        self._rg_plan = r
        mv = [tugs[r.tugs[j]] for j in moving]
        lp._alarm["regrasp"] = (f"re-grasp proposed after losing tug(s) {_ids(lost)} ({why}): tug(s) {_ids(mv)} "
                                  f"to move; accept it (POST /api/regrasp/accept)")
        lp.event("regrasp", f"re-grasp {self._rg_n} proposed ({why} after losing tug(s) {_ids(lost)}): tug(s) "
                              f"{_ids(mv)} move {r.transit_m:.2f} m in all along the hull (longest {r.duration:.1f} s "
                              f"at {r.speed:g} m/s); capability {r.capability_before:.1f} N -> "
                              f"{cap_after:.1f} N. The station in command accepts it.", 4)
        return self.rg

    def _regrasp_from_proposal(self, p: dict, c: ApplyPlacement) -> Any:
        """Live tugs move to a suggestion as a re-grasp does (accepted by this very command): the suggested
        stations are matched to the tugs keeping their order around the hull (least transit, no tug passes
        another), the movers sent their stations, the barge holds with the rest."""
        lp = self._loop
        if not lp.plant.can_move_tugs:
            raise Refused(409, f"the {lp.plant.kind} plant cannot move its tugs (no station messages)")

        per = self._perimeter()
        idx = [lp.tugset.index(g["id"]) for g in p["tugs"]]
        tugs = [lp._tugs[i] for i in idx]
        u = np.array([t.u_max for t in tugs])
        s0 = per.project(np.array([t.point for t in tugs]))
        gp = np.array([[g["x"], g["y"]] for g in p["tugs"]])
        s1 = per.project(gp)
        m = ordered_transit(per, s0, s1, u, u)
        if m is None:
            raise Refused(409, "no order-preserving way to move the tugs to this suggestion (thrust limits differ)")
        tgt, d = m
        self._rg_n += 1
        rows = []
        for j, t in enumerate(tugs):
            g = p["tugs"][int(tgt[j])]
            mv = bool(abs(d[j]) > 1e-9 or math.hypot(g["x"] - t.point[0], g["y"] - t.point[1]) > 1e-6)
            rows.append({"id": t.id, "name": t.name, "from_x": t.point[0], "from_y": t.point[1], "x": g["x"],
                         "y": g["y"], "alpha_deg": g["alpha_deg"], "s0_m": float(s0[j]), "d_m": float(d[j]),
                         "moving": mv, "arrived": not mv, "progress": 0.0 if mv else 1.0, "at_x": t.point[0],
                         "at_y": t.point[1]})
        self.rg = {"id": self._rg_n, "state": "proposed", "t": lp.t, "why": f"suggested layout {p['id']}",
                    "lost": [], "speed_m_s": self._tug_speed(), "transit_m": float(np.abs(d).sum()),
                    "duration_s": float(np.abs(d).max(initial=0.0) / self._tug_speed()),
                    "capability_before_n": p["before"]["capability_n"],
                    "capability_after_n": p["after"]["capability_n"], "tugs": rows, "perimeter_m": per.length,
                    "resume": (lp.mode, lp.goal)}
        self.proposal = None
        res = self.accept_regrasp(AcceptRegrasp(plan=self._rg_n, station=c.station, source=c.source))
        return {"applied": p["id"], "regrasp": res, "after": p["after"]}

    def accept_regrasp(self, c: AcceptRegrasp) -> Any:
        lp = self._loop

        rg = self.rg
        if rg is None or rg["id"] != c.plan:
            raise Refused(409, f"no re-grasp plan {c.plan} proposed" + (
                f" (the current one is {rg['id']}, {rg['state']})" if rg is not None else ""))
        if rg["state"] != "proposed":
            return {"id": rg["id"], "state": rg["state"], "changed": False}
        if lp.estop:
            raise Refused(409, LATCHED)
        self._check_transits(rg)
        rg["state"] = "moving"
        rg["accepted_t"] = lp.t
        rg["accepted_by"] = c.source
        self._rg_sent = {}
        lp._alarm.pop("regrasp", None)
        if self._resume is None:   # the mission before the loss (a safe state replaced it by a hold)
            mode, goal = rg.get("resume") or (lp.mode, lp.goal)
            self._resume = (mode, goal) if mode in ("track", "regulate") else None
        p = lp._meas_pose
        lp.autopilot.regulate(lp.t, p)          # hold where the barge is with what remains
        lp.goal, lp.plan = tuple(p), None
        if not lp.estop:
            lp.mode = "safe" if lp.supervision.safe else "hold"
        self._regrasp_mask()
        mv = [g for g in rg["tugs"] if g["moving"]]
        self._send_stations(force=True)
        lp.event("regrasp", f"re-grasp {rg['id']} accepted by {c.source}: tug(s) "
                              f"{', '.join(str(g['id']) for g in mv)} sent to their stations (pushing nothing on "
                              f"the way); holding with the others", 3)
        return {"id": rg["id"], "state": "moving", "changed": True}

    def _regrasp_mask(self) -> None:
        """The allocation without the tugs in transit."""
        lp = self._loop
        rg = self.rg
        moving = {g["id"] for g in rg["tugs"] if g["moving"] and not g["arrived"]} \
            if rg is not None and rg["state"] in ("moving", "halted") else set()
        self.moving_ids = frozenset(moving)
        m = lp._mask()
        for i, t in enumerate(lp._tugs):
            if t.id in moving:
                m[i] = False
        lp.autopilot.set_mask(m)

    def _send_stations(self, force: bool = False) -> None:
        lp = self._loop
        rg = self.rg
        assert rg is not None
        now = lp.t
        for g in rg["tugs"]:
            if not g["moving"] or g["arrived"]:
                continue
            last = self._rg_sent.get(g["id"], -math.inf)
            if force or now - last >= RESEND_S:
                self._rg_sent[g["id"]] = now
                x, y = self.transit_point(g, rg["perimeter_m"])
                try:
                    lp.plant.send_station(lp.tugset.index(g["id"]), x, y, math.radians(g["alpha_deg"]))
                except Exception as e:
                    lp._internal_fault("sending a re-grasp station", e)

    def _check_transits(self, rg: dict) -> None:
        """Refuse (409) a re-grasp whose transits along the hull would take a tug within a no-go zone's margin
        (engine.zones.check_transits: the barge where it holds now, each mover's arc swept by a tug's reach)."""
        lp = self._loop
        chart = lp.autopilot.chart
        if not chart.nogo:
            return
        per = self._perimeter()
        arcs = []
        for g in rg["tugs"]:
            if not g["moving"] or abs(g["d_m"]) <= 1e-9:
                continue
            n = max(2, int(math.ceil(abs(g["d_m"]) / (0.01 * per.length))) + 1)
            s = g["s0_m"] + g["d_m"] * np.linspace(0.0, 1.0, n)
            arcs.append((g["id"], per.point(per.wrap(s))))
        try:
            check_transits(chart, lp._meas_pose, arcs, tug_reach(lp.scenario.hull.vertices),
                           f"re-grasp {rg['id']}")
        except Unreachable as e:
            raise Refused(409, str(e)) from None

    def _perimeter(self) -> Perimeter:
        """The hull's outline by arc length, as the plans measure it (made once)."""
        lp = self._loop
        hull = lp.scenario.hull
        if self._per is None or self._per[0] is not hull:
            self._per = (hull, Perimeter(Hull(hull.vertices, "hull", recenter=False)))
        return self._per[1]

    def transit_point(self, g: dict, perimeter_m: float) -> tuple[float, float]:
        """The point to send a moving tug: its station, or while the rest of a longer-way-round transit is over
        0.4 perimeter, a waypoint on the plan's way (engine.placement.transit_target): a tug takes the shorter
        way to any station, which could pass the others."""
        if abs(g["d_m"]) <= 0.4 * perimeter_m:
            return g["x"], g["y"]
        per = self._perimeter()
        s_now = float(per.project([[g["at_x"], g["at_y"]]])[0])
        s = transit_target(per, g["s0_m"], g["d_m"], s_now)
        off = float(np.mod(s - (g["s0_m"] + g["d_m"]), per.length))
        if min(off, per.length - off) < 1e-9:   # the station itself
            return g["x"], g["y"]
        p = per.point(np.array([s]))[0]
        return float(p[0]), float(p[1])

    def tick(self, status: Any) -> None:
        """Once a tick (live plants, after the live update): follow the tugs in transit, finish the re-grasp."""
        lp = self._loop
        rg = self.rg
        if rg is not None and rg["state"] in ("moving", "halted"):
            self._estop_transits(rg)
        if rg is None or rg["state"] != "moving":
            if self.proposal is not None and self._proposal_key != _layout_key(lp._tugs, lp._mask()):
                self._drop_proposal("the layout changed")
            return
        done = True
        for g in rg["tugs"]:
            if not g["moving"] or g["arrived"]:
                continue
            i = lp.tugset.index(g["id"])
            st = status[i].station if status is not None else None
            if st is not None:
                g["at_x"], g["at_y"] = float(st[0]), float(st[1])
                left = math.hypot(g["x"] - g["at_x"], g["y"] - g["at_y"])
                there = left <= ARRIVE_M and (len(st) < 4 or math.hypot(st[2], st[3]) < ARRIVE_V)
                if there:
                    g["progress"] = 1.0
                elif abs(g["d_m"]) > 1e-9:   # the arc covered along the hull over the transit's arc
                    per = self._perimeter()
                    covered = transit_done(per, g["s0_m"], g["d_m"], float(per.project([[g["at_x"], g["at_y"]]])[0]))
                    g["progress"] = max(0.0, min(0.99, covered / abs(g["d_m"])))
                else:                        # put on the outline where it is (d = 0): straight-line
                    g["progress"] = 0.0 if left > ARRIVE_M else 0.99
                if there:
                    g["arrived"] = True
                    g["arrived_t"] = lp.t
                    lp.event("regrasp", f"tug {lp._tugs[i].who} on station "
                                          f"({g['x']:.3f} m, {g['y']:.3f} m, {g['alpha_deg']:.0f} deg)", 2)
                    continue
            done = False
        if not done:
            self._send_stations()
            self._regrasp_mask()
            return
        self._finish_regrasp()

    def _estop_transits(self, rg: dict) -> None:
        """The e-stop always wins: tugs in transit are told to stop where they are (their last reported point as
        the station) and the re-grasp is halted; after the reset their real stations are sent again."""
        lp = self._loop
        if lp.estop and rg["state"] == "moving":
            rg["state"] = "halted"
            for g in rg["tugs"]:
                if g["moving"] and not g["arrived"]:
                    try:
                        lp.plant.send_station(lp.tugset.index(g["id"]), g["at_x"], g["at_y"],
                                                math.radians(g["alpha_deg"]))
                    except Exception as e:
                        lp._internal_fault("halting a re-grasp transit", e)
            self._resume = None   # after an e-stop the console holds (as its reset does), never the old path
            lp._alarm["regrasp"] = f"re-grasp {rg['id']} halted by the e-stop: tugs stopped where they are"
            lp.event("regrasp", lp._alarm["regrasp"], 4)
        elif not lp.estop and rg["state"] == "halted":
            rg["state"] = "moving"
            lp._alarm.pop("regrasp", None)
            self._send_stations(force=True)
            lp.event("regrasp", f"re-grasp {rg['id']} resumed after the e-stop reset: stations sent again", 3)

    def _finish_regrasp(self) -> None:
        lp = self._loop
        rg = self.rg
        assert rg is not None
        tugs = list(lp._tugs)
        for g in rg["tugs"]:
            i = lp.tugset.index(g["id"])
            tugs[i] = replace(tugs[i], point=(g["x"], g["y"]), alpha=math.radians(g["alpha_deg"]))
        rg["state"] = "done"
        rg["done_t"] = lp.t
        self.rg = None
        self._last_rg = rg
        self.moving_ids = frozenset()
        lp._tugs = tugs
        layout = lp._layout()
        lp.autopilot.set_layout(layout, force=True)
        lp.autopilot.set_mask(lp._mask())
        lp.plant.set_layout(layout)
        lp._record_scene()
        msg = f"re-grasp {rg['id']} complete after {lp.t - rg['accepted_t']:.1f} s: capability " \
              f"{rg['capability_after_n']:.1f} N"
        if lp.supervision.safe and lp.autopilot.closure:
            lp.supervision.safe = False
        mode, goal = self._resume or ("hold", None)
        self._resume = None
        p = lp._meas_pose
        try:
            if goal is not None and mode == "track":
                lp.plan = lp.autopilot.set_goal(lp.t, p, goal).as_dict()
                lp.goal, lp.mode = tuple(goal), "track"
                msg += f"; mission resumed, {lp.plan['duration_s']:.1f} s to the goal"
            elif goal is not None and mode == "regulate":
                lp.autopilot.regulate(lp.t, goal, start=p)
                lp.goal, lp.plan, lp.mode = tuple(goal), None, "regulate"
                msg += "; regulating at the goal again"
            else:
                lp.autopilot.regulate(lp.t, p)
                lp.goal, lp.plan, lp.mode = tuple(p), None, "hold"
                msg += "; holding"
        except Unreachable as e:
            lp.autopilot.regulate(lp.t, p)
            lp.goal, lp.plan, lp.mode = tuple(p), None, "hold"
            msg += f"; the goal is refused ({e}): holding"
        if lp.estop:
            lp.mode = "estop"
        lp.event("regrasp", msg, 2)

    def public(self) -> tuple[dict | None, dict | None]:
        rg = self.rg if self.rg is not None else self._last_rg
        return self.proposal, (None if rg is None else {k: (v if k != "tugs" else [dict(g) for g in v])
                                                         for k, v in rg.items()})


def _tolerant(B: np.ndarray, mask: np.ndarray) -> bool:
    """Force closure after any single loss among the tugs in mask."""
    idx = np.flatnonzero(mask)
    return bool(idx.size >= 4 and all(force_closure(B[:, np.delete(idx, j)]) for j in range(idx.size)))


def heat_tolerate(n_available: int, closure: bool = True) -> int:
    """The loss tolerance the heat map measures against: 1 once one more tug makes a swarm that could tolerate a
    loss (6 or more tugs, engine.placement.min_tugs(1)) and the tugs have force closure now; else 0 (plain
    capability: where one more tug restores, or adds, the most)."""
    return 1 if closure and n_available + 1 >= 6 else 0


def heat_of(hull_vertices: Any, tugs: Sequence[Any]) -> dict:
    """The heat map (engine.placement.heat_map) of Snapshot-like tugs on a hull, as a JSON-ready dict: per station
    s_m, points, gain_n (exact), soft_gain_n, with `shown` ("gain" or "soft_gain": what to colour by, the exact
    gain unless it is flat) and `tolerate`. Any thread; a few ms."""

    hull = Hull(np.asarray(hull_vertices, dtype=float), "hull", recenter=False)
    pts = np.array([[t.x, t.y] for t in tugs], dtype=float).reshape(-1, 2)
    avail = np.array([bool(t.available) for t in tugs], dtype=bool)
    u = np.array([t.u_max for t in tugs], dtype=float)
    if not len(tugs):
        k = 0
        return {"tolerate": k, "s_m": [], "points": [], "gain_n": [], "soft_gain_n": [], "shown": "gain",
                "base_n": 0.0, "best": None}
    lay = Layout(pts, np.radians([t.alpha_deg for t in tugs]), u)
    k = heat_tolerate(int(avail.sum()), bool(avail.sum() >= 3 and force_closure(lay.B[:, avail])))
    hm = heat_map(hull, lay, avail, tolerate=k)
    d = hm.as_dict()
    d["shown"] = "gain" if float(hm.gain.max()) > 1e-3 * max(1.0, hm.u_add) else "soft_gain"
    d["best_point"] = hm.points[hm.best if d["shown"] == "gain" else int(np.argmax(hm.soft_gain))].tolist()
    return d
