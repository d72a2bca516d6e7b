"""Routes in the loop (issue 21): the track line's offsets published while tracking.

`track_state` is what the loop's snapshot carries of the present plan's straight track line (engine.trajectory
.track_offsets): the signed cross-track (left of travel positive) and the along-track distance, or None when no
track is being flown (holding, regulating, on station, e-stop)."""

from __future__ import annotations

import math

import numpy as np

from engine.route_plan import plan_route
from engine.trajectory import Unreachable, track_offsets
from engine.zones import area_violation

from .alarms import Condition
from .commands import Refused

__all__ = ["track_state", "area_alarm", "propose_route"]


def area_alarm(autopilot, pose, texts: list, conds: list) -> None:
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


def track_state(mode: str, plan: dict | None, pose) -> dict:
    """{"cross_track_m", "along_track_m"} for a snapshot: the pose against plan's start -> goal while the mode is
    "track" and the plan is a trapezoid with a start; None for both otherwise."""
    if mode != "track" or not plan or plan.get("regulate") or "start" not in plan or "goal" not in plan:
        return {"cross_track_m": None, "along_track_m": None}
    along, cross = track_offsets(plan["start"], plan["goal"], pose)
    return {"cross_track_m": float(cross), "along_track_m": float(along)}


def propose_route(loop, x: float, y: float, psi: float) -> dict:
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
