"""Goals, routes and the e-stop: POST /api/goal, /api/hold, /api/estop, /api/arm; GET /api/plan, /api/route;
POST /api/route/plan."""

from __future__ import annotations

from typing import Any

from pydantic import ConfigDict, Field

from .base import ApiModel

__all__ = ["ArmResult", "EStopResult", "HoldResult", "Plan", "PlanPath", "PoseOut", "RouteInfo", "RouteProposal"]


class Plan(ApiModel):
    """POST /api/goal: the plan (a trapezoid), or for `regulate` goals {duration_s 0, regulate, goal, slowed}."""
    duration_s: float
    goal: list[float]
    slowed: bool = False
    regulate: bool = False
    velocity: list[float] | None = None
    acceleration: list[float] | None = None
    scale: float | None = None
    peak_utilization: float | None = None
    synchronized: bool | None = None
    max_speed_mps: float | None = None
    start: list[float] | None = None


class RouteInfo(ApiModel):
    """GET /api/route and the answers of POST /api/route (legs, eta_s) and its pause/resume/skip/abort."""
    name: str | None = None
    state: str | None = Field(None, description="running, holding, paused, done, aborted (None: no route yet)")
    leg: int | None = Field(None, description="the active leg, 1-based")
    legs: list[dict[str, Any]] = Field(default_factory=list, description="leg, from, to, length_m, duration_s, "
                                       "speed_mps, hold_s, slowed")
    distance_to_go_m: float | None = None
    eta_s: float | None = None


class HoldResult(ApiModel):
    goal: list[float]


class EStopResult(ApiModel):
    estop: bool


class ArmResult(ApiModel):
    tugs: list[dict[str, Any]] = Field(default_factory=list, description="each tug's COMMAND_ACK outcome")

    def text(self) -> str:
        """What the tugs answered, as one line for a person: "tug 1 ACCEPTED, tug 2 SKIPPED (link LOST)"."""
        parts = []
        for t in self.tugs:
            name, tid = t.get("name"), t.get("id")
            who = f"tug {tid}" + (f" ({name})" if name and name != f"tug-{tid}" else "")
            parts.append(f"{who} {t.get('result', '?')}" + (f" ({t['reason']})" if t.get("reason") else ""))
        return ", ".join(parts) or "no tug"


class PlanPath(ApiModel):
    """GET /api/plan: the active plan and its path sampled evenly in time (empty when holding or regulating)."""
    plan: dict[str, Any] | None = Field(None, description="the plan of /api/state (None: no plan)")
    regulate: bool = Field(False, description="regulating at the goal: no path")
    path: list[list[float]] = Field(default_factory=list, description="[[t s, x m, y m, psi rad], ...], world frame")


class PoseOut(ApiModel):
    x: float
    y: float
    psi_deg: float


class RouteProposal(ApiModel):
    """POST /api/route/plan: a route around the no-go zones, to POST to /api/route if wanted (nothing moved)."""
    model_config = ConfigDict(extra="allow", frozen=True, defer_build=True, populate_by_name=True)
    start: PoseOut = Field(alias="from", description="the present pose")
    waypoints: list[PoseOut]
    length_m: float
    zones: list[str] = Field(description="the no-go zones' names")
