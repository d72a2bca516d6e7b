"""Routes (issue 21): the planner's proposal around the no-go zones."""

from __future__ import annotations

import math

from fastapi import APIRouter, Depends

from console.loop.route import propose_route

from ..deps import ApiDeps
from ..models import RoutePlanIn

__all__ = ["route_router"]


def route_router(d: ApiDeps) -> APIRouter:
    r = APIRouter(tags=["route"])

    @r.post("/api/route/plan", summary="Propose a route from the present pose to `to` around the no-go zones "
                                       "(shortest path on the zones inflated by the hull's reach plus margin); "
                                       "nothing moves. 422 when no way exists or an end is not clear")
    def plan(body: RoutePlanIn, st: str = Depends(d.need_token)) -> dict:
        return propose_route(d.loop, body.to.x, body.to.y, math.radians(body.to.psi_deg))

    return r
