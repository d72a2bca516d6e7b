"""The fleet and the simulated plant: DELETE /api/tugs/{id}, POST /api/tugs/{id}/accept, /api/fleet/accept,
/api/sim/reset, /api/sim/environment."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from .base import ApiModel

__all__ = ["EnvironmentSet", "FleetAccepted", "Removed", "ResetResult", "TugAccepted"]


class Removed(ApiModel):
    """DELETE /api/tugs/{id}."""
    removed: int = Field(description="the removed tug's id")


class TugAccepted(ApiModel):
    """POST /api/tugs/{id}/accept: the tug whose link came back rejoins the allocation."""
    id: int
    name: str
    accepted: bool
    changed: bool = Field(description="false: it was accepted already")
    armed: bool | None = None
    arm: dict[str, Any] | None = Field(None, description="its re-arming's answer (ArmResult's tug row), if re-armed")


class FleetAccepted(ApiModel):
    """POST /api/fleet/accept: after a console stall."""
    stall: str | None = Field(description="the stall alarm cleared (None: there was none)")
    accepted: list[int] = Field(description="ids of the tugs accepted back")
    still_lost: list[int] = Field(description="ids of the tugs still LOST")
    arm: list[dict[str, Any]] | None = Field(None, description="the re-arming's answers, if any tug was re-armed")


class ResetResult(ApiModel):
    """POST /api/sim/reset."""
    t: float = Field(description="sim time of the new timeline, s (0)")


class EnvironmentSet(ApiModel):
    """POST /api/sim/environment: what the simulated plant now has."""
    current: list[float] = Field(description="[cx, cy] m/s, world frame, the way it sets")
    wind: list[float] = Field(description="[Fx N, Fy N, Mz N m], world frame")
