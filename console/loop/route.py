"""Routes in the loop (issue 21): the track line's offsets published while tracking, the area alarm, the
planner's proposal, and the route state machine (`Routes`, the loop's part `loop.routes`: load, pause, resume,
skip, abort, the tick).

`track_state` is what the loop's snapshot carries of the present plan's straight track line (engine.trajectory
.track_offsets): the signed cross-track (left of travel positive) and the along-track distance, or None when no
track is being flown (holding, regulating, on station, e-stop)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from engine import wrap_angle as _wrap
from engine.heading import pose_text
from engine.route_plan import plan_route
from engine.trajectory import Unreachable, track_offsets
from engine.zones import area_violation

from .alarms import Condition
from .commands import Command, Refused

if TYPE_CHECKING:
    from .control import ControlLoop

__all__ = [
    "LoadRoute",
    "RouteAbort",
        "RoutePause",
    "RouteResume",
    "RouteSkip",
    "Routes",
    "Waypoint",
    "area_alarm",
    "propose_route",
    "track_state",
]


def area_alarm(autopilot: Any, pose: Sequence[float], texts: list, conds: list) -> None:
    """Add the "area" alarm to this tick's alarm texts and conditions when the barge's centre is outside the
    operating area shrunk by the hull's reach (e.g. pushed out by current); nothing without an area."""
    chart = autopilot.chart
    if chart.area_geom is None:
        return
    out = area_violation(chart, autopilot.hull_reach, pose)
    if out > 0.0:
        text = (f"outside the operating area: the barge's centre is {out:.2f} m beyond the line "
                f"{autopilot.hull_reach:.2f} m (the hull's half-diagonal) inside its edge")
        texts.append(text)
        conds.append(Condition("area", "alarm", "position", text))


def track_state(mode: str, plan: dict | None, pose: Sequence[float]) -> dict:
    """{"cross_track_m", "along_track_m"} for a snapshot: the pose against plan's start -> goal while the mode is
    "track" and the plan is a trapezoid with a start; None for both otherwise."""
    if mode != "track" or not plan or plan.get("regulate") or "start" not in plan or "goal" not in plan:
        return {"cross_track_m": None, "along_track_m": None}
    along, cross = track_offsets(plan["start"], plan["goal"], pose)
    return {"cross_track_m": float(cross), "along_track_m": float(along)}


def propose_route(loop: Any, x: float, y: float, psi: float) -> dict:
    """POST /api/route/plan: a route from the loop's present pose to (x, y, psi rad) around the no-go zones
    (engine.route_plan: shortest path on the visibility graph of the zones inflated by the hull's reach plus
    their margins). Pure reads of immutable state (the last snapshot, the chart, the hull): safe from any thread.
    Raises Refused(422) when no way exists or the ends are not clear."""
    ap = loop.autopilot
    pose = loop.snapshot.pose
    hull = ap.hull if ap.hull is not None else np.asarray(loop.scenario.hull.vertices, dtype=float)
    try:
        r = plan_route(ap.chart, hull, pose, (x, y))
    except Unreachable as e:
        raise Refused(422, str(e)) from None
    wps = r.waypoints(float(pose[2]), psi)
    return {"from": {"x": float(pose[0]), "y": float(pose[1]), "psi_deg": math.degrees(pose[2])},
            "waypoints": [{"x": float(a), "y": float(b), "psi_deg": math.degrees(c)} for a, b, c in wps],
            "length_m": r.length_m, "zones": [z.name for z in ap.chart.nogo]}


# ---------------------------------------------------------------------------------------------------------
# The route state machine


@dataclass(frozen=True)
class Waypoint:
    x: float
    y: float
    psi: float                     # rad
    speed_mps: float | None = None  # the speed limit of the leg ending here (None: the scenario's)
    hold_s: float = 0.0            # hold here this long before the next leg


@dataclass(frozen=True)
class LoadRoute(Command):
    """POST /api/route: legs from the present pose through every waypoint, each checked whole first."""
    waypoints: tuple = ()          # Waypoint, ...
    name: str = ""


@dataclass(frozen=True)
class RoutePause(Command):
    pass


@dataclass(frozen=True)
class RouteResume(Command):
    pass


@dataclass(frozen=True)
class RouteSkip(Command):
    pass


@dataclass(frozen=True)
class RouteAbort(Command):
    pass


def _fmt(p: Any) -> str:
    return pose_text(*p)


def _leg(k: int, prev: Sequence[float], goal: Sequence[float], duration_s: float, *, speed_mps: float | None = None,
         hold_s: float = 0.0, slowed: bool = False) -> dict:
    """A route's leg k (1-based) from `prev` to `goal` (x, y, psi rad) as GET /api/route lists it."""
    return {"leg": k, "from": {"x": prev[0], "y": prev[1], "psi_deg": math.degrees(prev[2])},
            "to": {"x": goal[0], "y": goal[1], "psi_deg": math.degrees(goal[2])},
            "length_m": math.hypot(goal[0] - prev[0], goal[1] - prev[1]), "duration_s": float(duration_s),
            "speed_mps": speed_mps, "hold_s": hold_s, "slowed": bool(slowed)}


class _Route:
    """A route under way: its legs (planned at load from rest at each waypoint), the active leg and state."""

    def __init__(self, name: str, start: Sequence[float], wps: Sequence[Any], legs: list[dict]) -> None:
        self.name, self.start, self.wps, self.legs = name, tuple(start), tuple(wps), legs
        self.state = "running"
        self.i = 0                  # active leg, 0-based
        self.hold_until = 0.0
        self.plan: dict | None = None   # the loop's plan object while this route flies a leg
        self.single = False             # a plain goal (POST /api/goal): a one-leg route that tells no story of its own

    def leg_from(self, i: int) -> tuple[float, float, float]:
        w = self.start if i == 0 else self.wps[i - 1]
        return (w[0], w[1], w[2]) if isinstance(w, tuple) else (w.x, w.y, w.psi)


class Routes:
    """The loop's route part (`loop.routes`): commands `LoadRoute` (`load`), `RoutePause`, `RouteResume`,
    `RouteSkip`, `RouteAbort`, a planned goal as a one-leg route (`of_goal`), the per-tick `tick` (driven by the
    loop after its station check) and the public state `public()`. Every change is an event and a /route record."""

    def __init__(self, loop: ControlLoop) -> None:
        self._loop = loop
        self.route: _Route | None = None   # the present (or last) route; it outlives a sim reset

    # helpers --------------------------------------------------------------------------------------------
    def _guard(self) -> None:
        lp = self._loop
        if lp.estop:
            raise Refused(409, "the e-stop is latched: reset it first")
        if lp.supervision.safe:
            raise Refused(409, "safe state: the remaining tugs have no force closure")
        if lp.supervision.blind:
            raise Refused(409, "no fresh pose from the tracker: routes wait until it is back")
        rg = lp.placement.rg
        if rg is not None and rg.get("state") == "moving":
            raise Refused(409, f"re-grasp {rg.get('id')} under way: tugs are moving to new stations")

    def _changed(self, change: str, text: str | None, level: int = 2, route: _Route | None = None) -> None:
        """An event (unless `text` is None) and a /route record of the change (of `route`: the present one)."""
        lp = self._loop
        if text is not None:
            lp.event("route", text, level)
        lp._record("route", lp.t, {"change": change, **(self.public(route) or {})})

    def of_goal(self, start: Sequence[float], goal: Sequence[float], plan: dict, source: str) -> None:
        """A goal just planned (SetGoal) is a one-leg route named "goal": GET /api/route follows it, and it can be
        paused, resumed and aborted like any route. A route under way is aborted by it (said so)."""
        old = self.route
        if old is not None and old.state in ("running", "holding", "paused"):
            old.state, old.plan = "aborted", None
            if not old.single:
                self._changed("aborted", f"route {old.name!r} aborted on leg {old.i + 1}: a goal from "
                                               f"{source} replaced it", 3)
        start = tuple(float(a) for a in start)
        leg = _leg(1, start, goal, plan["duration_s"], slowed=bool(plan.get("slowed")))
        r = _Route("goal", start, (Waypoint(*goal),), [leg])
        r.plan, r.single = plan, True
        self.route = r
        self._changed("loaded", None)

    def _fly(self, r: _Route, pose: Sequence[float]) -> None:
        """Plan the active leg from `pose` (where the barge is) to its waypoint and fly it."""
        lp = self._loop
        w = r.wps[r.i]
        goal = (w.x, w.y, w.psi)
        plan = lp.autopilot.set_goal(lp.t, pose, goal, w.speed_mps).as_dict()
        lp.goal, lp.plan = goal, plan
        lp._plan_path = (plan, sample_path(lp.autopilot.trajectory))
        lp.mode, lp.watch.excursion = "track", None
        r.plan, r.state = plan, "running"

    def _hold(self) -> None:
        lp = self._loop
        p = lp._meas_pose
        lp.autopilot.regulate(lp.t, p)
        lp.goal, lp.plan = tuple(p), None
        lp.mode, lp.watch.excursion = "hold", None

    # commands -------------------------------------------------------------------------------------------
    def load(self, c: LoadRoute) -> Any:
        lp = self._loop
        self._guard()
        if not c.waypoints:
            raise Refused(422, "waypoints: a route needs at least one waypoint")
        start = tuple(float(a) for a in lp._meas_pose)
        legs, t_sum, prev = [], 0.0, start
        for k, w in enumerate(c.waypoints, 1):
            goal = (w.x, w.y, w.psi)
            try:
                p = lp.autopilot.plan(0.0, prev, goal, w.speed_mps)
            except Unreachable as e:
                why = f"leg {k} {_fmt(prev)} -> {_fmt(goal)}: {e}"
                lp.event("refusal", f"route {c.name or ''} refused: {why}".replace("  ", " "), 3)
                raise Refused(422, why) from None
            legs.append(_leg(k, prev, goal, p.duration, speed_mps=w.speed_mps, hold_s=w.hold_s, slowed=p.slowed))
            t_sum += p.duration + w.hold_s
            prev = (goal[0], goal[1], prev[2] + _wrap(goal[2] - prev[2]))
        old = self.route
        r = _Route(c.name or "route", start, c.waypoints, legs)
        self.route = r
        self._fly(r, start)
        if old is not None and old.state in ("running", "holding", "paused"):
            old.state = "aborted"
            if old.single:
                self._changed("aborted", None, route=old)
        self._changed("loaded", f"route {r.name!r} of {len(legs)} legs from {c.source}: "
                                      f"{sum(g['length_m'] for g in legs):.1f} m, eta {t_sum:.0f} s; leg 1 to "
                                      f"{_fmt((c.waypoints[0].x, c.waypoints[0].y, c.waypoints[0].psi))}")
        return {**(self.public() or {}), "eta_s": t_sum}

    def _active(self) -> _Route:
        r = self.route
        if r is None or r.state not in ("running", "holding", "paused"):
            raise Refused(409, "no route under way (POST /api/route first)")
        return r

    def pause(self, c: RoutePause) -> Any:
        lp = self._loop
        self._guard()
        r = self._active()
        if r.state == "paused":
            return self.public()
        r.state = "paused"
        r.plan = None
        self._hold()
        p = lp._meas_pose
        self._changed("paused", f"route {r.name!r} paused on leg {r.i + 1} at ({p[0]:.1f}, {p[1]:.1f}) m "
                                      f"by {c.source}: holding")
        return self.public()

    def resume(self, c: RouteResume) -> Any:
        lp = self._loop
        self._guard()
        r = self._active()
        if r.state != "paused":
            raise Refused(409, f"the route is {r.state}, not paused")
        try:
            self._fly(r, tuple(lp._meas_pose))
        except Unreachable as e:
            raise Refused(422, f"leg {r.i + 1} from here: {e}") from None
        self._changed("resumed", f"route {r.name!r} resumed by {c.source}: leg {r.i + 1} re-planned from "
                                       f"where the barge is")
        return self.public()

    def skip(self, c: RouteSkip) -> Any:
        lp = self._loop
        self._guard()
        r = self._active()
        if r.i + 1 >= len(r.wps):
            r.state, r.plan = "done", None
            self._hold()
            self._changed("skipped", f"route {r.name!r}: last leg skipped by {c.source}: done, holding")
            return self.public()
        r.i += 1
        try:
            self._fly(r, tuple(lp._meas_pose))
        except Unreachable as e:
            r.state, r.plan = "paused", None
            self._hold()
            self._changed("paused", f"route {r.name!r}: leg {r.i + 1} cannot be flown from here ({e}): "
                                          f"paused", 3)
            raise Refused(422, f"leg {r.i + 1} from here: {e}") from None
        self._changed("skipped", f"route {r.name!r}: skipped to leg {r.i + 1} by {c.source}")
        return self.public()

    def abort(self, c: RouteAbort) -> Any:
        r = self._active()
        r.state, r.plan = "aborted", None
        lp = self._loop
        if not lp.estop:
            self._hold()
        self._changed("aborted", f"route {r.name!r} aborted on leg {r.i + 1} by {c.source}: holding", 3)
        return self.public()

    # the tick -------------------------------------------------------------------------------------------
    def tick(self) -> None:
        """Advance the route: a replaced plan (a goal, a hold, an e-stop) ends it; on station at a waypoint it
        holds for hold_s, then flies the next leg; after the last it is done."""
        r = self.route
        if r is None or r.state not in ("running", "holding"):
            return
        lp = self._loop
        if lp.estop or lp.supervision.safe or (r.state == "running" and lp.plan is not r.plan):
            r.state, r.plan = "aborted", None
            why = "e-stop" if lp.estop else ("safe state" if lp.supervision.safe else "the goal was replaced")
            # (a plain goal's end is told by the e-stop, safe-state or hold events themselves)
            self._changed("aborted", None if r.single else f"route {r.name!r} aborted on leg {r.i + 1}: "
                                                                 f"{why}", 3)
            return
        if r.state == "running" and lp.mode == "on_station":
            w = r.wps[r.i]
            if w.hold_s > 0:
                r.state, r.hold_until = "holding", lp.t + w.hold_s
                self._changed("holding", f"route {r.name!r}: waypoint {r.i + 1} reached, holding "
                                               f"{w.hold_s:g} s")
                return
            self._next(r)
        elif r.state == "holding" and lp.t >= r.hold_until:
            self._next(r)

    def _next(self, r: _Route) -> None:
        lp = self._loop
        if r.i + 1 >= len(r.wps):
            r.state = "done"
            self._changed("done", None if r.single else f"route {r.name!r} done: {len(r.wps)} legs", 2)
            return
        r.i += 1
        try:
            self._fly(r, tuple(lp._meas_pose))
        except Unreachable as e:
            r.state, r.plan = "paused", None
            self._hold()
            self._changed("paused", f"route {r.name!r}: leg {r.i + 1} cannot be flown from here ({e}): "
                                          f"paused", 3)
            return
        self._changed("leg", f"route {r.name!r}: leg {r.i + 1} of {len(r.wps)}")

    # public ---------------------------------------------------------------------------------------------
    def public(self, route: _Route | None = None) -> dict | None:
        """GET /api/route: name, state, leg (1-based), legs, distance_to_go_m, eta_s (None: no route yet), of the
        present route (or of `route`)."""
        r = self.route if route is None else route
        if r is None:
            return None
        lp = self._loop
        pose = lp._snapshot.pose if getattr(lp, "_snapshot", None) is not None else r.start
        if r.state in ("done", "aborted"):
            togo, eta = 0.0, 0.0
        else:
            w = r.wps[r.i]
            here = math.hypot(w.x - pose[0], w.y - pose[1])
            later = r.legs[r.i + 1:]
            togo = here + sum(g["length_m"] for g in later)
            left = 0.0
            if r.state == "running" and r.plan is not None:
                tr = lp.autopilot.trajectory
                left = max(0.0, tr.t0 + tr.duration - lp.t) if tr is not None else 0.0
                left += w.hold_s
            elif r.state == "holding":
                left = max(0.0, r.hold_until - lp.t)
            else:   # paused: the leg's planned time, pro rata
                g = r.legs[r.i]
                left = g["duration_s"] * (here / g["length_m"] if g["length_m"] > 0 else 1.0) + w.hold_s
            eta = left + sum(g["duration_s"] + g["hold_s"] for g in later)
        return {"name": r.name, "state": r.state, "leg": r.i + 1, "legs": r.legs, "distance_to_go_m": togo,
                "eta_s": eta}


PLAN_PATH_SAMPLES = 121


def sample_path(tr: Any, n: int = PLAN_PATH_SAMPLES) -> tuple:
    """A planned trajectory sampled evenly in time, ((t, x, y, psi), ...), for the dashboard's plot (the
    snapshot's `plan_path`); () without one."""
    if tr is None or tr.axes is None:
        return ()
    ts = tr.t0 + np.linspace(0.0, tr.duration, n)
    P, _, _ = tr.sample_array(ts)
    return tuple((float(t), float(p[0]), float(p[1]), float(p[2])) for t, p in zip(ts, P))
