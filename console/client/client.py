"""A typed Python client for the console's REST API: `Console` (sync, on the standard library's http.client:
console.client.transport) and `AsyncConsole` (asyncio, on httpx).

    from console.client import Console
    with Console("http://127.0.0.1:8000", station="tow") as c:     # token: $TUGSWARM_TOKEN (or token=, token_file=,
        c.take_command()                                            # or the token serve keeps); url: $TUGSWARM_URL
        c.goal(20, 5, heading=90, wait=True)  # on station, or ConsoleError if refused / e-stopped / timed out
        print(c.state().pose, c.state().heading)

Units: metres, seconds, newtons. Angles: the API's fields (`pose`, `goal`: radians; `psi_deg`: degrees) are the
math angle, counter-clockwise from +x (east); `State.heading` and `goal(heading=...)` are compass headings
(degrees clockwise from north, 090 = east), what an operator reads.

With `station`, the client signs that station in at its first call (`POST /api/session` with the token and
`{"station": name, "credential": true}`) and sends the station's credential from then on (signing in again
once if the station ended while idle); `close()` signs it out, so the name is free again. A name a live station
holds is refused (ConsoleError 409). Without `station`, calls carry the token: the one shared station `api`.

Answers are parsed into the models of `console.api_models` (the API's own response models), so attribute names
are the API's field names. Every failure is a `ConsoleError` with `.status` (the HTTP status, or None when the
console could not be reached or a wait ended without an HTTP error) and `.error` (the API's `error` text).
"""

from __future__ import annotations

import math
import ssl
import time
from collections.abc import AsyncIterator, Iterator, Sequence
from typing import TYPE_CHECKING, Any

import console.client.calls as calls  # (not `from . import`: the package imports this module lazily)
from engine.heading import pose_text

from .calls import Call
from .config import DEFAULT_URL, STATION_HEADER, ConsoleError, default_url, resolve_client_token
from .config import check_station as _check_station
from .transport import HTTP, Response, TransportError

if TYPE_CHECKING:  # the models load with the first answer (console.client.calls); httpx with AsyncConsole
    import httpx

    from console.api.models import (
        AckResult,
        Alarms,
        ArmResult,
        CommandInfo,
        EstimatesResult,
        EStopResult,
        History,
        HoldResult,
        Plan,
        RecordingInfo,
        RouteInfo,
        SessionInfo,
        State,
        Tug,
    )

__all__ = [
    "DEFAULT_URL",
    "STATION_HEADER",
    "AsyncConsole",
    "Console",
    "ConsoleError",
    "OnStation",
    "default_url",
    "resolve_client_token",
]


class OnStation:
    """When is a goal reached: position within `position_m`, heading within `heading_deg`, speed below
    `speed_m_s` and turn rate below `rate_deg_s`, with the reference at the goal (the trajectory finished)."""

    def __init__(self, position_m: float = 0.25, heading_deg: float = 3.0, speed_m_s: float = 0.05,
                 rate_deg_s: float = 1.0) -> None:
        self.position_m, self.heading_deg = position_m, heading_deg
        self.speed_m_s, self.rate_deg_s = speed_m_s, rate_deg_s

    def errors(self, s: State, goal: Sequence[float]) -> tuple[float, float]:
        """(distance m, heading error deg) from the pose to the goal."""
        return s.distance_to(goal[0], goal[1]), abs(math.degrees(_wrap(s.pose[2] - goal[2])))

    def reached(self, s: State, goal: Sequence[float]) -> bool:
        d, h = self.errors(s, goal)
        ref = math.hypot(s.pose_desired[0] - goal[0], s.pose_desired[1] - goal[1])
        return (d <= self.position_m and h <= self.heading_deg and s.speed <= self.speed_m_s
                and abs(math.degrees(s.velocity[2])) <= self.rate_deg_s and ref <= 1e-3
                and abs(_wrap(s.pose_desired[2] - goal[2])) <= 1e-3)


def _tls(url: str) -> ssl.SSLContext | bool:
    """AsyncConsole's `verify`. https: verify against certifi's CAs (httpx's default). Plain http needs no CA
    bundle (loading it is slow): a context that trusts nobody, so a TLS request from it fails closed."""
    return True if url.lower().startswith("https:") else ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _same_goal(a, b) -> bool:
    return a is not None and b is not None and abs(a[0] - b[0]) < 1e-6 and abs(a[1] - b[1]) < 1e-6 and \
        abs(_wrap(a[2] - b[2])) < 1e-6


def _last_event(s: State, *kinds: str) -> str | None:
    for e in reversed(s.events):
        if e.kind in kinds:
            return e.message
    return None


def _wait_verdict(s: State, goal, plan: Plan, criteria: OnStation) -> ConsoleError | bool:
    """True: on station; False: keep waiting; a ConsoleError: the wait is over without reaching it."""
    g = pose_text(*goal)
    if s.estop:
        why = _last_event(s, "estop") or "E-STOP latched"
        return ConsoleError(None, f"e-stopped on the way to {g}: {why}", kind="estop")
    if s.mode == "safe":
        alarm = next((a for a in s.alarms if a.startswith("SAFE")), "safe state")
        return ConsoleError(None, f"safe state on the way to {g}: {alarm}", kind="safe")
    # "on_station": the console's own verdict that this goal is reached (the criteria below, checked there too).
    if not _same_goal(s.goal, goal) or s.mode not in ("track", "regulate", "on_station"):
        why = _last_event(s, "goal", "hold", "reset") or f"mode {s.mode}"
        return ConsoleError(None, f"goal {g} was replaced: {why}", kind="superseded")
    return criteria.reached(s, goal)


def _error_from(r: httpx.Response | Response) -> ConsoleError:
    try:
        body = r.json()
    except ValueError:
        body = None
    if isinstance(body, dict) and isinstance(body.get("error"), str):
        msg = body["error"]
    else:
        text = (r.text or "").strip()
        msg = text.splitlines()[0][:300] if text else (r.reason_phrase or f"HTTP {r.status_code}")
    return ConsoleError(r.status_code, msg, body=body)


def _headers(token: str | None) -> dict[str, str]:
    h = {"Accept": "application/json"}
    if token:
        h["Authorization"] = f"Bearer {token}"
    return h


def _parse_sse(lines) -> Iterator[Any]:
    """Server-sent events -> the JSON of each `data:` event."""
    sse = calls.SSE()
    for line in lines:
        if (d := sse.feed(line)) is not None:
            yield d
    if (d := sse.end()) is not None:
        yield d


class _Base:
    def __init__(self, url: str | None = None, *, token: str | None = None, token_file=None,
                 station: str | None = None, timeout: float = 10.0) -> None:
        _check_station(station)
        self.url = (url or default_url()).rstrip("/")
        self.token = resolve_client_token(token, token_file)
        self.station = station
        self.timeout = timeout
        self._headers = _headers(self.token)
        self._cred: str | None = None      # the station's credential once signed in

    def _sign_in_args(self) -> dict:
        if not self.token:
            raise ConsoleError(None, f"station {self.station}: signing in needs the token ($TUGSWARM_TOKEN, "
                                     f"token=, token_file= or the token serve keeps)", kind="token")
        return {"headers": {"Authorization": f"Bearer {self.token}"},
                "json": {"station": self.station, "credential": True}}

    def _signed_in(self, r: httpx.Response | Response) -> None:
        if r.status_code >= 400:
            raise _error_from(r)
        self._cred = r.json()["credential"]

    def _auth_header(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self._cred}"} if self._cred else {}

    def _unreachable(self, e: BaseException) -> ConsoleError:
        return ConsoleError(None, f"cannot reach the console at {self.url}: {type(e).__name__}: {e}".rstrip(": "),
                            kind="unreachable")

    @staticmethod
    def _wait_timeout(plan: Plan, timeout: float | None) -> float:
        return float(timeout) if timeout is not None else plan.duration_s + 60.0


class Console(_Base):
    """Synchronous client. `url` of the console (default $TUGSWARM_URL, else DEFAULT_URL); token from `token`,
    $TUGSWARM_TOKEN, `token_file` or the token serve keeps; `station`: this client's station, signed in with
    its own credential (see the module doc)."""

    def __init__(self, url: str | None = None, *, token: str | None = None, token_file=None,
                 station: str | None = None, timeout: float = 10.0) -> None:
        super().__init__(url, token=token, token_file=token_file, station=station, timeout=timeout)
        self._http = HTTP(self.url, headers=self._headers, timeout=timeout)   # https: verified (tls_context)

    def close(self) -> None:
        """Sign the station out (its name is free again) and close the connection."""
        if self._cred:
            try:
                self._http.delete("/api/session", headers=self._auth_header())
            except TransportError:
                pass
            self._cred = None
        self._http.close()

    def sign_in(self) -> None:
        """Sign this client's station in (done by the first call; again after the station ended)."""
        try:
            self._signed_in(self._http.post("/api/session", **self._sign_in_args()))
        except TransportError as e:
            raise self._unreachable(e.cause) from None

    def __enter__(self) -> Console:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _request(self, method: str, path: str, **kw) -> Response:
        if self.station is not None and self._cred is None:
            self.sign_in()
        try:
            r = self._http.request(method, path, headers=self._auth_header(), **kw)
            if r.status_code == 401 and self._cred:      # the station ended (idle): sign in again, once
                self._cred = None
                self.sign_in()
                r = self._http.request(method, path, headers=self._auth_header(), **kw)
        except TransportError as e:
            raise self._unreachable(e.cause) from None
        return r

    def _call(self, method: str, path: str, **kw) -> Any:
        r = self._request(method, path, **kw)
        if r.status_code >= 400:
            raise _error_from(r)
        return r.json()

    def _send(self, c: Call) -> Any:
        return c.parse(self._call(c.method, c.path, **c.kwargs()))

    # Reads ---------------------------------------------------------------------------------------------
    def state(self) -> State:
        """GET /api/state (503 with the reason while the loop is stalled)."""
        return self._send(calls.state())

    def tugs(self) -> list[Tug]:
        return self._send(calls.tugs())

    def command(self) -> CommandInfo:
        """Which station is in command, and `you` (this client's station)."""
        return self._send(calls.command())

    def session(self) -> SessionInfo:
        return self._send(calls.session())

    def recordings(self) -> list[RecordingInfo]:
        return self._send(calls.recordings())

    def alarms(self) -> Alarms:
        """GET /api/alarms: the active list and the history."""
        return self._send(calls.alarms())

    def ack_alarms(self, ids: list[int] | None = None) -> AckResult:
        """POST /api/alarms/ack: these alarms (None: all); recorded with this client's station."""
        return self._send(calls.ack_alarms(ids))

    def reset_estimates(self) -> EstimatesResult:
        """POST /api/estimates/reset: the drag estimates back to the scenario's drag_initial."""
        return self._send(calls.reset_estimates())

    def history(self, seconds: float = 600.0) -> History:
        """GET /api/history: the charts' signals of the last `seconds` (at most 600)."""
        return self._send(calls.history(seconds))

    def stream(self, hz: float = 10.0) -> Iterator[State]:
        """GET /api/stream: the state, `hz` times a second (while stalled: the last state at 1 Hz, with
        watchdog.ok false). Ends when the console closes the stream."""
        if self.station is not None and self._cred is None:
            self.sign_in()
        try:
            with self._http.stream("GET", "/api/stream", params={"hz": hz},
                                   headers={"Accept": "text/event-stream"} | self._auth_header(),
                                   read_timeout=max(5.0, 3.0 / hz)) as r:
                if r.status_code >= 400:
                    raise _error_from(r)
                for d in _parse_sse(r.iter_lines()):
                    yield calls.parse_state(d)
        except TransportError as e:
            raise self._unreachable(e.cause) from None

    # Commands -------------------------------------------------------------------------------------------
    def take_command(self) -> CommandInfo:
        return self._send(calls.take_command())

    def goal(self, x: float, y: float, psi_deg: float = 0.0, *, heading: float | None = None,
             regulate: bool = False, wait: bool = False, timeout: float | None = None,
             on_station: OnStation | None = None, poll_s: float = 0.1) -> Plan:
        """POST /api/goal to (x, y) m, world frame, with the heading as the API's math angle `psi_deg` (degrees,
        counter-clockwise from +x) or as a compass `heading` (degrees clockwise from north: 090 is east, psi 0).
        With `wait`, return only once on station (see `OnStation`); a refusal (422 with the
        reason, 409 e-stop latched / another station in command), an e-stop, a replaced goal or `timeout`
        (default: the plan's duration + 60 s) raise ConsoleError."""
        plan = self._send(calls.goal(x, y, psi_deg, regulate, heading))
        if wait:
            self.wait_on_station(plan, timeout=timeout, on_station=on_station, poll_s=poll_s)
        return plan

    def wait_on_station(self, plan: Plan, *, timeout: float | None = None, on_station: OnStation | None = None,
                        poll_s: float = 0.1) -> State:
        goal = tuple(plan.goal)
        crit = on_station or OnStation()
        end = time.monotonic() + self._wait_timeout(plan, timeout)
        while True:
            s = self.state()
            v = _wait_verdict(s, goal, plan, crit)
            if isinstance(v, ConsoleError):
                raise v
            if v:
                return s
            if time.monotonic() >= end:
                d, h = crit.errors(s, goal)
                raise ConsoleError(None, f"timed out: not on station after {self._wait_timeout(plan, timeout):g} s "
                                         f"({d:.2f} m, {h:.1f} deg, {s.speed:.2f} m/s from it)", kind="timeout")
            time.sleep(poll_s)

    def hold(self) -> HoldResult:
        return self._send(calls.hold())

    # Routes (POST /api/route ...) -------------------------------------------------------------------------
    def route(self, waypoints: Sequence[dict] | None = None, *, name: str | None = None) -> RouteInfo:
        """Load a route (waypoints: dicts x, y, psi_deg, speed_mps?, hold_s?), checked whole first (ConsoleError
        422 naming the failing leg); without waypoints, the route's state (GET /api/route)."""
        return self._send(calls.route(waypoints, name))

    def route_control(self, action: str) -> RouteInfo:
        """`pause`, `resume`, `skip` or `abort` the route under way."""
        return self._send(calls.route_control(action))

    def route_plan(self, x: float, y: float, psi_deg: float = 0.0) -> dict:
        """POST /api/route/plan: a route proposed around the no-go zones (nothing moves)."""
        return self._send(calls.route_plan(x, y, psi_deg))

    def estop(self, reset: bool = False) -> EStopResult:
        """POST /api/estop (any signed-in station, always): zero thrust next tick, latched; `reset`: release
        it (the station in command), then hold."""
        return self._send(calls.estop(reset))

    def arm(self) -> ArmResult:
        return self._send(calls.arm())

    def disarm(self, force: bool = False) -> ArmResult:
        return self._send(calls.disarm(force))


class AsyncConsole(_Base):
    """The same client for asyncio: every method is a coroutine, `stream()` an async iterator."""

    def __init__(self, url: str | None = None, *, token: str | None = None, token_file=None,
                 station: str | None = None, timeout: float = 10.0) -> None:
        super().__init__(url, token=token, token_file=token_file, station=station, timeout=timeout)
        import httpx  # here: the sync client (and so `tugswarm ctl`) starts without it

        self._httpx = httpx
        self._http = httpx.AsyncClient(base_url=self.url, headers=self._headers, timeout=timeout,
                                       verify=_tls(self.url))

    async def aclose(self) -> None:
        if self._cred:
            try:
                await self._http.delete("/api/session", headers=self._auth_header())
            except self._httpx.TransportError:
                pass
            self._cred = None
        await self._http.aclose()

    async def sign_in(self) -> None:
        try:
            self._signed_in(await self._http.post("/api/session", **self._sign_in_args()))
        except self._httpx.TransportError as e:
            raise self._unreachable(e) from None

    async def __aenter__(self) -> AsyncConsole:
        return self

    async def __aexit__(self, *exc) -> None:
        await self.aclose()

    async def _call(self, method: str, path: str, **kw) -> Any:
        if self.station is not None and self._cred is None:
            await self.sign_in()
        try:
            r = await self._http.request(method, path, headers=self._auth_header(), **kw)
            if r.status_code == 401 and self._cred:      # the station ended (idle): sign in again, once
                self._cred = None
                await self.sign_in()
                r = await self._http.request(method, path, headers=self._auth_header(), **kw)
        except self._httpx.TransportError as e:
            raise self._unreachable(e) from None
        if r.status_code >= 400:
            raise _error_from(r)
        return r.json()

    async def _send(self, c: Call) -> Any:
        return c.parse(await self._call(c.method, c.path, **c.kwargs()))

    async def state(self) -> State:
        return await self._send(calls.state())

    async def tugs(self) -> list[Tug]:
        return await self._send(calls.tugs())

    async def command(self) -> CommandInfo:
        return await self._send(calls.command())

    async def session(self) -> SessionInfo:
        return await self._send(calls.session())

    async def recordings(self) -> list[RecordingInfo]:
        return await self._send(calls.recordings())

    async def alarms(self) -> Alarms:
        return await self._send(calls.alarms())

    async def ack_alarms(self, ids: list[int] | None = None) -> AckResult:
        return await self._send(calls.ack_alarms(ids))

    async def reset_estimates(self) -> EstimatesResult:
        return await self._send(calls.reset_estimates())

    async def history(self, seconds: float = 600.0) -> History:
        return await self._send(calls.history(seconds))

    async def stream(self, hz: float = 10.0) -> AsyncIterator[State]:
        if self.station is not None and self._cred is None:
            await self.sign_in()
        try:
            async with self._http.stream("GET", "/api/stream", params={"hz": hz},
                                         headers={"Accept": "text/event-stream"} | self._auth_header(),
                                         timeout=self._httpx.Timeout(self.timeout, read=max(5.0, 3.0 / hz))) as r:
                if r.status_code >= 400:
                    await r.aread()
                    raise _error_from(r)
                sse = calls.SSE()
                async for line in r.aiter_lines():
                    if (d := sse.feed(line)) is not None:
                        yield calls.parse_state(d)
        except self._httpx.TransportError as e:
            raise self._unreachable(e) from None

    async def take_command(self) -> CommandInfo:
        return await self._send(calls.take_command())

    async def goal(self, x: float, y: float, psi_deg: float = 0.0, *, heading: float | None = None,
                   regulate: bool = False, wait: bool = False, timeout: float | None = None,
                   on_station: OnStation | None = None, poll_s: float = 0.1) -> Plan:
        """As Console.goal."""
        plan = await self._send(calls.goal(x, y, psi_deg, regulate, heading))
        if wait:
            await self.wait_on_station(plan, timeout=timeout, on_station=on_station, poll_s=poll_s)
        return plan

    async def wait_on_station(self, plan: Plan, *, timeout: float | None = None,
                              on_station: OnStation | None = None, poll_s: float = 0.1) -> State:
        import asyncio  # here, not at the top: `ctl` (the sync client) starts without it

        goal = tuple(plan.goal)
        crit = on_station or OnStation()
        limit = self._wait_timeout(plan, timeout)
        end = time.monotonic() + limit
        while True:
            s = await self.state()
            v = _wait_verdict(s, goal, plan, crit)
            if isinstance(v, ConsoleError):
                raise v
            if v:
                return s
            if time.monotonic() >= end:
                d, h = crit.errors(s, goal)
                raise ConsoleError(None, f"timed out: not on station after {limit:g} s "
                                         f"({d:.2f} m, {h:.1f} deg, {s.speed:.2f} m/s from it)", kind="timeout")
            await asyncio.sleep(poll_s)

    async def route(self, waypoints: Sequence[dict] | None = None, *, name: str | None = None) -> RouteInfo:
        return await self._send(calls.route(waypoints, name))

    async def route_control(self, action: str) -> RouteInfo:
        return await self._send(calls.route_control(action))

    async def route_plan(self, x: float, y: float, psi_deg: float = 0.0) -> dict:
        return await self._send(calls.route_plan(x, y, psi_deg))

    async def hold(self) -> HoldResult:
        return await self._send(calls.hold())

    async def estop(self, reset: bool = False) -> EStopResult:
        return await self._send(calls.estop(reset))

    async def arm(self) -> ArmResult:
        return await self._send(calls.arm())

    async def disarm(self, force: bool = False) -> ArmResult:
        return await self._send(calls.disarm(force))
