"""The request bodies: strict (no "1.5" or true for a number, no unknown field), finite, bounded."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "AcceptRegraspIn",
    "AckIn",
    "ApplyIn",
    "EnvironmentIn",
    "GainsIn",
    "GoalIn",
    "PoseIn",
    "RouteIn",
    "RoutePlanIn",
    "TugIn",
    "TugPatch",
    "WaypointIn",
]

Finite = Annotated[float, Field(allow_inf_nan=False)]
# Angles in degrees: bounded so a huge number cannot become a meaningless heading (ten turns either way).
Degrees = Annotated[float, Field(allow_inf_nan=False, ge=-3600.0, le=3600.0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, defer_build=True)  # no "1.5" or true for a number: the schema is the contract


class GoalIn(_Strict):
    x: Finite = Field(description="m, world frame")
    y: Finite = Field(description="m, world frame")
    psi_deg: Degrees = Field(0.0, description="heading, degrees")
    regulate: bool = Field(False, description="regulate at the goal (Section VI) instead of planning a trapezoid")


class PoseIn(_Strict):
    x: Finite = Field(description="m, world frame")
    y: Finite = Field(description="m, world frame")
    psi_deg: Degrees = Field(0.0, description="heading, degrees")


class RoutePlanIn(_Strict):
    to: PoseIn = Field(description="where the route should end")


class WaypointIn(_Strict):
    x: Finite = Field(description="m, world frame")
    y: Finite = Field(description="m, world frame")
    psi_deg: Degrees = Field(0.0, description="heading at the waypoint, degrees")
    speed_mps: float | None = Field(None, gt=0.0, le=100.0, allow_inf_nan=False,
                                    description="speed limit along the leg ending here, m/s (default: the scenario's)")
    hold_s: float = Field(0.0, ge=0.0, le=86400.0, allow_inf_nan=False, description="hold here this long, s")


class RouteIn(_Strict):
    waypoints: list[WaypointIn] = Field(min_length=1, max_length=200, description="in order, from the present pose")
    name: str | None = Field(None, max_length=80)


class TugIn(_Strict):
    theta_deg: Degrees | None = Field(None, description="contact on the hull boundary at this angle from the centroid")
    x: Finite | None = Field(None, description="contact x, m, body frame (instead of theta_deg)")
    y: Finite | None = Field(None, description="contact y, m, body frame")
    alpha_deg: Degrees | None = Field(None, description="push direction, degrees (default: inward normal)")
    u_max: Annotated[float, Field(gt=0, le=1e7, allow_inf_nan=False)] = Field(..., description="N")
    force: bool = Field(False, description="accept a layout without force closure (the alarm stays up)")


class TugPatch(_Strict):
    theta_deg: Degrees | None = None
    x: Finite | None = None
    y: Finite | None = None
    alpha_deg: Degrees | None = None
    u_max: Annotated[float, Field(gt=0, le=1e7, allow_inf_nan=False)] | None = None
    enabled: bool | None = None
    force: bool = False


class EnvironmentIn(_Strict):
    """POST /api/sim/environment: the simulated plant's current and wind (world frame)."""
    current: Annotated[list[Annotated[float, Field(ge=-50, le=50, allow_inf_nan=False)]],
                       Field(min_length=2, max_length=2, description="[cx, cy] m/s, world frame, the way it sets")]
    wind: Annotated[list[Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]],
                    Field(min_length=3, max_length=3, description="[Fx N, Fy N, Mz N m], world frame")] = [0.0, 0.0, 0.0]


class GainsIn(_Strict):
    kp: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] | None = None
    kr: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] | None = None
    gamma: Annotated[list[Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]],
                     Field(min_length=3, max_length=3)] | None = None


class AckIn(_Strict):
    ids: Annotated[list[int], Field(min_length=1, max_length=1000)] | None = Field(
        None, description="the alarms to acknowledge (ids from GET /api/alarms)")
    all: bool = Field(False, description="acknowledge every alarm in the active list")


class ApplyIn(_Strict):
    proposal: Annotated[int, Field(ge=1)] = Field(..., description="the suggestion's id (GET /api/placement)")


class AcceptRegraspIn(_Strict):
    plan: Annotated[int, Field(ge=1)] = Field(..., description="the re-grasp plan's id (GET /api/regrasp)")
