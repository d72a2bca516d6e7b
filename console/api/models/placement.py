"""Capability, placement and re-grasp: GET /api/capability(/current), /api/placement, /api/regrasp and their
POSTs."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from .base import ApiModel
from .state import Tug

__all__ = ["Applied", "Capability", "CurrentCapability", "PlacementView", "Proposal", "Regrasp", "RegraspAccepted"]


class Capability(ApiModel):
    """GET /api/capability: capability curves (force per heading, moments) intact and after each single loss."""
    intact: dict[str, Any]
    losses: dict[str, Any] = Field(description="by layout position (kept for old clients)")
    losses_by_id: dict[str, Any] = Field(default_factory=dict, description="by the tugs' ids")
    worst: int | None = None
    worst_tug_id: int | None = None
    redundant: bool
    tug_ids: list[int] = Field(default_factory=list)
    tug_names: list[str] = Field(default_factory=list)


class CurrentCapability(ApiModel):
    """GET /api/capability/current: the limiting current per compass direction (engine.capability)."""
    heading_deg: float
    direction_deg: list[float]
    limit_mps: list[float | None] = Field(description="intact (null: unlimited, zero drag)")
    limit_worst_loss_mps: list[float | None] = Field(description="after the worst single loss")
    worst_tug_id: list[int] = Field(description="the worst loss' tug id per direction (0: none)")
    closure: bool
    present: dict[str, Any] | None = Field(None, description="the present estimated environment")


class Proposal(ApiModel):
    """A suggested layout (POST /api/placement/suggest; GET /api/placement's `proposal`)."""
    id: int
    t: float
    source: str
    tolerate: int
    objective: str
    design_load: list[float] | None = None
    tugs: list[dict[str, Any]] = Field(description="per tug: id, name, x, y, alpha_deg, from_x, from_y, moved_m")
    before: dict[str, Any]
    after: dict[str, Any]
    length_m: float
    applies: str


class PlacementView(ApiModel):
    """GET /api/placement."""
    proposal: Proposal | None
    heat: dict[str, Any] = Field(description="the heat map along the hull: s_m, points, gain_n, ...")


class Applied(ApiModel):
    """POST /api/placement/apply: simulated tugs take the layout at once (`tugs`), live ones move (`regrasp`)."""
    applied: int
    after: dict[str, Any]
    tugs: list[Tug] | None = None
    regrasp: dict[str, Any] | None = None


class Regrasp(ApiModel):
    """GET /api/regrasp: the re-grasp proposed, moving, or the last one done ({state: none}: never one)."""
    state: str = Field(description="none, proposed, moving, halted, done")
    id: int | None = None
    tugs: list[dict[str, Any]] = Field(default_factory=list)


class RegraspAccepted(ApiModel):
    """POST /api/regrasp/accept."""
    id: int
    state: str
    changed: bool
