"""Reads of the mission: the state, its stream (SSE), the planned path, the scenario, the capability of the layout."""

from __future__ import annotations

import asyncio
import json
import math
from typing import Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import JSONResponse, StreamingResponse

from console.loop.commands import Refused
from console.loop.environment import current_capability_public
from console.state import tug_arrays
from engine import consequence_analysis

from .. import models as m
from ..deps import ApiDeps

__all__ = ["state_router"]


def state_router(d: ApiDeps) -> APIRouter:
    r = APIRouter(tags=["state"])

    @r.get("/api/state", dependencies=[Depends(d.read_token)], response_model=m.State,
             responses={503: {"model": m.StalledError, "description": "the control loop stopped or stalled"}},
             summary="The loop's latest snapshot; 503 (with the last snapshot and its age) if the loop stalled")
    async def state():
        st = d.state_dict()
        if not st["watchdog"]["ok"]:
            w = st["watchdog"]
            return JSONResponse({"error": w["reason"] or "control loop stalled", "stalled": True,
                                 "age_s": w["age_s"], "state": st}, status_code=503)
        return st

    @r.get("/api/capability", dependencies=[Depends(d.read_token)], response_model=m.Capability,
             summary="Capability curves of the current layout: intact and each single-tug loss")
    async def capability() -> dict:
        s = d.loop.snapshot
        B, u, mask = tug_arrays(s.tugs)
        ca = await asyncio.to_thread(consequence_analysis, B, u, mask)
        out = ca.as_dict()
        out["tug_ids"] = [t.id for t in s.tugs]
        out["tug_names"] = [t.name for t in s.tugs]
        # `losses` is keyed by layout position (kept for old clients); `losses_by_id` by the tugs' ids.
        out["losses_by_id"] = {str(s.tugs[int(k)].id): v for k, v in out["losses"].items()}
        if ca.worst is not None:
            out["worst_tug_id"] = s.tugs[ca.worst].id
        return out

    @r.get("/api/capability/current", dependencies=[Depends(d.read_token)], response_model=m.CurrentCapability,
           summary="The limiting current per compass direction at the present heading (intact and after the worst "
                   "single loss) with the present estimated current (engine.capability)")
    async def capability_current() -> dict:
        s = d.loop.snapshot
        B, u, mask = tug_arrays(s.tugs)
        out = await asyncio.to_thread(current_capability_public, s, B, u, mask)
        return out

    @r.get("/api/plan", dependencies=[Depends(d.read_token)], response_model=m.PlanPath,
           summary="The active plan and its path, sampled evenly in time ([t, x, y, psi]; empty when holding "
                   "or regulating)")
    async def plan_path() -> dict:
        s = d.loop.snapshot
        plan = s.plan
        return {"plan": plan, "regulate": bool(plan and plan.get("regulate")),
                "path": [list(p) for p in (s.plan_path or ())]}

    @r.get("/api/scenario", dependencies=[Depends(d.read_token)], response_model=dict[str, Any],
           summary="The scenario the loop runs (its file's tables, as `tugswarm simulate --scenario` reads them)")
    async def scenario() -> dict:
        return d.loop.scenario.to_dict()

    @r.get("/api/stream", summary="Server-sent events: the state at `hz` (default 10) per second; while the "
                                    "loop is stalled, its last state with watchdog.ok false, at 1 Hz",
             response_class=StreamingResponse)
    async def stream(request: Request, hz: float = 10.0,
                     token_q: str | None = Query(None, alias="token", include_in_schema=False)):
        # No credential in a URL (it ends up in logs, history and Referer): the dashboard's EventSource sends
        # its session cookie; other clients send Authorization: Bearer.
        if token_q is not None:
            raise Refused(400, "no credential in a URL: ?token= is refused; send Authorization: Bearer <token or "
                               "station credential>, or sign in (POST /api/session) and use the session cookie")
        if d.require_token_for_reads:
            d.station(request)
        if not (math.isfinite(hz) and 0.5 <= hz <= 50.0):
            raise Refused(422, "hz: must be between 0.5 and 50")
        period = 1.0 / hz

        async def nap(seconds: float) -> None:
            # In slices, so that a shutdown ends the stream within 0.25 s even at 0.5 Hz.
            end = asyncio.get_running_loop().time() + seconds
            while not d.stopping.is_set():
                left = end - asyncio.get_running_loop().time()
                if left <= 0.0:
                    return
                await asyncio.sleep(min(left, 0.25))

        async def gen():
            last = -1
            yield "retry: 1000\n\n"
            clock = asyncio.get_running_loop().time
            nxt = clock()
            stale_sent = -math.inf
            while not d.stopping.is_set() and not await request.is_disconnected():
                snap = d.loop.snapshot
                w = d.watch()
                if snap.seq != last:
                    last = snap.seq
                    yield encoded(snap, w)
                elif not w["ok"] and clock() - stale_sent >= 1.0:  # a stalled loop is said, not silent
                    stale_sent = clock()
                    yield "data: " + json.dumps(snap.as_dict() | {"watchdog": w}, separators=(",", ":")) + "\n\n"
                # Absolute deadlines: the rate is `hz`, not 1 / (period + the time spent sending).
                nxt += period
                delay = nxt - clock()
                if delay < -period:
                    nxt = clock()
                await nap(max(0.0, delay))

        return StreamingResponse(gen(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})

    _enc_cache: dict = {"seq": None, "data": ""}

    def encoded(snap, w) -> str:
        # One encoding per snapshot, shared by every connected dashboard.
        if _enc_cache["seq"] != snap.seq:
            _enc_cache["data"] = "data: " + json.dumps(snap.as_dict() | {"watchdog": w},
                                                       separators=(",", ":")) + "\n\n"
            _enc_cache["seq"] = snap.seq
        return _enc_cache["data"]

    return r
