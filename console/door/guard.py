"""Limits enforced before any work is done: the ASGI front door and uvicorn's connection timeouts.

`FrontDoor` wraps the API app (HTTP and websocket):
  * `Host` must be an address the console serves (DNS rebinding: a hostile page on another name cannot read the
    loopback API), else 400 / a refused upgrade; a websocket whose `Origin` is not the console's is refused;
  * a request naming a station (`X-Tugswarm-Station`) must hold that station's credential (403);
  * every mutating request (POST/PUT/PATCH/DELETE under /api) carries a valid credential, checked on the headers
    before one byte of the body is read (401 at once: a 1 GB body from nobody costs nothing); with the session
    cookie, an `Origin` other than the console's own (scheme, host, port: no port means 80/443) is refused
    (403), and so is a request without the session's anti-CSRF header `X-Tugswarm-CSRF` (403);
  * wrong bearer credentials are counted per client address (`SignInThrottle`): beyond 10 a minute the address
    is in exponential back-off (429 with Retry-After; the e-stop never is) and the alarm list says so;
  * authority comes before rates: a command path from a station while another is in command is answered 409
    here (no bucket charged, nothing queued for the loop); then every station has its own token bucket for
    mutating requests (429 beyond it); the e-stop, and its reset by the station in command, are never limited;
  * bodies are limited to `max_body` bytes while they are read (413, also for chunked bodies);
  * at most `max_streams` server-sent-event streams and `max_websockets` websockets at once (503 beyond).
`GuardedH11Protocol` closes a connection whose request headers do not arrive within `header_timeout_s`
(slowloris); uvicorn's keep-alive timeout closes idle ones.
"""

from __future__ import annotations

import asyncio
import json
import re
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from starlette.requests import HTTPConnection
from uvicorn.protocols.http.h11_impl import H11Protocol

from .auth import Auth
from .throttle import SignInThrottle

if TYPE_CHECKING:
    from fastapi import FastAPI

__all__ = ["MAX_BODY", "FrontDoor", "GuardedH11Protocol", "TokenBucket"]

MAX_BODY = 64 * 1024
_MUTATING = {"POST", "PUT", "PATCH", "DELETE"}
_ESTOP, _ESTOP_RESET = "/api/estop", "/api/estop/reset"   # never rate limited (the reset: by the one in command)
#: Mutating paths that need command authority (the loop's rule; the rest need only a credential: the e-stop,
#: sign-in/out, take command, acknowledging alarms, a replay in one's own viewer).
_COMMAND_PATH = re.compile(r"^/api/(goal|hold|estop/reset|gains|sim/reset|placement/.+|regrasp/.+|tugs(/.*)?"
                           r"|arm|disarm|estimates/reset|recordings/.+)$")


class TokenBucket:
    def __init__(self, rate: float, burst: float, clock=time.monotonic) -> None:
        self.rate, self.burst, self.clock = float(rate), float(burst), clock
        self.level = float(burst)
        self.t = clock()

    def full(self) -> bool:
        return self.level + (self.clock() - self.t) * self.rate >= self.burst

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
                 command_burst: float = 100.0, max_streams: int = 32, max_websockets: int = 16,
                 command_holder: Callable[[], str | None] | None = None,
                 throttle: SignInThrottle | None = None) -> None:
        self.app = app
        self.auth = auth
        self.max_body = int(max_body)
        self.command_rate, self.command_burst = float(command_rate), float(command_burst)
        self.buckets: dict[str, TokenBucket] = {}     # per station
        self.command_holder = command_holder
        self.throttle = throttle if throttle is not None else SignInThrottle()
        self.max_streams = int(max_streams)
        self.max_websockets = int(max_websockets)
        self.streams = 0
        self.websockets = 0
        self.stats = {"bad_host": 0, "unauthenticated": 0, "cross_origin": 0, "too_large": 0, "rate_limited": 0,
                      "too_many_streams": 0, "too_many_websockets": 0, "csrf": 0, "wrong_station": 0,
                      "wrong_credential": 0, "throttled": 0, "not_in_command": 0}

    def bucket(self, station: str) -> TokenBucket:
        b = self.buckets.get(station)
        if b is None:
            if len(self.buckets) > 1024:   # stations come and go: forget the full (idle) buckets
                for k in [k for k, v in self.buckets.items() if v.full()]:
                    del self.buckets[k]
            b = self.buckets[station] = TokenBucket(self.command_rate, self.command_burst)
        return b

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
            if not self.auth.origin_ok(conn):
                self.stats["cross_origin"] += 1
                return await send({"type": "websocket.close", "code": 1008})
            if self.auth.station_problem(conn) is not None:
                self.stats["wrong_station"] += 1
                return await send({"type": "websocket.close", "code": 1008})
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
        if path.startswith("/api"):
            refusal = self._check(conn, path, method)
            if refusal is not None:
                return await _json(send, *refusal)
        length = conn.headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_body):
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

    def _check(self, conn: HTTPConnection, path: str, method: str) -> tuple | None:
        """The refusal (status, reason[, headers]) of an /api request, or None: credential, station, browser
        checks, authority, then the station's rate bucket (in that order: a refusal charges no bucket)."""
        auth = self.auth
        addr = conn.client.host if conn.client is not None else "?"
        if auth.bearer(conn) is not None:
            wait = self.throttle.retry_after(addr)
            # In back-off the token is not even checked (guessing goes no faster); issued credentials still work,
            # and so does the e-stop.
            if wait > 0 and not (method == "POST" and path == _ESTOP) and not auth.issued(conn):
                self.stats["throttled"] += 1
                self.throttle.failed(addr)      # hammering on doubles the wait
                secs = max(1, int(self.throttle.retry_after(addr) + 0.999))
                return (429, f"too many failed sign-ins from {addr}: retry in {secs} s", [(b"retry-after",
                                                                                          str(secs).encode())])
            if auth.wrong_bearer(conn):
                self.stats["wrong_credential"] += 1
                self.throttle.failed(addr)
                if method in _MUTATING:
                    self.stats["unauthenticated"] += 1
                    return (401, auth.credential_problem(conn) or "wrong credential", [(b"www-authenticate",
                                                                                        b"Bearer")])
        problem = auth.station_problem(conn)
        if problem is not None:
            self.stats["wrong_station"] += 1
            return (403, problem)
        if method not in _MUTATING:
            return None
        problem = auth.credential_problem(conn)
        if problem is not None:
            self.stats["unauthenticated"] += 1
            return (401, problem, [(b"www-authenticate", b"Bearer")])
        if auth.via_cookie(conn):
            if not auth.origin_ok(conn):
                self.stats["cross_origin"] += 1
                return (403, "cross-origin request refused (Origin is not this console)")
            if not auth.csrf_ok(conn):
                self.stats["csrf"] += 1
                return (403, "missing or wrong anti-CSRF token (X-Tugswarm-CSRF): the session cookie alone "
                             "commands nothing; sign in again from the console's dashboard")
        station = auth.station_of(conn) or "?"
        holder = self.command_holder() if self.command_holder is not None else None
        if holder is not None and holder != station and _COMMAND_PATH.match(path):
            self.stats["not_in_command"] += 1
            return (409, f"station {holder} is in command: take command first (POST /api/command/take)")
        if path == _ESTOP or (path == _ESTOP_RESET and holder == station):
            return None
        if not self.bucket(station).take():
            self.stats["rate_limited"] += 1
            return (429, f"too many commands from {station}: at most {self.command_rate:g} per second "
                         f"(the e-stop is never limited)", [(b"retry-after", b"1")])
        return None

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
