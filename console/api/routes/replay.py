"""What the caller's own viewer clients show: live or a recording (the dashboard's embedded 3D view may replay
while its stream is live), and back to live."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Depends, Request

from console.loop.commands import Refused

from .. import models as m
from ..deps import ApiDeps

__all__ = ["replay_router"]


def replay_router(d: ApiDeps, scene) -> APIRouter:
    """`scene` (a LiveScene, or None without a viewer): its `views(station)` and `end_replay(station)`."""
    r = APIRouter(tags=["viewer"])

    def _state(station: str | None) -> dict:
        if scene is None:
            return {"replaying": None, "clients": [], "viewer": False}
        views = [v for v in scene.views(station) if v.replaying is not None]
        return {"replaying": views[0].replaying if views else None, "clients": [v.client_id for v in views],
                "viewer": True}

    @r.get("/api/replay", dependencies=[Depends(d.read_token)], response_model=m.ReplayState,
           summary="Whether the caller's viewer clients replay a recording (signed out: the watchers' clients)")
    async def replay_state(request: Request) -> dict:
        return _state(d.auth.station_of(request))

    @r.delete("/api/replay", response_model=m.ReplayState,
              summary="Back to live: the caller's viewer clients stop replaying")
    async def replay_end(st: str = Depends(d.need_token)) -> dict:
        if scene is None:
            raise Refused(409, "no viewer is running (serve was started with --no-viewer)")
        await asyncio.to_thread(scene.end_replay, st)
        return _state(st)

    return r
