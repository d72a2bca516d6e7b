"""Sign-in (the dashboard's session cookie), who am I, sign-out; where the 3D viewer runs."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse

from .. import models as m
from ..auth import COOKIE
from ..deps import ApiDeps, Unauthorized

__all__ = ["session_router"]


def session_router(d: ApiDeps, viewer_port=None) -> APIRouter:
    r = APIRouter(tags=["session"])

    @r.post("/api/session", summary="Sign in with the token (Authorization: Bearer): sets the dashboard's "
                                      "session cookie (HttpOnly, SameSite=Strict); the session is a station")
    async def sign_in(request: Request) -> JSONResponse:
        cred = d.auth.bearer(request)
        if not d.auth.token_ok(cred):
            raise Unauthorized("wrong token" if cred else "missing bearer token (Authorization: Bearer <token>)")
        d.auth.end_session(request.cookies.get(COOKIE))
        s = d.auth.new_session()
        r = JSONResponse({"ok": True, "station": s.station})
        r.set_cookie(COOKIE, s.sid, httponly=True, samesite="strict", path="/")
        return r

    @r.get("/api/session", response_model=m.SessionInfo,
             summary="Who am I: 200 with the station when signed in (cookie or token), else 401")
    async def session(st: str = Depends(d.need_token)) -> dict:
        return {"ok": True, "station": st}

    @r.delete("/api/session", summary="Sign out (the session cookie is cleared)")
    async def sign_out(request: Request) -> JSONResponse:
        d.auth.end_session(request.cookies.get(COOKIE))
        r = JSONResponse({"ok": True})
        r.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict")
        return r

    @r.get("/api/viewer", dependencies=[Depends(d.read_token)], summary="Where the 3D viewer runs")
    async def viewer(request: Request) -> dict:
        port = viewer_port() if viewer_port is not None else None
        if port is None:
            return {"url": None}
        host = request.headers.get("host") or f"127.0.0.1:{request.url.port}"
        return {"url": f"http://{host}/viewer/", "embed_url": f"http://{host}/viewer/embed/", "port": request.url.port,
                "internal_port": port}

    return r
