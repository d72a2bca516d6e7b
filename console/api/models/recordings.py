"""Recordings and their replay: GET /api/recordings, DELETE /api/recordings/{name}, /api/replay."""

from __future__ import annotations

from pydantic import Field

from .base import ApiModel

__all__ = ["Deleted", "RecordingInfo", "ReplayStarted", "ReplayState"]


class RecordingInfo(ApiModel):
    name: str
    size_bytes: int
    start_s: float | None = None
    end_s: float | None = None
    duration_s: float | None = None
    scenario: str | None = None
    message_count: int
    damaged: bool
    modified: float = Field(description="POSIX time of the last write")
    recording_now: bool = False


class ReplayState(ApiModel):
    """GET /api/replay: what the caller's viewer clients show (DELETE /api/replay: they go back to live)."""
    replaying: str | None = Field(None, description="the recording replayed (None: live)")
    clients: list[int] = Field(default_factory=list, description="the caller's viewer clients replaying it")
    viewer: bool = Field(True, description="a 3D viewer is running")


class ReplayStarted(ApiModel):
    """POST /api/replay/{name}: the recording now replayed in the caller's viewer clients."""
    replaying: str
    start_s: float | None = None
    end_s: float | None = None
    damaged: bool = False
    clients: list[int] = Field(default_factory=list, description="the caller's viewer clients showing it")


class Deleted(ApiModel):
    """DELETE /api/recordings/{name}."""
    deleted: str
    station: str | None = None
