"""Alarms and the charts' history (issue 13): GET /api/alarms, POST /api/alarms/ack, POST /api/estimates/reset,
GET /api/history."""

from __future__ import annotations

import asyncio
import json
import math
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response

from console.loop.commands import AckAlarms, Refused, ResetEstimates

from .. import models as m
from ..deps import ApiDeps

__all__ = ["alarms_router", "history_json"]


def alarms_router(d: ApiDeps) -> APIRouter:
    r = APIRouter(tags=["alarms"])

    @r.get("/api/alarms", dependencies=[Depends(d.read_token)], response_model=m.Alarms,
           summary="The alarm list (active: unacknowledged, acknowledged, cleared but unacknowledged) and the "
                   "history (every alarm, newest first)")
    async def alarms() -> dict:
        book = d.loop.alarm_book
        version = book.version        # the loop thread replaces these tuples whole: each read is consistent
        return {"active": [a.as_dict() for a in book.active()], "history": [a.as_dict() for a in book.history()],
                "unacked": book.unacked, "version": version}

    @r.post("/api/alarms/ack", response_model=m.AckResult,
            summary="Acknowledge alarms ({ids: [...]} or {all: true}); any signed-in station (no command "
                    "authority needed), recorded with the station; 404 if an id is not in the active list")
    async def ack_alarms(a: m.AckIn, st: str = Depends(d.need_token)) -> dict:
        if (a.ids is None) == (not a.all):
            raise Refused(422, "give either ids (a list of alarm ids) or all: true")
        return await d.run(AckAlarms(ids=None if a.all else tuple(a.ids or ()), station=st, source=st))

    @r.post("/api/estimates/reset", response_model=m.EstimatesResult,
            summary="Reset the adaptive drag estimates to the scenario's drag_initial (the station in command; "
                    "409 while the e-stop is latched)")
    async def reset_estimates(st: str = Depends(d.need_token)) -> dict:
        return await d.run(ResetEstimates(station=st, source=st))

    @r.get("/api/history", dependencies=[Depends(d.read_token)], response_model=m.History,
           summary="The charts' signals over the last `seconds` (at most 600), decimated (rate_hz per second of "
                   "mission time): wrenches, drag estimates, thrust setpoints and feedback per tug")
    async def history(request: Request,
                      seconds: Annotated[float, Query(gt=0, le=600, allow_inf_nan=False,
                                                      description="how far back, s (0 < seconds <= 600)")] = 600.0
                      ) -> Response:
        unknown = sorted(set(request.query_params) - {"seconds"})
        if unknown:   # strict, as the bodies are: a misspelt parameter is an error, not a silent default
            raise Refused(422, f"query: unknown parameter(s) {', '.join(map(repr, unknown))}; this route takes "
                               f"seconds")
        ring = d.loop.history
        # Up to 3000 samples (about 0.4 MB): built off the event loop, so streams and the e-stop never wait on it.
        body = await asyncio.to_thread(history_json, ring.samples(seconds), seconds, ring.rate_hz)
        return Response(body, media_type="application/json")

    return r


def history_json(smp, seconds: float, rate_hz: float) -> bytes:
    """GET /api/history's body (m.History): numbers rounded to what a chart can show (mN, ms, 1e-5 N s/m), non-finite
    ones as null; columns of one shape go through numpy (3000 samples in tens of ms)."""
    def col(rows, d=3):
        if not rows:
            return []
        try:
            a = np.round(np.asarray(rows, dtype=float), d)
        except ValueError:            # ragged (the layout changed within the span): row by row
            return [col([row], d)[0] if row is not None else None for row in rows]
        out = a.tolist()
        if not np.isfinite(a).all():
            out = [[v if math.isfinite(v) else None for v in row] if isinstance(row, list) else
                   (row if math.isfinite(row) else None) for row in out]
        return out
    fb = [x.thrust_feedback for x in smp]
    return json.dumps({
        "seconds": seconds, "rate_hz": rate_hz, "t": col([x.t for x in smp]),
        "wall_time": col([x.wall_time for x in smp]),
        "wrench_command": col([x.wrench_command for x in smp]), "wrench_allocated": col([x.wrench_allocated for x in smp]),
        "drag_estimate": col([x.drag_estimate for x in smp], 5), "tug_ids": [list(x.tug_ids) for x in smp],
        "thrust": col([x.thrust for x in smp]),
        "thrust_feedback": col(fb) if all(f is not None for f in fb) else
        [None if f is None else col([f])[0] for f in fb],
        "pose": col([x.pose for x in smp], 4) if all(x.pose is not None for x in smp) else
        [None if x.pose is None else col([x.pose], 4)[0] for x in smp],
    }, separators=(",", ":"), allow_nan=False).encode()
