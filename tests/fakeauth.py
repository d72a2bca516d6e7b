"""A stand-in for console.auth.Auth (the contract's three methods; a cookie needs no viewer pass here) for the viewer's tests: Bearer tokens or a
session cookie map to stations; Origin must be absent or one of `origins`; anonymous watching on loopback."""

from __future__ import annotations

import ipaddress

COOKIE = "tugswarm_session"


class FakeAuth:
    def __init__(self, tokens: dict[str, str] | None = None, *, cookies: dict[str, str] | None = None,
                 origins: set[str] = frozenset(), watch_loopback: bool = True) -> None:
        self.tokens = dict(tokens or {})     # bearer token -> station
        self.cookies = dict(cookies or {})   # session cookie value -> station
        self.origins = set(origins)
        self.watch_loopback = watch_loopback

    def station_of(self, conn) -> str | None:
        h = conn.headers.get("authorization", "")
        if h.lower().startswith("bearer "):
            return self.tokens.get(h[7:].strip())
        c = conn.cookies.get(COOKIE)
        return None if c is None else self.cookies.get(c)

    def viewer_station(self, conn) -> str | None:
        return self.station_of(conn)

    def origin_ok(self, conn) -> bool:
        o = conn.headers.get("origin")
        return o is None or o in self.origins

    def may_watch(self, conn) -> bool:
        host = conn.client.host if conn.client is not None else ""
        try:
            return self.watch_loopback and ipaddress.ip_address(host).is_loopback
        except ValueError:
            return False
