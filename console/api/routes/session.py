"""Sign-in (a dashboard's session cookie, or an API station's credential), who am I, sign-out; where the 3D
viewer runs."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse

from console.door.auth import VIEWER_PASS_S, NameTaken

from .. import models as m
from ..deps import ApiDeps, Unauthorized, error

__all__ = ["session_router"]

_NO_BODY = m.SignIn.model_validate({})   # no body (curl -X POST with the token): a fresh dashboard session


def session_router(d: ApiDeps, viewer_port=None) -> APIRouter:
    r = APIRouter(tags=["session"])

    @r.post("/api/session", response_model=m.SignedIn,
            summary="Sign a station in with the token (Authorization: Bearer). Body (optional): {station: name, "
                    "credential: bool}. Without credential: sets the dashboard's session cookie (HttpOnly, "
                    "SameSite=Strict; Secure over TLS) and answers its anti-CSRF token (X-Tugswarm-CSRF); with "
                    "credential: answers the station's bearer credential. 409 while a live station holds the "
                    "name; 422 for a bad name")
    async def sign_in(request: Request, body: m.SignIn = _NO_BODY) -> JSONResponse:
        cred = d.auth.bearer(request)
        if not d.auth.token_ok(cred):
            raise Unauthorized("wrong token" if cred else "missing bearer token (Authorization: Bearer <token>)")
        # A browser signing in again (its cookie) or a client renewing (it sent the token: the cookie it may
        # hold) replaces its own station: its name is its own to ask for.
        replacing = d.auth.cookie_of(request)
        try:
            s = d.auth.new_session(body.station, credential=body.credential, replacing=replacing)
        except ValueError as e:
            return error(422, f"station: {e}")
        except NameTaken as e:
            return error(409, str(e))
        out = {"ok": True, "station": s.station, "idle_s": d.auth.idle_s}
        if body.credential:
            return JSONResponse(out | {"credential": s.credential})
        resp = JSONResponse(out | {"csrf": s.csrf})
        resp.set_cookie(d.auth.cookie, s.sid, httponly=True, samesite="strict", path="/", secure=d.auth.tls)
        return resp

    @r.get("/api/session", response_model=m.SessionInfo,
             summary="Who am I: 200 with the station when signed in (cookie, credential or token), else 401")
    async def session(st: str = Depends(d.need_token)) -> dict:
        return {"ok": True, "station": st}

    @r.delete("/api/session", response_model=m.SignedOut, summary="Sign out: the caller's own station ends (its name is free again; the "
                                        "session cookie is cleared)")
    async def sign_out(request: Request) -> JSONResponse:
        ended = d.auth.end(request)
        resp = JSONResponse({"ok": True, "ended": ended})
        resp.delete_cookie(d.auth.cookie, path="/", httponly=True, samesite="strict", secure=d.auth.tls)
        return resp

    @r.post("/api/viewer/pass", response_model=m.ViewerPass,
            summary="A one-time viewer pass for this dashboard session (cookie + X-Tugswarm-CSRF): set as a "
                    "cookie scoped to /viewer, consumed by the viewer's websocket upgrade, good for "
                    f"{VIEWER_PASS_S:.0f} s. Without one a session cookie opens the viewer as a watcher at "
                    "most; bearer clients need none")
    async def viewer_pass(request: Request, st: str = Depends(d.need_token)) -> JSONResponse:
        p = d.auth.issue_viewer_pass(request)
        if p is None:
            return error(400, "a viewer pass is for a dashboard session (cookie): a bearer client sends its "
                              "credential with the viewer's upgrade instead")
        resp = JSONResponse({"ok": True, "station": st, "expires_s": VIEWER_PASS_S})
        resp.set_cookie(d.auth.pass_cookie, p, max_age=int(VIEWER_PASS_S), httponly=True, samesite="strict",
                        path="/viewer", secure=d.auth.tls)
        return resp

    @r.get("/api/viewer", dependencies=[Depends(d.read_token)], response_model=m.ViewerInfo,
           summary="Where the 3D viewer runs")
    async def viewer(request: Request) -> dict:
        port = viewer_port() if viewer_port is not None else None
        if port is None:
            return {"url": None}
        host = request.headers.get("host") or f"127.0.0.1:{request.url.port}"
        scheme = "https" if d.auth.tls else "http"
        return {"url": f"{scheme}://{host}/viewer/", "embed_url": f"{scheme}://{host}/viewer/embed/",
                "port": request.url.port, "internal_port": port}

    return r
