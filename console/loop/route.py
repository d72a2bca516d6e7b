"""Routes in the loop (issue 21): the track line's offsets published while tracking.

`track_state` is what the loop's snapshot carries of the present plan's straight track line (engine.trajectory
.track_offsets): the signed cross-track (left of travel positive) and the along-track distance, or None when no
track is being flown (holding, regulating, on station, e-stop)."""

from __future__ import annotations

from engine.trajectory import track_offsets
from engine.zones import area_violation

from .alarms import Condition

__all__ = ["track_state", "area_alarm"]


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
