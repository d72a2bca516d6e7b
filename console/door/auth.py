"""Who is asking: the console's one front door for REST, the SSE stream and the viewer's websocket.

A request is from a *station* when it carries one of these credentials:
  * `Authorization: Bearer <token>` (the operator's token: scripts, curl): the one shared station ``"api"``;
  * `Authorization: Bearer <station credential>`: a named station. `POST /api/session` with the token and
    ``{"station": "<name>", "credential": true}`` signs a station in and answers its credential; the station
    keeps its name while it lives (`IDLE_S` without a request ends it, as does `DELETE /api/session`). A second
    sign-in asking for a name a live station holds is refused (409);
  * the dashboard's session cookie (``tugswarm_session``, HttpOnly, SameSite=Strict; ``__Host-tugswarm_session``
    and `Secure` when served over TLS), made by `POST /api/session` without ``credential``: station
    ``"<name>"`` when one is asked for, else ``"dashboard-<8 hex>"``. A cookie alone commands nothing: every
    mutating request with it must also carry the session's anti-CSRF token (`X-Tugswarm-CSRF`, answered once by
    the sign-in; the dashboard keeps it in its tab's sessionStorage), which a cross-site form, a `text/plain`
    body, or a listener on another port that received the cookie cannot send.
The viewer's websocket cannot carry a header, so a cookie alone does not open it as a station either: the
dashboard first asks `POST /api/viewer/pass` (a mutating cookie request, so with the anti-CSRF token) for a
*viewer pass*, a one-time cookie (``tugswarm_viewer``, Path=/viewer, HttpOnly, SameSite=Strict, 60 s;
``__Secure-tugswarm_viewer`` over TLS) that the upgrade consumes (`viewer_station`). A replayed session cookie
without a fresh pass is at most an anonymous watcher (loopback only).
`X-Tugswarm-Station: <name>` may accompany a credential; it must then name the credential's own station (else
403): a name is never taken from a header. Anything else is anonymous: it may watch from loopback only, and
never changes the mission.

Browsers are kept honest by two more checks: `Host` must name an address the console serves (DNS rebinding),
and a request that carries an `Origin` must come from one of the console's own origins: the same scheme, host
and port, where an origin without a port means its scheme's default (80, 443) (cross-site websocket hijacking,
CSRF with the cookie).
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import math
import re
import secrets
import socket
import threading
import time
from dataclasses import dataclass

from starlette.requests import HTTPConnection

__all__ = [
    "COOKIE",
    "CSRF_HEADER",
    "IDLE_S",
    "SHARED_STATION",
    "STATION_HEADER",
    "STATION_NAME",
    "VIEWER_PASS_COOKIE",
    "VIEWER_PASS_S",
    "Auth",
    "NameTaken",
    "Session",
    "console_hosts",
    "is_loopback",
]

COOKIE = "tugswarm_session"
TLS_COOKIE = "__Host-tugswarm_session"
VIEWER_PASS_COOKIE = "tugswarm_viewer"
TLS_VIEWER_PASS_COOKIE = "__Secure-tugswarm_viewer"   # (__Host- would need Path=/)
#: A viewer pass is good for this long (s), and once.
VIEWER_PASS_S = 60.0
_MAX_PASSES = 64
STATION_HEADER = "x-tugswarm-station"
CSRF_HEADER = "x-tugswarm-csrf"
SHARED_STATION = "api"
STATION_NAME = re.compile(r"^[A-Za-z0-9_-]{1,32}$")
#: A station (session or credential) lives this long without a request (s); the dashboard refreshes its
#: session every minute while it is open, a client with every call.
IDLE_S = 15 * 60.0
MAX_SESSIONS = 256
#: While stations are used, what they are is handed to `on_change` at most this often (s).
PERSIST_EVERY_S = 30.0
_DEFAULT_PORT = {"http": 80, "https": 443}


class NameTaken(Exception):
    """A sign-in asked for a name a live station holds (409), or a reserved one."""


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


def _split_host(h: str) -> tuple[str, str]:
    """'name:port' / '[v6]:port' / 'name' -> (name, port text or '')."""
    h = h.strip().lower()
    if h.startswith("["):
        name, _, rest = h[1:].partition("]")
        return name, rest[1:] if rest.startswith(":") else ""
    if h.count(":") == 1:
        name, _, port = h.partition(":")
        return name, port
    return h, ""


@dataclass
class Session:
    """A live station. `sid`: its cookie value (a dashboard) or ""; `credential`: its bearer credential (an
    API station) or ""; `csrf`: the anti-CSRF token a cookie request must carry."""
    sid: str
    station: str
    created: float
    used: float
    csrf: str = ""
    credential: str = ""
    named: bool = False


class Auth:
    """Credentials, stations and the browser checks. Thread-safe (stations are read from the API's event loop
    and the viewer's relay)."""

    def __init__(self, token: str, *, hosts: set[str] | None = None, ports: set[int] | None = None,
                 loopback_bind: bool = True, clock=time.monotonic, tls: bool = False,
                 idle_s: float = IDLE_S, on_change=None, wall=time.time) -> None:
        """`on_change(export)`: called with `export()` after a station signs in or out, and at most every
        PERSIST_EVERY_S while stations are used (the console keeps it, so a restart keeps the sessions)."""
        self.token = token
        self.hosts = set(hosts) if hosts is not None else {"127.0.0.1", "localhost", "::1", "[::1]"}
        self.ports = set(ports or ())
        self.loopback_bind = loopback_bind
        self.tls = bool(tls)
        self.scheme = "https" if tls else "http"
        self.cookie = TLS_COOKIE if tls else COOKIE
        self.idle_s = float(idle_s)
        self._clock = clock
        self._sessions: dict[str, Session] = {}      # by cookie value
        self._creds: dict[str, Session] = {}         # by bearer credential
        self._names: dict[str, Session] = {}         # by station name
        self._passes: dict[str, tuple[str, float]] = {}   # viewer pass -> (session cookie value, expiry)
        self.pass_cookie = TLS_VIEWER_PASS_COOKIE if tls else VIEWER_PASS_COOKIE
        self._lock = threading.Lock()
        self._on_change = on_change
        self._wall = wall
        self._persisted = -math.inf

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

    def cookie_of(self, conn: HTTPConnection) -> str | None:
        return conn.cookies.get(self.cookie) or None

    def station_of(self, conn: HTTPConnection) -> str | None:
        """The station a request comes from, or None if it carries no valid credential. (The station header
        is checked by `station_problem`: it never names the station.)"""
        s = self._session_of(conn)
        if s is not None:
            return s.station
        cred = self.bearer(conn)
        return SHARED_STATION if cred is not None and self.token_ok(cred) else None

    def _session_of(self, conn: HTTPConnection) -> Session | None:
        cred = self.bearer(conn)
        if cred is not None:
            return self._live(self._creds, cred) if cred and not self.token_ok(cred) else None
        sid = self.cookie_of(conn)
        return self._live(self._sessions, sid) if sid else None

    def issued(self, conn: HTTPConnection) -> bool:
        """The request carries a live issued credential (a station's credential or a session cookie), not the
        token (what a throttled address may still use)."""
        return self._session_of(conn) is not None

    def wrong_bearer(self, conn: HTTPConnection) -> bool:
        """The request offers a bearer credential that is neither the token nor a live station's (a guess, or
        an ended station: counted by the sign-in throttle)."""
        cred = self.bearer(conn)
        return cred is not None and self.station_of(conn) is None

    def credential_problem(self, conn: HTTPConnection) -> str | None:
        """Why a request is not authenticated (None: it is)."""
        cred = self.bearer(conn)
        if cred is not None:
            return None if self.station_of(conn) is not None else \
                "wrong token or ended station credential (sign in again: POST /api/session)"
        if conn.headers.get("authorization"):
            return "missing bearer token (Authorization: Bearer <token>)"
        if self.cookie_of(conn):
            return None if self.station_of(conn) is not None else "session expired: sign in again"
        return "missing bearer token (Authorization: Bearer <token>) or session cookie (POST /api/session)"

    def station_problem(self, conn: HTTPConnection) -> str | None:
        """A request naming a station (X-Tugswarm-Station) it holds no credential of (None: no problem)."""
        name = conn.headers.get(STATION_HEADER)
        if name is None:
            return None
        st = self.station_of(conn)
        if st == name:
            return None
        hint = (f"sign in as that station first (POST /api/session {{\"station\": \"{name[:32]}\"}} answers its "
                f"credential) and send that credential instead of the token")
        if st is None:
            return f"X-Tugswarm-Station {name[:40]!r} without a credential: {hint}"
        return f"X-Tugswarm-Station {name[:40]!r} is not this credential's station ({st}): {hint}"

    def via_cookie(self, conn: HTTPConnection) -> bool:
        return self.bearer(conn) is None and bool(self.cookie_of(conn))

    def csrf_ok(self, conn: HTTPConnection) -> bool:
        """A cookie request carries its session's anti-CSRF token (X-Tugswarm-CSRF)."""
        s = self._session_of(conn)
        got = conn.headers.get(CSRF_HEADER)
        return s is not None and bool(s.csrf) and got is not None and \
            hmac.compare_digest(got.encode(), s.csrf.encode())

    # Viewer passes -----------------------------------------------------------------------------------------
    def issue_viewer_pass(self, conn: HTTPConnection) -> str | None:
        """A one-time viewer pass for the request's dashboard session (None without one). The caller has
        checked the request as a mutating one (Origin and anti-CSRF token)."""
        sid = self.cookie_of(conn) if self.bearer(conn) is None else None
        if not sid or self.session(sid) is None:
            return None
        now = self._clock()
        with self._lock:
            for k in [k for k, (_, exp) in self._passes.items() if exp < now]:
                del self._passes[k]
            if len(self._passes) >= _MAX_PASSES:   # the oldest goes
                del self._passes[min(self._passes, key=lambda k: self._passes[k][1])]
            p = secrets.token_urlsafe(24)
            self._passes[p] = (sid, now + VIEWER_PASS_S)
            return p

    def viewer_station(self, conn: HTTPConnection) -> str | None:
        """The station a viewer upgrade acts as: a bearer credential's (or the token's); a session cookie's
        only beside a live viewer pass of that same session, which this consumes. None: anonymous."""
        if self.bearer(conn) is not None:
            return self.station_of(conn)
        sid = self.cookie_of(conn)
        p = conn.cookies.get(self.pass_cookie)
        if not sid or not p:
            return None
        now = self._clock()
        with self._lock:
            entry = self._passes.pop(p, None)
        if entry is None or entry[1] < now or not hmac.compare_digest(entry[0].encode(), sid.encode()):
            return None
        s = self.session(sid)
        return None if s is None else s.station

    # Stations ----------------------------------------------------------------------------------------------
    def new_session(self, name: str | None = None, *, credential: bool = False,
                    replacing: str | None = None) -> Session:
        """Sign a station in: a dashboard session (a cookie value and an anti-CSRF token) or, with
        `credential`, an API station's bearer credential. `name` (validated by the caller) is refused with
        NameTaken while a live station holds it, unless that station is `replacing` (the caller's own
        session cookie or credential, ended here)."""
        if name is not None and not STATION_NAME.match(name):
            raise ValueError(f"station name {name[:40]!r}: 1 to 32 letters, digits, '-' or '_'")
        if name == SHARED_STATION:
            raise NameTaken(f"station {name!r} is the shared station of the bearer token: ask for another name")
        now = self._clock()
        with self._lock:
            self._expire(now)
            old = None
            if replacing:
                old = self._sessions.get(replacing) or self._creds.get(replacing)
            if name is not None:
                holder = self._names.get(name)
                if holder is not None and holder is not old:
                    idle = now - holder.used
                    raise NameTaken(f"station {name!r} is signed in (idle {idle:.0f} s; it ends after "
                                    f"{self.idle_s:.0f} s idle or when it signs out): choose another name")
            if old is not None:
                self._drop(old)
            if len(self._names) >= MAX_SESSIONS:  # the oldest-used goes
                self._drop(min(self._names.values(), key=lambda s: s.used))
            while True:
                station = name or (("api-" if credential else "dashboard-") + secrets.token_hex(4))
                if station not in self._names:
                    break
            s = Session("" if credential else secrets.token_urlsafe(32), station, now, now,
                        csrf="" if credential else secrets.token_urlsafe(24),
                        credential=("tsc_" + secrets.token_urlsafe(32)) if credential else "",
                        named=name is not None)
            self._add(s)
        self._changed()
        return s

    def _add(self, s: Session) -> None:
        self._names[s.station] = s
        if s.sid:
            self._sessions[s.sid] = s
        if s.credential:
            self._creds[s.credential] = s

    def session(self, sid: str) -> Session | None:
        """The live dashboard session of a cookie value (refreshed), or None."""
        return self._live(self._sessions, sid)

    def own_secret(self, conn: HTTPConnection) -> str | None:
        """The request's own session cookie value or station credential (what a re-sign-in replaces)."""
        s = self._session_of(conn)
        if s is None:
            return None
        return s.credential or s.sid

    def end(self, conn: HTTPConnection) -> str | None:
        """Sign out the request's own station (session or credential); its name is free again."""
        with self._lock:
            cred = self.bearer(conn)
            s = self._creds.get(cred) if cred else self._sessions.get(self.cookie_of(conn) or "")
            if s is None:
                return None
            self._drop(s)
        self._changed()
        return s.station

    def end_session(self, sid: str | None) -> None:
        if sid:
            with self._lock:
                s = self._sessions.get(sid)
                if s is not None:
                    self._drop(s)

    def stations(self) -> list[str]:
        with self._lock:
            self._expire(self._clock())
            return sorted(self._names)

    def _live(self, table: dict[str, Session], key: str) -> Session | None:
        now = self._clock()
        with self._lock:
            s = table.get(key)
            if s is None:
                return None
            if now - s.used > self.idle_s:
                self._drop(s)
                return None
            s.used = now
        if now - self._persisted >= PERSIST_EVERY_S:
            self._changed()
        return s

    # Kept across a restart ------------------------------------------------------------------------------
    def export(self) -> dict:
        """The live stations as the console keeps them (JSON): each one's secrets, name and when (wall clock) it
        was last used, under a digest of the token (restored only beside the same token)."""
        now, wall = self._clock(), self._wall()
        with self._lock:
            self._expire(now)
            rows = [{"sid": x.sid, "credential": x.credential, "csrf": x.csrf, "station": x.station,
                     "named": x.named, "used_wall": wall - (now - x.used)} for x in self._names.values()]
        return {"version": 1, "token_sha256": self._token_digest(), "stations": rows}

    def restore(self, data) -> int:
        """Take back the stations of `export()` made beside this same token and not idle since; returns how many
        (anything unreadable is ignored: the operators sign in again)."""
        if not isinstance(data, dict) or not hmac.compare_digest(str(data.get("token_sha256", "")),
                                                                 self._token_digest()):
            return 0
        now, wall = self._clock(), self._wall()
        n = 0
        with self._lock:
            for r in data.get("stations") or ():
                try:
                    station, used = str(r["station"]), now - (wall - float(r["used_wall"]))
                    sid, cred, csrf = str(r.get("sid") or ""), str(r.get("credential") or ""), str(r.get("csrf") or "")
                except (KeyError, TypeError, ValueError):
                    continue
                if not STATION_NAME.match(station) or station in self._names or not (sid or cred) \
                        or now - used > self.idle_s or len(self._names) >= MAX_SESSIONS:
                    continue
                self._add(Session(sid, station, used, min(used, now), csrf=csrf, credential=cred,
                                  named=bool(r.get("named"))))
                n += 1
        return n

    def keep(self) -> None:
        """Hand the stations to `on_change` now (at shutdown: their last use)."""
        self._changed()

    def _token_digest(self) -> str:
        return hashlib.sha256(b"tugswarm-sessions:" + self.token.encode()).hexdigest()

    def _changed(self) -> None:
        if self._on_change is None:
            return
        self._persisted = self._clock()
        try:
            self._on_change(self.export())
        except Exception:  # keeping them is a convenience: a full disk must not refuse a sign-in
            pass

    def _drop(self, s: Session) -> None:
        if self._names.get(s.station) is s:
            del self._names[s.station]
        if s.sid:
            self._sessions.pop(s.sid, None)
        if s.credential:
            self._creds.pop(s.credential, None)

    def _expire(self, now: float) -> None:
        for s in [s for s in self._names.values() if now - s.used > self.idle_s]:
            self._drop(s)

    # Browser checks ----------------------------------------------------------------------------------------
    def host_ok(self, host_header: str | None) -> bool:
        """Is `Host` an address this console serves? (A rebinding attacker's page sends its own name.)"""
        if not host_header:
            return False
        name, port = _split_host(host_header)
        if port and self.ports and (not port.isdigit() or int(port) not in self.ports):
            return False
        return name in self.hosts or f"[{name}]" in self.hosts

    def origin_ok(self, conn: HTTPConnection) -> bool:
        """No Origin (a non-browser client), or an origin of this console: its scheme, one of its host names,
        and its port, where an origin without a port means the scheme's default port (80/443): a page at
        http://127.0.0.1/ is not the console on :8000."""
        origin = conn.headers.get("origin")
        if origin is None:
            return True
        scheme, sep, rest = origin.strip().partition("://")
        scheme = scheme.lower()
        if not sep or scheme != self.scheme:
            return False
        name, port = _split_host(rest.split("/", 1)[0])
        if port and not port.isdigit():
            return False
        p = int(port) if port else _DEFAULT_PORT[scheme]
        served = set(self.ports)
        server = conn.scope.get("server")
        if not served and server is not None and server[1] is not None:
            served = {int(server[1])}     # the port this request arrived on
        if p not in served:
            return False
        return name in self.hosts or f"[{name}]" in self.hosts

    def may_watch(self, conn: HTTPConnection) -> bool:
        """Anonymous clients may watch from loopback only."""
        client = conn.client
        return client is not None and is_loopback(client.host)
