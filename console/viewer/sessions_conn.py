"""The one place that reads viser's internals: a client's upgrade request, its close, the broadcast buffer's
cursors (viser 1.1.1 has no public API for them). Any failure answers None or False: the client is then an
anonymous watcher (fail closed)."""

from __future__ import annotations

import asyncio
from urllib.parse import parse_qs, urlsplit

_CLOSING: set = set()   # closes of refused connections under way (asyncio.Task)

__all__: list[str] = []


def _connection(server, client_id: int):
    """The websockets `ServerConnection` of a viewer client, or None.

    viser 1.1.1 exposes no public way to read a client's upgrade request (path, headers) or to close one client:
    the only place is the connection its internal `WebsockServer` keeps per live client
    (`_live_connections[client_id]`). Kept in this one function (and its two users below) so that a viser
    upgrade breaks one place; any failure returns None, which makes the client an anonymous watcher (fail
    closed)."""
    try:
        return server._websock_server._live_connections[client_id]
    except Exception:
        return None


def _request_path(server, client_id: int) -> str | None:
    """The request path (with query) of a viewer client's websocket upgrade, or None."""
    try:
        path = _connection(server, client_id).request.path
    except Exception:
        return None
    return path if isinstance(path, str) else None


def _browser_bypass(server, client_id: int) -> bool:
    """A browser straight at viser's internal port (it sent an `Origin`; the front door's relay sends none):
    a page of any site could read the mission there, so such clients are closed. True if it was closed."""
    conn = _connection(server, client_id)
    try:
        if conn is None or conn.request.headers.get("Origin") is None:
            return False
        loop = conn.loop  # viser's event loop (this callback may run in its thread pool)
        coro = conn.close(1008, "open the viewer through the console: /viewer/ on the API port")
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            task = asyncio.ensure_future(coro)
            _CLOSING.add(task)                  # held until done: the event loop keeps only a weak reference
            task.add_done_callback(_CLOSING.discard)
        else:
            asyncio.run_coroutine_threadsafe(coro, loop)
        return True
    except Exception:
        return False


def _broadcast_buffer(server):
    return getattr(getattr(server, "_websock_server", None), "_broadcast_buffer", None)


def _broadcast_backlog_end(server) -> int | None:
    """The id of the last message in viser's broadcast buffer now (None if viser's internals changed)."""
    buf = _broadcast_buffer(server)
    counter = getattr(buf, "message_counter", None)
    return None if counter is None else int(counter) - 1


def _broadcast_cursor(server, client_id: int) -> int | None:
    """The id of the last broadcast message viser has sent to this client (None if unknown)."""
    cursors = getattr(_broadcast_buffer(server), "generator_cursors", None)
    try:
        value = cursors.get(client_id) if cursors is not None else None
    except Exception:
        return None
    return None if value is None else int(value)


def _embedded_of(path: str | None) -> bool:
    """Did the front door say this client is embedded in the dashboard (`embed=1` on the upstream path)?"""
    if not path:
        return False
    try:
        return parse_qs(urlsplit(path).query).get("embed") == ["1"]
    except ValueError:
        return False


def _ticket_of(path: str | None) -> str | None:
    if not path:
        return None
    try:
        vals = parse_qs(urlsplit(path).query).get("ticket") or []
    except ValueError:
        return None
    return vals[0] if len(vals) == 1 and vals[0] else None
