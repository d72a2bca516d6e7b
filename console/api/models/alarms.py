"""The alarm book and the charts' history: GET /api/alarms, POST /api/alarms/ack, POST /api/estimates/reset,
GET /api/history."""

from __future__ import annotations

from pydantic import Field

from .base import ApiModel
from .state import Alarm

__all__ = ["AckResult", "Alarms", "EstimatesResult", "History"]


class Alarms(ApiModel):
    active: list[Alarm] = Field(description="the active list, newest first (every state but cleared)")
    history: list[Alarm] = Field(description="every alarm (the newest 500), newest first, in its latest state")
    unacked: int = Field(description="alarms and warnings in the active list nobody acknowledged")
    version: int = Field(description="changes with every change of the alarm book")


class AckResult(ApiModel):
    acknowledged: list[int]
    already: list[int] = Field(description="ids that were acknowledged before")
    station: str = Field(description="the station recorded as acknowledging")


class EstimatesResult(ApiModel):
    drag_estimate: list[float] = Field(description="[Xu N s/m, Yv N s/m, Nr N m s] after the reset")


class History(ApiModel):
    """GET /api/history: samples of the last `seconds` (oldest first) at `rate_hz` of mission time."""
    seconds: float
    rate_hz: float
    t: list[float] = Field(description="mission time, s")
    wall_time: list[float]
    wrench_command: list[list[float]] = Field(description="[Fx N, Fy N, Mz N m] per sample")
    wrench_allocated: list[list[float]]
    drag_estimate: list[list[float]]
    tug_ids: list[list[int]] = Field(description="per sample, which tug each thrust column is")
    thrust: list[list[float]] = Field(description="thrust setpoints, N")
    thrust_feedback: list[list[float] | None] = Field(description="applied thrust, N (None: the plant cannot tell)")
    pose: list[list[float] | None] = Field(description="the barge's [x m, y m, psi rad] per sample (the position "
                                                       "plot's trail)")
