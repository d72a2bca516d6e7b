"""Stations and the viewer's door: /api/session, /api/viewer/pass, GET /api/viewer."""

from __future__ import annotations

from pydantic import ConfigDict, Field

from .base import ApiModel

__all__ = ["SessionInfo", "SignIn", "SignedIn", "SignedOut", "ViewerInfo", "ViewerPass"]


class SessionInfo(ApiModel):
    ok: bool
    station: str | None = None


class ViewerPass(ApiModel):
    ok: bool
    station: str
    expires_s: float = Field(..., description="the pass (a cookie scoped to /viewer) is good once, this long")


class SignIn(ApiModel):
    """POST /api/session's body (optional): the station's name, and whether to answer a bearer credential (an
    API client) instead of setting the dashboard's session cookie."""
    model_config = ConfigDict(extra="forbid", strict=True, defer_build=True)
    station: str | None = Field(None, pattern=r"^[A-Za-z0-9_-]{1,32}$", description="the station's name (1-32 letters, digits, '-', '_'); "
                                                  "409 while a live station holds it; default: a fresh name")
    credential: bool = Field(False, description="answer a station credential (Authorization: Bearer <it>) "
                                                "instead of setting the session cookie")


class SignedIn(ApiModel):
    ok: bool
    station: str
    csrf: str | None = Field(None, description="the session's anti-CSRF token: send it as X-Tugswarm-CSRF "
                                               "with every mutating cookie request (dashboard sessions)")
    credential: str | None = Field(None, description="the station's bearer credential (credential: true)")
    idle_s: float = Field(..., description="the station ends after this long without a request")


class SignedOut(ApiModel):
    """DELETE /api/session."""
    ok: bool
    ended: str | bool | None = Field(None, description="the station that ended (None: the caller had none)")


class ViewerInfo(ApiModel):
    """GET /api/viewer: where the 3D viewer runs (url None: no viewer)."""
    url: str | None
    embed_url: str | None = None
    port: int | None = None
    internal_port: int | None = Field(None, description="viser's loopback port (only the front door reaches it)")
