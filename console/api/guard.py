"""Limits enforced before any work is done: the ASGI front door and uvicorn's connection timeouts.

`FrontDoor` wraps the API app (HTTP and websocket):
  * `Host` must be an address the console serves (DNS rebinding: a hostile page on another name cannot read the
    loopback API), else 400 / a refused upgrade;
  * every mutating request (POST/PUT/PATCH/DELETE under /api) carries a valid credential, checked on the headers
    before one byte of the body is read (401 at once: a 1 GB body from nobody costs nothing); with the session
    cookie, an `Origin` of another site is refused (403);
  * bodies are limited to `max_body` bytes while they are read (413, also for chunked bodies);
  * mutating commands other than the e-stop share a token bucket (429 beyond it); the e-stop is never limited;
  * at most `max_streams` server-sent-event streams and `max_websockets` websockets at once (503 beyond).
`GuardedH11Protocol` closes a connection whose request headers do not arrive within `header_timeout_s`
(slowloris); uvicorn's keep-alive timeout closes idle ones.
"""

from __future__ import annotations

import asyncio
import json
import time
from typing import TYPE_CHECKING

from starlette.requests import HTTPConnection
from uvicorn.protocols.http.h11_impl import H11Protocol

from .auth import Auth

if TYPE_CHECKING:
    from fastapi import FastAPI

__all__ = ["FrontDoor", "GuardedH11Protocol", "TokenBucket", "MAX_BODY"]

MAX_BODY = 64 * 1024
_MUTATING = {"POST", "PUT", "PATCH", "DELETE"}
_UNLIMITED = {"/api/estop"}  # never rate limited: the e-stop always wins


class TokenBucket:
    def __init__(self, rate: float, burst: float, clock=time.monotonic) -> None:
        self.rate, self.burst, self.clock = float(rate), float(burst), clock
        self.level = float(burst)
        self.t = clock()

    def take(self) -> bool:
        now = self.clock()
        self.level = min(self.burst, self.level + (now - self.t) * self.rate)
        self.t = now
        if self.level >= 1.0:
            self.level -= 1.0
            return True
        return False


async def _json(send, status: int, reason: str, headers: list | None = None) -> None:
    body = json.dumps({"error": reason}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")] + (headers or [])})
    await send({"type": "http.response.body", "body": body})


class FrontDoor:
    """ASGI middleware; see the module docstring. `stats` counts what it turned away."""

    api: FastAPI   # set by create_app: the FastAPI app inside (routes, OpenAPI)

    def __init__(self, app, auth: Auth, *, max_body: int = MAX_BODY, command_rate: float = 50.0,
                 command_burst: float = 100.0, max_streams: int = 32, max_websockets: int = 16) -> None:
        self.app = app
        self.auth = auth
        self.max_body = int(max_body)
        self.bucket = TokenBucket(command_rate, command_burst)
        self.max_streams = int(max_streams)
        self.max_websockets = int(max_websockets)
        self.streams = 0
        self.websockets = 0
        self.stats = {"bad_host": 0, "unauthenticated": 0, "cross_origin": 0, "too_large": 0, "rate_limited": 0,
                      "too_many_streams": 0, "too_many_websockets": 0}

    async def __call__(self, scope, receive, send):
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            return await self.app(scope, receive, send)

        conn = HTTPConnection(scope)
        if not self.auth.host_ok(conn.headers.get("host")):
            self.stats["bad_host"] += 1
            host = (conn.headers.get("host") or "")[:80]
            if kind == "websocket":
                return await send({"type": "websocket.close", "code": 1008})
            return await _json(send, 400, f"Host {host!r} is not an address this console serves")
        if kind == "websocket":
            if self.websockets >= self.max_websockets:
                self.stats["too_many_websockets"] += 1
                return await send({"type": "websocket.close", "code": 1013})
            self.websockets += 1
            try:
                return await self.app(scope, receive, send)
            finally:
                self.websockets -= 1
        path = scope.get("path", "")
        method = scope.get("method", "GET")
        if method in _MUTATING and path.startswith("/api"):
            problem = self.auth.credential_problem(conn)
            if problem is not None:
                self.stats["unauthenticated"] += 1
                return await _json(send, 401, problem, [(b"www-authenticate", b"Bearer")])
            if self.auth.via_cookie(conn) and not self.auth.origin_ok(conn):
                self.stats["cross_origin"] += 1
                return await _json(send, 403, "cross-origin request refused (Origin is not this console)")
            if path not in _UNLIMITED and not self.bucket.take():
                self.stats["rate_limited"] += 1
                return await _json(send, 429, f"too many commands: at most {self.bucket.rate:g} per second "
                                              f"(the e-stop is never limited)", [(b"retry-after", b"1")])
        length = conn.headers.get("content-length")
        if length is not None:
            if not length.isdigit() or int(length) > self.max_body:
                self.stats["too_large"] += 1
                return await _json(send, 413, f"body too large: at most {self.max_body} bytes")
        if path == "/api/stream":
            if self.streams >= self.max_streams:
                self.stats["too_many_streams"] += 1
                return await _json(send, 503, f"too many state streams open (at most {self.max_streams})")
            self.streams += 1
            try:
                return await self.app(scope, receive, send)
            finally:
                self.streams -= 1
        return await self._limited(scope, receive, send)

    async def _limited(self, scope, receive, send):
        seen = 0
        started = replied = False
        limit = self.max_body

        async def recv():
            nonlocal seen, replied
            if replied:
                return {"type": "http.disconnect"}
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > limit:  # answer now and let the app see a disconnect: nothing more is read
                    replied = True
                    self.stats["too_large"] += 1
                    if not started:
                        await _json(send, 413, f"body too large: at most {limit} bytes")
                    return {"type": "http.disconnect"}
            return msg

        async def snd(msg):
            nonlocal started
            if replied:
                return
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, recv, snd)
        except Exception:
            if not replied:  # the app's own error; after a 413 its complaint about the disconnect is expected
                raise


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a deadline for a request's headers (a slowloris client is disconnected)."""

    header_timeout_s = 10.0
    _header_timer: asyncio.TimerHandle | None   # (unset until connection_made arms it)

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._arm_header_timer()

    def _arm_header_timer(self) -> None:
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._header_deadline)

    def _upgraded(self) -> bool:
        # A websocket upgrade hands the transport to another protocol: its lifetime is no longer ours to time.
        return self.transport.get_protocol() is not self

    def _header_deadline(self) -> None:
        self._header_timer = None
        cycle = self.cycle
        if self._upgraded() or self.transport.is_closing():
            return
        if cycle is None or cycle.response_complete:
            self.transport.close()

    def handle_events(self) -> None:
        before = self.cycle
        super().handle_events()
        if (self.cycle is not before or self._upgraded()) and self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing() and not self._upgraded():
            if self._header_timer is not None:
                self._header_timer.cancel()
            self._arm_header_timer()

    def connection_lost(self, exc) -> None:
        timer = getattr(self, "_header_timer", None)   # (none if the connection never armed one)
        if timer is not None:
            timer.cancel()
            self._header_timer = None
        super().connection_lost(exc)
