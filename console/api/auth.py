"""Who is asking: the console's one front door for REST, the SSE stream and the viewer's websocket.

A request is from a *station* when it carries the operator's credential:
  * `Authorization: Bearer <token>` (API clients, scripts, `websockets` clients): station ``"api"``, or
    ``"api-<name>"`` with the header ``X-Tugswarm-Station: <name>``;
  * the dashboard's session cookie (``tugswarm_session``, HttpOnly, SameSite=Strict), made by
    ``POST /api/session`` from the token: station ``"dashboard-<8 hex>"``. The viewer opened by that browser
    sends the same cookie, so a dashboard and its embedded viewer are one station.
Anything else is anonymous: it may watch from loopback only, and never changes the mission.

Browsers are kept honest by two more checks: `Host` must name an address the console serves (DNS rebinding),
and a request that carries an `Origin` must come from one of the console's own origins (cross-site websocket
hijacking, CSRF with the cookie).
"""

from __future__ import annotations

import hmac
import ipaddress
import re
import secrets
import socket
import threading
import time
from dataclasses import dataclass

from starlette.requests import HTTPConnection

__all__ = ["COOKIE", "STATION_HEADER", "Auth", "Session", "is_loopback", "console_hosts"]

COOKIE = "tugswarm_session"
STATION_HEADER = "x-tugswarm-station"
_NAME = re.compile(r"^[A-Za-z0-9_-]{1,32}$")
#: A session lives this long without use (s); a signed-in dashboard refreshes it with every request.
SESSION_IDLE_S = 12 * 3600.0
MAX_SESSIONS = 256


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def console_hosts(bind_host: str, extra: tuple[str, ...] = ()) -> set[str]:
    """The host names a browser may use for this console: loopback names always, the bound address, and with
    a wildcard bind (0.0.0.0, ::) this machine's names (more can be added with --allow-host)."""
    hosts = {"127.0.0.1", "localhost", "::1", "[::1]"}
    b = bind_host.strip("[]")
    hosts.add(b)
    if ":" in b:
        hosts.add(f"[{b}]")
    if b in ("0.0.0.0", "::"):
        try:
            name = socket.gethostname()
            hosts.add(name)
            hosts.add(socket.getfqdn())
            for info in socket.getaddrinfo(name, None):
                hosts.add(str(info[4][0]))   # (an IPv4/IPv6 sockaddr: the address is a str)
        except OSError:
            pass
        # The address of the default route's interface (connecting a UDP socket sends nothing).
        for fam, probe in ((socket.AF_INET, ("10.255.255.255", 1)), (socket.AF_INET6, ("fd00::1", 1))):
            try:
                with socket.socket(fam, socket.SOCK_DGRAM) as u:
                    u.connect(probe)
                    ip = u.getsockname()[0]
                    hosts.add(ip if fam == socket.AF_INET else f"[{ip}]")
            except OSError:
                pass
    hosts.update(h.strip() for h in extra if h.strip())
    return hosts


@dataclass
class Session:
    sid: str
    station: str
    created: float
    used: float


class Auth:
    """Credentials, sessions and the browser checks. Thread-safe (sessions are read from the API's event loop
    and the viewer's relay)."""

    def __init__(self, token: str, *, hosts: set[str] | None = None, ports: set[int] | None = None,
                 loopback_bind: bool = True, clock=time.monotonic) -> None:
        self.token = token
        self.hosts = set(hosts) if hosts is not None else {"127.0.0.1", "localhost", "::1", "[::1]"}
        self.ports = set(ports or ())
        self.loopback_bind = loopback_bind
        self._clock = clock
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()

    # Credentials -------------------------------------------------------------------------------------------
    def token_ok(self, candidate: str | None) -> bool:
        return candidate is not None and hmac.compare_digest(candidate.encode(), self.token.encode())

    def bearer(self, conn: HTTPConnection) -> str | None:
        """The bearer credential of the request (None if there is none)."""
        h = conn.headers.get("authorization")
        if not h:
            return None
        scheme, _, cred = h.partition(" ")
        return cred.strip() if scheme.lower() == "bearer" else None

    def station_of(self, conn: HTTPConnection) -> str | None:
        """The station a request comes from, or None if it carries no valid credential."""
        cred = self.bearer(conn)
        if cred is not None:
            if not self.token_ok(cred):
                return None
            name = conn.headers.get(STATION_HEADER)
            return f"api-{name}" if name and _NAME.match(name) else "api"
        sid = conn.cookies.get(COOKIE)
        if sid:
            s = self.session(sid)
            if s is not None:
                return s.station
        return None

    def credential_problem(self, conn: HTTPConnection) -> str | None:
        """Why a request is not authenticated (None: it is)."""
        cred = self.bearer(conn)
        if cred is not None:
            return None if self.token_ok(cred) else "wrong token"
        if conn.headers.get("authorization"):
            return "missing bearer token (Authorization: Bearer <token>)"
        sid = conn.cookies.get(COOKIE)
        if sid:
            return None if self.session(sid) is not None else "session expired: sign in again"
        return "missing bearer token (Authorization: Bearer <token>) or session cookie (POST /api/session)"

    def via_cookie(self, conn: HTTPConnection) -> bool:
        return self.bearer(conn) is None and bool(conn.cookies.get(COOKIE))

    # Sessions ----------------------------------------------------------------------------------------------
    def new_session(self) -> Session:
        now = self._clock()
        with self._lock:
            self._expire(now)
            if len(self._sessions) >= MAX_SESSIONS:  # the oldest-used goes
                oldest = min(self._sessions.values(), key=lambda s: s.used)
                del self._sessions[oldest.sid]
            sid = secrets.token_urlsafe(32)
            s = Session(sid, "dashboard-" + secrets.token_hex(4), now, now)
            self._sessions[sid] = s
            return s

    def session(self, sid: str) -> Session | None:
        now = self._clock()
        with self._lock:
            s = self._sessions.get(sid)
            if s is None:
                return None
            if now - s.used > SESSION_IDLE_S:
                del self._sessions[sid]
                return None
            s.used = now
            return s

    def end_session(self, sid: str | None) -> None:
        if sid:
            with self._lock:
                self._sessions.pop(sid, None)

    def _expire(self, now: float) -> None:
        for sid in [k for k, s in self._sessions.items() if now - s.used > SESSION_IDLE_S]:
            del self._sessions[sid]

    # Browser checks ----------------------------------------------------------------------------------------
    def host_ok(self, host_header: str | None) -> bool:
        """Is `Host` an address this console serves? (A rebinding attacker's page sends its own name.)"""
        if not host_header:
            return False
        h = host_header.strip().lower()
        if h.startswith("["):
            name, _, rest = h[1:].partition("]")
            port = rest[1:] if rest.startswith(":") else ""
            name = name
        elif h.count(":") == 1:
            name, _, port = h.partition(":")
        else:
            name, port = h, ""
        if port and self.ports and (not port.isdigit() or int(port) not in self.ports):
            return False
        return name in self.hosts or f"[{name}]" in self.hosts

    def origin_ok(self, conn: HTTPConnection) -> bool:
        """No Origin (a non-browser client), or an origin of this console: same host names and ports."""
        origin = conn.headers.get("origin")
        if origin is None:
            return True
        if origin == "null":
            return False
        scheme, sep, rest = origin.partition("://")
        if not sep or scheme.lower() not in ("http", "https"):
            return False
        return self.host_ok(rest.split("/", 1)[0])

    def may_watch(self, conn: HTTPConnection) -> bool:
        """Anonymous clients may watch from loopback only."""
        client = conn.client
        return client is not None and is_loopback(client.host)
