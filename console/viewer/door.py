"""The guard on viser's internal port (issue 18, item 6): only connections the front door relays get in.

viser 1.1.1 runs its own websockets server on a loopback port and checks nothing: any local process (or a page
in a local browser) could open websockets there, beyond the front door's caps, each costing viser a client
state. `ViserDoor(server)` finds the `websockets.asyncio.server.Server` viser started (the one whose socket is
bound to `server.get_port()`; viser keeps no public handle on it, so it is looked up once among the live
objects) and wraps its `process_request`, which websockets calls with every request before any handshake
answer and before viser's handler runs:

  * a request must carry `door=<ticket>`, a one-time ticket from `issue()` (the front door asks for one per relay,
    authenticated or watcher, console/door/relay.py), unspent and younger than `ttl_s`: else HTTP 403, and
    viser never sees the connection (no client state, no scene sent);
  * at most `max_connections` connections at once (those in their opening handshake included): 503 beyond;
  * the opening handshake must complete within `open_timeout_s` (2 s; websockets' default is 10 s), so idle TCP
    connections are cut quickly.
Plain HTTP requests (viser's own copy of its static client page, the same bytes the front door serves at
/viewer/) pass, under the same cap: the page holds nothing of the mission; its websocket needs the ticket.
`stats()` counts what was admitted and refused.
"""

from __future__ import annotations

import gc
import secrets
import threading
import time
from urllib.parse import parse_qs, urlsplit

from websockets.asyncio.server import Server

from .sessions_conn import _ticket_of

__all__ = ["DoorError", "ViserDoor", "guard_scene"]


class DoorError(RuntimeError):
    pass


def _find_server(port: int) -> Server:
    for o in gc.get_objects():
        if isinstance(o, Server):
            try:
                socks = o.server.sockets
            except Exception:
                continue
            if any(s.getsockname()[1] == port for s in socks):
                return o
    raise DoorError(f"viser's websockets server on port {port} not found (a viser upgrade?): the internal port "
                    f"cannot be guarded")


def _door_of(path: str) -> str | None:
    try:
        vals = parse_qs(urlsplit(path).query).get("door") or []
    except ValueError:
        return None
    return vals[0] if len(vals) == 1 and vals[0] else None


class ViserDoor:
    def __init__(self, server, *, max_connections: int = 40, ttl_s: float = 10.0, open_timeout_s: float = 2.0,
                 max_tickets: int = 1000, also=None) -> None:
        """`also(path) -> bool`: another proof the front door sent the request (LiveScene: an unspent station
        ticket, `ticket=`, which the scene redeems when the client connects)."""
        self.port = int(server.get_port())
        self.max_connections = int(max_connections)
        self.ttl_s = float(ttl_s)
        self.max_tickets = int(max_tickets)
        self._tickets: dict[str, float] = {}
        self._lock = threading.Lock()
        self.admitted = 0
        self.refused = {"no_ticket": 0, "full": 0}
        ws = _find_server(self.port)
        self._ws = ws
        inner = ws.process_request

        def process_request(connection, request):
            if len(ws.handlers) > self.max_connections:
                self.refused["full"] += 1
                return connection.respond(503, "too many viewer connections\n")
            if request.headers.get("Upgrade", "").lower() != "websocket":
                return inner(connection, request) if inner is not None else None   # viser's static client page
            if not self._take(_door_of(request.path)) and not (also is not None and also(request.path)):
                self.refused["no_ticket"] += 1
                return connection.respond(403, "open the viewer through the console: /viewer/ on the API port\n")
            self.admitted += 1
            return inner(connection, request) if inner is not None else None

        ws.process_request = process_request
        ws.open_timeout = float(open_timeout_s)

    def issue(self) -> str:
        """A one-time ticket for one relayed connection (the front door's checks passed)."""
        t = secrets.token_urlsafe(18)
        now = time.monotonic()
        with self._lock:
            if len(self._tickets) >= self.max_tickets:
                for k in [k for k, exp in self._tickets.items() if exp < now] or list(self._tickets)[: self.max_tickets // 2]:
                    del self._tickets[k]
            self._tickets[t] = now + self.ttl_s
        return t

    def _take(self, ticket: str | None) -> bool:
        if not ticket:
            return False
        with self._lock:
            exp = self._tickets.pop(ticket, None)
        return exp is not None and exp >= time.monotonic()

    def connections(self) -> int:
        """Connections open at the internal port now (those in their handshake included)."""
        return len(self._ws.handlers)

    def stats(self) -> dict:
        return {"admitted": self.admitted, "refused": dict(self.refused), "open": self.connections(),
                "max_connections": self.max_connections}


def guard_scene(scene) -> ViserDoor:
    """The door for a LiveScene's server: a `door=` ticket, or an unspent station ticket of the scene."""
    def station_ticket(path: str) -> bool:
        t = _ticket_of(path)
        if not t:
            return False
        with scene._lock:
            entry = scene._tickets.get(t)
        return entry is not None and entry[1] >= time.monotonic()

    return ViserDoor(scene.server, also=station_ticket)
