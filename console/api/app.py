"""The REST API (FastAPI). Handlers never touch loop state: they read `loop.snapshot` and submit commands.

Every error is a JSON body `{"error": reason, ...}`. Mutating endpoints need `Authorization: Bearer <token>`;
reads need it too when the server is bound beyond loopback (`require_token_for_reads`).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from console import __version__
from console.door.auth import Auth
from console.door.guard import FrontDoor
from console.door.relay import viewer_router
from console.door.throttle import SignInThrottle
from console.loop.commands import (
    Refused,
)
from console.recording.store import RecordingStore

from .deps import ApiDeps, Unauthorized, error
from .docs import add_offline_docs
from .routes.alarms import alarms_router
from .routes.mission import mission_router
from .routes.placement import placement_router
from .routes.recordings import recordings_router
from .routes.replay import replay_router
from .routes.route import route_router
from .routes.session import session_router
from .routes.state import state_router
from .routes.tugs import tugs_router

__all__ = ["create_app"]

def create_app(loop, *, token: str | None = None, auth: Auth | None = None, require_token_for_reads: bool = False,
               recordings_dir: Path | None = None, command_timeout_s: float = 2.0, replay=None, viewer_port=None,
               web_dir: Path | None = None, slow_command_timeout_s: float = 10.0, watchdog=None, scene=None,
               front_door: dict | None = None, gateway=None) -> FrontDoor:
    """The API app, behind the `FrontDoor` (Host, credentials before bodies, body size, rates, stream bounds).
    `auth` (or just `token`) says who is asking; `replay(path, station) -> dict` loads a recording into that
    station's viewer clients (None: no viewer); `viewer_port()` tells where viser listens internally; `scene`
    (a LiveScene) is relayed at /viewer/; `watchdog` (console.watchdog.Watchdog) turns a stalled loop into 503s;
    `web_dir` is served at / (the dashboard); `gateway` (console.loop.gateway.CommandGateway, the viewer's too)
    is how commands reach the loop (default: one over `loop` and `watchdog`)."""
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
    d = ApiDeps(loop, auth, require_token_for_reads=require_token_for_reads, watchdog=watchdog,
                command_timeout_s=command_timeout_s, slow_command_timeout_s=slow_command_timeout_s, gateway=gateway)
    add_offline_docs(app, d.read_token)

    @app.exception_handler(Unauthorized)
    async def _unauth(request: Request, exc: Unauthorized):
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
        return error(exc.status, exc.reason)

    for router in (state_router(d), mission_router(d), tugs_router(d), placement_router(d),
                   session_router(d, viewer_port), alarms_router(d), replay_router(d, scene), route_router(d)):
        app.include_router(router)
    if scene is not None:
        app.include_router(viewer_router(scene, auth))

    if recordings_dir is not None:


        def active() -> set[str]:
            rec = getattr(loop, "recorder", None)
            return {rec.path.name} if rec is not None and not rec.closed else set()

        app.include_router(recordings_router(RecordingStore(recordings_dir), need_token=d.need_token,
                                             read_token=d.read_token, active=active, replay=replay,
                                             run=d.run))

    @app.api_route("/api", methods=["GET", "POST", "PUT", "DELETE", "PATCH"], include_in_schema=False)
    @app.api_route("/api/{rest:path}", methods=["GET", "POST", "PUT", "DELETE", "PATCH"], include_in_schema=False)
    async def api_not_found(rest: str = ""):
        # Unknown /api paths (including ones with decoded separators) answer 404 JSON, never the static files.
        return error(404, f"no such endpoint: /api/{rest}")

    if web_dir is not None and Path(web_dir).is_dir():
        app.mount("/", StaticFiles(directory=str(web_dir), html=True), name="web")
    app.state.auth = auth
    # Set by console.server.ConsoleServer as a shutdown begins (serve's Ctrl-C, ApiThread.stop): the open state
    # streams end at once instead of holding the graceful shutdown.
    app.state.streams_stopping = d.stopping
    throttle = SignInThrottle()
    sources = getattr(loop, "condition_sources", None)
    if isinstance(sources, list):      # failed sign-ins raise a warning in the loop's alarm list
        sources.append(throttle.conditions)

    def holder() -> str | None:
        c = getattr(loop.snapshot, "command", None)
        return c.get("station") if isinstance(c, dict) else None

    guarded = FrontDoor(app, auth, command_holder=holder, throttle=throttle, **(front_door or {}))
    guarded.api = app  # the FastAPI app inside (routes, OpenAPI)
    return guarded
