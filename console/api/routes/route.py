"""Routes (issue 21): load, follow, pause, resume, skip, abort; the planner's proposal around the no-go zones."""

from __future__ import annotations

import math

from fastapi import APIRouter, Depends

from console.loop.route import LoadRoute, RouteAbort, RoutePause, RouteResume, RouteSkip, Waypoint, propose_route

from .. import models as m
from ..deps import ApiDeps
from ..models import RouteIn, RoutePlanIn

__all__ = ["route_router"]


def route_router(d: ApiDeps) -> APIRouter:
    r = APIRouter(tags=["route"])

    @r.post("/api/route", response_model=m.RouteInfo, summary="Load a route: legs from the present pose through every waypoint, each planned "
                                  "on its straight track line and checked whole (capability, area, no-go zones) "
                                  "before anything moves; 422 naming the first failing leg and why")
    async def load(body: RouteIn, st: str = Depends(d.need_token)) -> dict:
        wps = tuple(Waypoint(w.x, w.y, math.radians(w.psi_deg), w.speed_mps, w.hold_s) for w in body.waypoints)
        return await d.run(LoadRoute(waypoints=wps, name=body.name or "", station=st, source=st))

    @r.get("/api/route", dependencies=[Depends(d.read_token)], response_model=m.RouteInfo,
           summary="The route: state (running, holding, paused, done, aborted), leg (1-based), legs, "
                   "distance_to_go_m, eta_s; {state: null} before any route")
    async def get() -> dict:
        return d.loop.snapshot.route or {"state": None, "leg": None, "legs": [], "distance_to_go_m": None,
                                         "eta_s": None, "name": None}

    @r.post("/api/route/pause", response_model=m.RouteInfo, summary="Hold where the barge is; the route stays loaded")
    async def pause(st: str = Depends(d.need_token)) -> dict:
        return await d.run(RoutePause(station=st, source=st))

    @r.post("/api/route/resume", response_model=m.RouteInfo, summary="Re-plan from where the barge is onto the active leg")
    async def resume(st: str = Depends(d.need_token)) -> dict:
        return await d.run(RouteResume(station=st, source=st))

    @r.post("/api/route/skip", response_model=m.RouteInfo, summary="Go on to the next waypoint (after the last: done, holding)")
    async def skip(st: str = Depends(d.need_token)) -> dict:
        return await d.run(RouteSkip(station=st, source=st))

    @r.delete("/api/route", response_model=m.RouteInfo, summary="Abort the route: hold where the barge is")
    async def abort(st: str = Depends(d.need_token)) -> dict:
        return await d.run(RouteAbort(station=st, source=st))

    @r.post("/api/route/plan", response_model=m.RouteProposal, summary="Propose a route from the present pose to `to` around the no-go zones "
                                       "(shortest path on the zones inflated by the hull's reach plus margin); "
                                       "nothing moves. 422 when no way exists or an end is not clear")
    def plan(body: RoutePlanIn, st: str = Depends(d.need_token)) -> dict:
        return propose_route(d.loop, body.to.x, body.to.y, math.radians(body.to.psi_deg))

    return r
