"""The REST API (FastAPI). Handlers never touch loop state: they read `loop.snapshot` and submit commands.

Every error is a JSON body `{"error": reason, ...}`. Mutating endpoints need `Authorization: Bearer <token>`;
reads need it too when the server is bound beyond loopback (`require_token_for_reads`).
"""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from concurrent.futures import Future as ConcurrentFuture
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, StreamingResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from console import __version__
from console.loop.commands import (
    AcceptTug,
    AddTug,
    ArmAll,
    DisarmAll,
    EStop,
    EStopReset,
    Hold,
    Refused,
    RemoveTug,
    ResetSim,
    SetGains,
    SetGoal,
    SetTug,
    TakeCommand,
)
from engine import consequence_analysis, effectiveness_matrix

from . import models as m
from .auth import COOKIE, Auth
from .docs import add_offline_docs
from .guard import FrontDoor

__all__ = ["create_app"]

Finite = Annotated[float, Field(allow_inf_nan=False)]
# Angles in degrees: bounded so a huge number cannot become a meaningless heading (ten turns either way).
Degrees = Annotated[float, Field(allow_inf_nan=False, ge=-3600.0, le=3600.0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)  # no "1.5" or true for a number: the schema is the contract


class GoalIn(_Strict):
    x: Finite = Field(description="m, world frame")
    y: Finite = Field(description="m, world frame")
    psi_deg: Degrees = Field(0.0, description="heading, degrees")
    regulate: bool = Field(False, description="regulate at the goal (Section VI) instead of planning a trapezoid")


class TugIn(_Strict):
    theta_deg: Degrees | None = Field(None, description="contact on the hull boundary at this angle from the centroid")
    x: Finite | None = Field(None, description="contact x, m, body frame (instead of theta_deg)")
    y: Finite | None = Field(None, description="contact y, m, body frame")
    alpha_deg: Degrees | None = Field(None, description="push direction, degrees (default: inward normal)")
    u_max: Annotated[float, Field(gt=0, le=1e7, allow_inf_nan=False)] = Field(..., description="N")
    force: bool = Field(False, description="accept a layout without force closure (the alarm stays up)")


class TugPatch(_Strict):
    theta_deg: Degrees | None = None
    x: Finite | None = None
    y: Finite | None = None
    alpha_deg: Degrees | None = None
    u_max: Annotated[float, Field(gt=0, le=1e7, allow_inf_nan=False)] | None = None
    enabled: bool | None = None
    force: bool = False


class GainsIn(_Strict):
    kp: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] | None = None
    kr: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] | None = None
    gamma: Annotated[list[Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]],
                     Field(min_length=3, max_length=3)] | None = None


def _err(status: int, reason: str, **extra) -> JSONResponse:
    return JSONResponse({"error": reason, **extra}, status_code=status)


def create_app(loop, *, token: str | None = None, auth: Auth | None = None, require_token_for_reads: bool = False,
               recordings_dir: Path | None = None, command_timeout_s: float = 2.0, replay=None, viewer_port=None,
               web_dir: Path | None = None, slow_command_timeout_s: float = 10.0, watchdog=None, scene=None,
               front_door: dict | None = None) -> FastAPI:
    """The API app, behind the `FrontDoor` (Host, credentials before bodies, body size, rates, stream bounds).
    `auth` (or just `token`) says who is asking; `replay(path, station) -> dict` loads a recording into that
    station's viewer clients (None: no viewer); `viewer_port()` tells where viser listens internally; `scene`
    (a LiveScene) is relayed at /viewer/; `watchdog` (console.watchdog.Watchdog) turns a stalled loop into 503s;
    `web_dir` is served at / (the dashboard)."""
    if auth is None:
        if token is None:
            raise ValueError("create_app needs auth= or token=")
        auth = Auth(token)
    # docs_url/redoc_url/openapi_url None: console.api.docs serves them, offline and behind the read rule.
    app = FastAPI(title="Tugswarm console API", version=__version__, docs_url=None, redoc_url=None,
                  openapi_url=None,
                  description="Goals, tugs, e-stop and state of the Tugswarm control loop. Units: m, rad or "
                              "deg as named, s, N, N m. Mutating endpoints need the operator's credential "
                              "(Authorization: Bearer <token>, or the dashboard's session cookie) and command "
                              "authority (POST /api/command/take); the e-stop needs only the credential.")
    bearer = HTTPBearer(auto_error=False)  # declared for the OpenAPI's security scheme; Auth does the checking
    stopping = threading.Event()            # set by app.state.end_streams(): the server is shutting down

    def _station(request) -> str:
        st = auth.station_of(request)
        if st is None:
            raise _Unauthorized(auth.credential_problem(request) or "not signed in")
        return st

    async def need_token(request: Request, cred: HTTPAuthorizationCredentials | None = Depends(bearer)) -> str:
        return _station(request)  # async: no threadpool hop

    async def read_token(request: Request, cred: HTTPAuthorizationCredentials | None = Depends(bearer)) -> None:
        if require_token_for_reads:
            _station(request)

    add_offline_docs(app, read_token)

    @app.exception_handler(_Unauthorized)
    async def _unauth(request: Request, exc: "_Unauthorized"):
        return JSONResponse({"error": str(exc)}, status_code=401, headers={"WWW-Authenticate": "Bearer"})

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        errs = exc.errors()
        parts = []
        for e in errs:
            loc = ".".join(str(p) for p in e.get("loc", ()) if p not in ("body",))
            parts.append(f"{loc or 'body'}: {e.get('msg', 'invalid')}")
        detail = [{"loc": list(e.get("loc", ())), "msg": e.get("msg"), "type": e.get("type")} for e in errs]
        return JSONResponse({"error": "; ".join(parts) or "invalid request", "detail": detail}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        return JSONResponse({"error": str(exc.detail)}, status_code=exc.status_code, headers=exc.headers)

    @app.exception_handler(Refused)
    async def _refused(request: Request, exc: Refused):
        return _err(exc.status, exc.reason)

    async def run(cmd) -> Any:
        if watchdog is not None and not isinstance(cmd, EStop):
            ws = watchdog.status()
            if not ws.ok:
                raise Refused(503, ws.reason or "control loop stalled")
        fut = loop.submit(cmd)
        try:
            res = await asyncio.wait_for(asyncio.wrap_future(fut), command_timeout_s)
        except asyncio.TimeoutError:
            fut.cancel()
            raise Refused(503, "the control loop did not answer in time") from None
        if isinstance(res, ConcurrentFuture):  # slow work started by the loop (arming waits for COMMAND_ACKs)
            try:
                return await asyncio.wait_for(asyncio.wrap_future(res), slow_command_timeout_s)
            except asyncio.TimeoutError:
                raise Refused(504, "the tugs did not answer in time (see /api/state for their last ACK)") from None
        return res

    def _watch() -> dict:
        if watchdog is None:
            return {"ok": True, "reason": None, "age_s": max(0.0, time.time() - loop.snapshot.wall_time)}
        ws = watchdog.status()
        return {"ok": ws.ok, "reason": ws.reason, "age_s": ws.age_s}

    def state_dict() -> dict:
        return loop.snapshot.as_dict() | {"watchdog": _watch()}

    # Reads -------------------------------------------------------------------------------------------
    @app.get("/api/state", dependencies=[Depends(read_token)], response_model=m.State,
             responses={503: {"model": m.StalledError, "description": "the control loop stopped or stalled"}},
             summary="The loop's latest snapshot; 503 (with the last snapshot and its age) if the loop stalled")
    async def state():
        d = state_dict()
        if not d["watchdog"]["ok"]:
            w = d["watchdog"]
            return JSONResponse({"error": w["reason"] or "control loop stalled", "stalled": True,
                                 "age_s": w["age_s"], "state": d}, status_code=503)
        return d

    @app.get("/api/tugs", dependencies=[Depends(read_token)], summary="The tug set", response_model=list[m.Tug])
    async def tugs() -> list[dict]:
        return [t.as_dict() for t in loop.snapshot.tugs]

    @app.get("/api/tugs/{tug_id}", dependencies=[Depends(read_token)],
             summary="One tug by its id (simulated: 1..N in the scenario's order; live: its MAVLink system id)")
    async def tug(tug_id: int) -> dict:
        s = loop.snapshot
        for t in s.tugs:
            if t.id == tug_id:
                return t.as_dict()
        raise Refused(404, f"no tug with id {tug_id} (the tugs: "
                           f"{', '.join(f'{t.id} ({t.name})' for t in s.tugs) or 'none'})")

    @app.get("/api/capability", dependencies=[Depends(read_token)],
             summary="Capability curves of the current layout: intact and each single-tug loss")
    async def capability() -> dict:
        s = loop.snapshot
        pts = np.array([[t.x, t.y] for t in s.tugs]).reshape(-1, 2)
        B = effectiveness_matrix(pts, np.radians([t.alpha_deg for t in s.tugs]))
        u = np.array([t.u_max for t in s.tugs])
        mask = np.array([t.available for t in s.tugs], dtype=bool)
        ca = await asyncio.to_thread(consequence_analysis, B, u, mask)
        d = ca.as_dict()
        d["tug_ids"] = [t.id for t in s.tugs]
        d["tug_names"] = [t.name for t in s.tugs]
        # `losses` is keyed by layout position (kept for old clients); `losses_by_id` by the tugs' ids.
        d["losses_by_id"] = {str(s.tugs[int(k)].id): v for k, v in d["losses"].items()}
        if ca.worst is not None:
            d["worst_tug_id"] = s.tugs[ca.worst].id
        return d

    @app.get("/api/scenario", dependencies=[Depends(read_token)], summary="The scenario the loop runs")
    async def scenario() -> dict:
        return loop.scenario.to_dict()

    # Command authority -------------------------------------------------------------------------------
    @app.get("/api/command", dependencies=[Depends(read_token)], response_model=m.CommandInfo,
             summary="Which station is in command (and `you`: the caller's station, if signed in)")
    async def command(request: Request) -> dict:
        return dict(loop.snapshot.command) | {"you": auth.station_of(request)}

    @app.post("/api/command/take", response_model=m.CommandInfo,
              summary="Take command from whichever station has it (an event and an alarm "
                                           "on the station that lost it)")
    async def take_command(st: str = Depends(need_token)) -> dict:
        return await run(TakeCommand(station=st, source=st))

    # Commands ----------------------------------------------------------------------------------------
    @app.post("/api/goal", response_model=m.Plan,
              summary="Plan from the current state to a goal; 422 with the reason if refused, "
                                   "409 if another station is in command or the e-stop is latched")
    async def goal(g: GoalIn, st: str = Depends(need_token)) -> dict:
        return await run(SetGoal(x=g.x, y=g.y, psi=math.radians(g.psi_deg), regulate=g.regulate, station=st,
                                 source=st))

    @app.post("/api/hold", response_model=m.HoldResult, summary="Regulate at the current pose")
    async def hold(st: str = Depends(need_token)) -> dict:
        return await run(Hold(station=st, source=st))

    @app.post("/api/estop", response_model=m.EStopResult,
              summary="Zero every thrust next tick; latches. Any signed-in station, always")
    async def estop(st: str = Depends(need_token)) -> dict:
        return await run(EStop(station=st, source=st))

    @app.post("/api/estop/reset", response_model=m.EStopResult,
              summary="Release the e-stop and hold (the station in command)")
    async def estop_reset(st: str = Depends(need_token)) -> dict:
        return await run(EStopReset(station=st, source=st))

    @app.post("/api/gains", summary="Set controller gains")
    async def gains(g: GainsIn, st: str = Depends(need_token)) -> dict:
        return await run(SetGains(kp=g.kp, kr=g.kr, gamma=None if g.gamma is None else tuple(g.gamma),
                                  station=st, source=st))

    def _rad(v):
        return None if v is None else math.radians(v)

    @app.post("/api/tugs", status_code=201,
              summary="Add a tug; 409 if the layout would lose force closure (unless force)")
    async def add_tug(t: TugIn, st: str = Depends(need_token)) -> dict:
        if t.theta_deg is None and (t.x is None or t.y is None):
            raise Refused(422, "give theta_deg, or both x and y")
        r = await run(AddTug(theta=_rad(t.theta_deg), x=t.x, y=t.y, alpha=_rad(t.alpha_deg), u_max=t.u_max,
                             force=t.force, station=st, source=st))
        return r.as_dict()

    @app.put("/api/tugs/{tug_id}", summary="Change a tug; 409 if the layout would lose force closure (unless force)")
    async def put_tug(tug_id: int, t: TugPatch, st: str = Depends(need_token)) -> dict:
        r = await run(SetTug(id=tug_id, theta=_rad(t.theta_deg), x=t.x, y=t.y, alpha=_rad(t.alpha_deg),
                             u_max=t.u_max, enabled=t.enabled, force=t.force,
                             snap_normal=t.theta_deg is not None and t.alpha_deg is None, station=st, source=st))
        return r.as_dict()

    @app.delete("/api/tugs/{tug_id}",
                summary="Remove a tug; 409 if the layout would lose force closure (unless force)")
    async def delete_tug(tug_id: int, st: str = Depends(need_token), force: bool = False) -> dict:
        return await run(RemoveTug(id=tug_id, force=force, station=st, source=st))

    @app.post("/api/sim/reset", summary="Reset the simulation to the scenario's start (refused while the e-stop "
                                        "is latched); starts a new recording file")
    async def sim_reset(st: str = Depends(need_token)) -> dict:
        return await run(ResetSim(station=st, source=st))

    # Live tugs (serve --live): 409 on the simulated plant ------------------------------------------------------
    @app.post("/api/arm", response_model=m.ArmResult,
              summary="Arm every tug (MAV_CMD_COMPONENT_ARM_DISARM, COMMAND_ACK with retries); LOST tugs skipped")
    async def arm_all(st: str = Depends(need_token)) -> dict:
        return await run(ArmAll(station=st, source=st))

    @app.post("/api/disarm", response_model=m.ArmResult,
              summary="Disarm every tug (force=true: even if a tug objects); LOST tugs skipped")
    async def disarm_all(st: str = Depends(need_token), force: bool = False) -> dict:
        return await run(DisarmAll(force=force, station=st, source=st))

    @app.post("/api/tugs/{tug_id}/accept",
              summary="Let a tug whose link came back rejoin the allocation (re-armed if the fleet is armed)")
    async def accept_tug(tug_id: int, st: str = Depends(need_token)) -> dict:
        return await run(AcceptTug(id=tug_id, station=st, source=st))

    @app.get("/api/stream", summary="Server-sent events: the state at `hz` (default 10) per second; while the "
                                    "loop is stalled, its last state with watchdog.ok false, at 1 Hz",
             response_class=StreamingResponse)
    async def stream(request: Request, hz: float = 10.0, token_q: str | None = Query(None, alias="token")):
        # EventSource cannot send headers: the dashboard's cookie, or ?token= (needed only beyond loopback).
        if require_token_for_reads:
            if token_q is not None:
                if not auth.token_ok(token_q):
                    raise _Unauthorized("wrong token")
            else:
                _station(request)
        if not (math.isfinite(hz) and 0.5 <= hz <= 50.0):
            raise Refused(422, "hz: must be between 0.5 and 50")
        period = 1.0 / hz

        async def nap(seconds: float) -> None:
            # In slices, so that a shutdown ends the stream within 0.25 s even at 0.5 Hz.
            end = asyncio.get_running_loop().time() + seconds
            while not stopping.is_set():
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
            while not stopping.is_set() and not await request.is_disconnected():
                snap = loop.snapshot
                w = _watch()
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

    # Sign-in -------------------------------------------------------------------------------------------
    @app.post("/api/session", summary="Sign in with the token (Authorization: Bearer): sets the dashboard's "
                                      "session cookie (HttpOnly, SameSite=Strict); the session is a station")
    async def sign_in(request: Request) -> JSONResponse:
        cred = auth.bearer(request)
        if not auth.token_ok(cred):
            raise _Unauthorized("wrong token" if cred else "missing bearer token (Authorization: Bearer <token>)")
        auth.end_session(request.cookies.get(COOKIE))
        s = auth.new_session()
        r = JSONResponse({"ok": True, "station": s.station})
        r.set_cookie(COOKIE, s.sid, httponly=True, samesite="strict", path="/")
        return r

    @app.get("/api/session", response_model=m.SessionInfo,
             summary="Who am I: 200 with the station when signed in (cookie or token), else 401")
    async def session(st: str = Depends(need_token)) -> dict:
        return {"ok": True, "station": st}

    @app.delete("/api/session", summary="Sign out (the session cookie is cleared)")
    async def sign_out(request: Request) -> JSONResponse:
        auth.end_session(request.cookies.get(COOKIE))
        r = JSONResponse({"ok": True})
        r.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict")
        return r

    @app.get("/api/viewer", dependencies=[Depends(read_token)], summary="Where the 3D viewer runs")
    async def viewer(request: Request) -> dict:
        port = viewer_port() if viewer_port is not None else None
        if port is None:
            return {"url": None}
        host = request.headers.get("host") or f"127.0.0.1:{request.url.port}"
        return {"url": f"http://{host}/viewer/", "embed_url": f"http://{host}/viewer/embed/", "port": request.url.port,
                "internal_port": port}

    if scene is not None:
        from console.viewer.proxy import viewer_router
        app.include_router(viewer_router(scene, auth))

    if recordings_dir is not None:
        from console.recording.store import RecordingStore

        from .recordings import recordings_router

        def active() -> set[str]:
            rec = getattr(loop, "recorder", None)
            return {rec.path.name} if rec is not None and not rec.closed else set()

        app.include_router(recordings_router(RecordingStore(recordings_dir), need_token=need_token,
                                             read_token=read_token, active=active, replay=replay))
    @app.api_route("/api", methods=["GET", "POST", "PUT", "DELETE", "PATCH"], include_in_schema=False)
    @app.api_route("/api/{rest:path}", methods=["GET", "POST", "PUT", "DELETE", "PATCH"], include_in_schema=False)
    async def api_not_found(rest: str = ""):
        # Unknown /api paths (including ones with decoded separators) answer 404 JSON, never the static files.
        return _err(404, f"no such endpoint: /api/{rest}")

    if web_dir is not None and Path(web_dir).is_dir():
        app.mount("/", StaticFiles(directory=str(web_dir), html=True), name="web")
    app.state.auth = auth
    # A shutdown (serve's Ctrl-C) ends the open state streams first: they never end by themselves, and uvicorn
    # would cancel them after its graceful timeout with an ASGI traceback.
    app.state.end_streams = stopping.set
    guarded = FrontDoor(app, auth, **(front_door or {}))
    guarded.api = app  # the FastAPI app inside (routes, OpenAPI)
    return guarded


class _Unauthorized(Exception):
    pass
