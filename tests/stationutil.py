"""Signed-in stations for tests: `POST /api/session` with the token, then the station's own credential."""

from __future__ import annotations

import httpx
from serverutil import TOKEN


def sign_in(base: str, name: str | None = None, *, token: str = TOKEN, **kw) -> httpx.Response:
    body = {"credential": True} | ({} if name is None else {"station": name})
    return httpx.post(base + "/api/session", json=body, headers={"Authorization": f"Bearer {token}"}, **kw)


def station_headers(base: str, name: str, **kw) -> dict[str, str]:
    """The headers of station `name` (signed in now; 409 if a live station holds the name)."""
    r = sign_in(base, name, **kw)
    assert r.status_code == 200, r.text
    assert r.json()["station"] == name
    return {"Authorization": f"Bearer {r.json()['credential']}"}


def station_client(base: str, name: str, **kw) -> httpx.Client:
    """An httpx client of station `name` with its own credential."""
    return httpx.Client(base_url=base, headers=station_headers(base, name), timeout=kw.pop("timeout", 10), **kw)


def dashboard_session(base: str, name: str | None = None, *, token: str = TOKEN) -> tuple[dict, str, str]:
    """A dashboard-style sign-in: (cookie jar, the session's anti-CSRF token, its station)."""
    r = httpx.post(base + "/api/session", json={} if name is None else {"station": name},
                   headers={"Authorization": f"Bearer {token}"})
    assert r.status_code == 200, r.text
    return {"tugswarm_session": r.cookies["tugswarm_session"]}, r.json()["csrf"], r.json()["station"]
