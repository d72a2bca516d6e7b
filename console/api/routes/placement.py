"""Placement and re-grasp (console/loop/placement.py): the heat map and the suggestion on show, suggest and apply
a layout, the re-grasp proposed after a live loss and its acceptance (the station in command)."""

from __future__ import annotations

import asyncio
from typing import Literal

from fastapi import APIRouter, Depends, Query

from console.loop.commands import AcceptRegrasp, ApplyPlacement, SuggestPlacement
from console.loop.placement import heat_of

from .. import models as m
from ..deps import ApiDeps
from ..models import AcceptRegraspIn, ApplyIn

__all__ = ["placement_router"]


def placement_router(d: ApiDeps) -> APIRouter:
    r = APIRouter(tags=["placement"])
    heat: dict = {"key": None, "value": None}

    async def heat_now() -> dict:
        s = d.loop.snapshot
        key = (s.hull, tuple((t.id, t.x, t.y, t.alpha_deg, t.u_max, t.available) for t in s.tugs))
        if heat["key"] != key:   # recomputed once per layout (a few ms, off the event loop)
            heat["value"] = await asyncio.to_thread(heat_of, s.hull, s.tugs)
            heat["key"] = key
        return heat["value"]

    @r.get("/api/placement", dependencies=[Depends(d.read_token)], response_model=m.PlacementView,
           summary="The heat map along the hull (what one more tug at each station would add to the capability, "
                   "after the worst single loss once the swarm could tolerate one) and the suggested layout on "
                   "show, if any")
    async def placement() -> dict:
        return {"proposal": d.loop.snapshot.proposal, "heat": await heat_now()}

    @r.post("/api/placement/suggest", response_model=m.Proposal,
            summary="Design a layout for the tugs in the allocation (ghost tugs, capability before and after); "
                    "the station in command; applied only by POST /api/placement/apply")
    async def suggest(st: str = Depends(d.need_token), tolerate: int | None = Query(
            None, ge=0, le=2, description="design for the worst loss of this many tugs (default: 1 with 6 or more "
                                          "tugs in the allocation, else 0)"),
            objective: Literal["capability", "demand"] = Query(
            "capability", description="capability: the largest wrench in every direction; demand: the estimated "
                                      "environment (the load estimate at every heading; 409 while it is off)")
            ) -> dict:
        return await d.run(SuggestPlacement(tolerate=tolerate, objective=objective, station=st, source=st))

    @r.post("/api/placement/apply", response_model=m.Applied,
            summary="Apply the suggestion shown (by its id; the station in command; 409 if it is stale). "
                    "Simulated tugs take it at once; live tugs move to it along the hull as in a re-grasp")
    async def apply_placement(body: ApplyIn, st: str = Depends(d.need_token)) -> dict:
        return await d.run(ApplyPlacement(proposal=body.proposal, station=st, source=st))

    @r.get("/api/regrasp", dependencies=[Depends(d.read_token)], response_model=m.Regrasp,
           summary="The re-grasp proposed after a live tug was lost (state proposed / moving), or the last one "
                   "done; {state: none} if there never was one")
    async def regrasp() -> dict:
        return d.loop.snapshot.regrasp or {"state": "none"}

    @r.post("/api/regrasp/accept", response_model=m.RegraspAccepted,
            summary="Accept the proposed re-grasp (by its id; the station in command): the moving tugs are sent "
                    "their stations, the barge holds with the rest, the mission resumes when they are on station")
    async def accept_regrasp(body: AcceptRegraspIn, st: str = Depends(d.need_token)) -> dict:
        return await d.run(AcceptRegrasp(plan=body.plan, station=st, source=st))

    return r
