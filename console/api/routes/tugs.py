"""The tug set: list, one tug, add, change, remove; arming and accepting a tug back (live fleets)."""

from __future__ import annotations

import math

from fastapi import APIRouter, Depends

from console.loop.commands import AcceptFleet, AcceptTug, AddTug, ArmAll, DisarmAll, Refused, RemoveTug, SetTug

from .. import models as m
from ..deps import ApiDeps
from ..models import TugIn, TugPatch

__all__ = ["tugs_router"]


def tugs_router(d: ApiDeps) -> APIRouter:
    r = APIRouter(tags=["tugs"])

    @r.get("/api/tugs", dependencies=[Depends(d.read_token)], summary="The tug set", response_model=list[m.Tug])
    async def tugs() -> list[dict]:
        return [t.as_dict() for t in d.loop.snapshot.tugs]

    @r.get("/api/tugs/{tug_id}", dependencies=[Depends(d.read_token)], response_model=m.Tug,
             summary="One tug by its id (simulated: 1..N in the scenario's order; live: its MAVLink system id)")
    async def tug(tug_id: int) -> dict:
        s = d.loop.snapshot
        for t in s.tugs:
            if t.id == tug_id:
                return t.as_dict()
        raise Refused(404, f"no tug with id {tug_id} (the tugs: "
                           f"{', '.join(f'{t.id} ({t.name})' for t in s.tugs) or 'none'})")

    def _rad(v):
        return None if v is None else math.radians(v)

    @r.post("/api/tugs", status_code=201, response_model=m.Tug,
              summary="Add a tug; 409 if the layout would lose force closure (unless force)")
    async def add_tug(t: TugIn, st: str = Depends(d.need_token)) -> dict:
        if t.theta_deg is None and (t.x is None or t.y is None):
            raise Refused(422, "give theta_deg, or both x and y")
        r = await d.run(AddTug(theta=_rad(t.theta_deg), x=t.x, y=t.y, alpha=_rad(t.alpha_deg), u_max=t.u_max,
                             force=t.force, station=st, source=st))
        return r.as_dict()

    @r.put("/api/tugs/{tug_id}", response_model=m.Tug, summary="Change a tug; 409 if the layout would lose force closure (unless force)")
    async def put_tug(tug_id: int, t: TugPatch, st: str = Depends(d.need_token)) -> dict:
        r = await d.run(SetTug(id=tug_id, theta=_rad(t.theta_deg), x=t.x, y=t.y, alpha=_rad(t.alpha_deg),
                             u_max=t.u_max, enabled=t.enabled, force=t.force,
                             snap_normal=t.theta_deg is not None and t.alpha_deg is None, station=st, source=st))
        return r.as_dict()

    @r.delete("/api/tugs/{tug_id}", response_model=m.Removed,
                summary="Remove a tug; 409 if the layout would lose force closure (unless force)")
    async def delete_tug(tug_id: int, st: str = Depends(d.need_token), force: bool = False) -> dict:
        return await d.run(RemoveTug(id=tug_id, force=force, station=st, source=st))

    @r.post("/api/arm", response_model=m.ArmResult,
              summary="Arm every tug (MAV_CMD_COMPONENT_ARM_DISARM, COMMAND_ACK with retries); LOST tugs skipped")
    async def arm_all(st: str = Depends(d.need_token)) -> dict:
        return await d.run(ArmAll(station=st, source=st))

    @r.post("/api/disarm", response_model=m.ArmResult,
              summary="Disarm every tug (force=true: even if a tug objects); LOST tugs skipped")
    async def disarm_all(st: str = Depends(d.need_token), force: bool = False) -> dict:
        return await d.run(DisarmAll(force=force, station=st, source=st))

    @r.post("/api/tugs/{tug_id}/arm", response_model=m.ArmResult,
              summary="Arm one tug (by its id); refused while its link is LOST")
    async def arm_tug(tug_id: int, st: str = Depends(d.need_token)) -> dict:
        return await d.run(ArmAll(id=tug_id, station=st, source=st))

    @r.post("/api/tugs/{tug_id}/disarm", response_model=m.ArmResult,
              summary="Disarm one tug (by its id; force=true: even if it objects)")
    async def disarm_tug(tug_id: int, st: str = Depends(d.need_token), force: bool = False) -> dict:
        return await d.run(DisarmAll(id=tug_id, force=force, station=st, source=st))

    @r.post("/api/tugs/{tug_id}/accept", response_model=m.TugAccepted,
              summary="Let a tug whose link came back rejoin the allocation (re-armed if the fleet is armed)")
    async def accept_tug(tug_id: int, st: str = Depends(d.need_token)) -> dict:
        return await d.run(AcceptTug(id=tug_id, station=st, source=st))

    @r.post("/api/fleet/accept", response_model=m.FleetAccepted,
              summary="After a console stall: clear the stall alarm and let every tug whose link is back rejoin "
                      "(the station in command)")
    async def accept_fleet(st: str = Depends(d.need_token)) -> dict:
        return await d.run(AcceptFleet(station=st, source=st))

    return r
