"""The viewer's front door: viser's client page and websocket served through the API's port, after the checks.

viser (`console.viewer.LiveScene`) listens on an internal loopback port and checks nothing itself. This router
serves, on the API app:

  * GET `/viewer` -> 307 to `/viewer/`; GET `/viewer/`: viser's client page, the `index.html` of the installed
    viser package's client build (one self-contained page; it opens its websocket at the page URL with one
    trailing slash stripped, so at `/viewer`). Same-origin framing only (the dashboard embeds it).
  * GET `/viewer/embed/`: the same page for a viewer inside another page (its websocket opens at
    `/viewer/embed`, relayed with `embed=1` upstream: the scene starts that client with its panel minimized).
    A browser loading `/viewer/` into a frame (`Sec-Fetch-Dest: iframe`, e.g. the dashboard's) is sent there
    (307), so an embedding page needs no flag of its own.
  * websocket `/viewer` and `/viewer/`: the upgrade is refused (closed 1008 before accepting, i.e. HTTP 403)
    unless `auth.origin_ok(ws)` (no Origin, or one of the console's own) and the caller has a station
    (`auth.viewer_station(ws)`: Bearer header, or session cookie with a one-time viewer pass) or may watch anonymously (`auth.may_watch(ws)`:
    loopback). Then it connects upstream to `ws://127.0.0.1:<internal>/` (with `?ticket=<one-time ticket>` from
    `scene.issue_ticket(station)` for an authenticated caller, none for a watcher), accepts the browser with
    the same `viser-v<version>` subprotocol it offered (viser closes 1002 otherwise), and relays binary frames
    both ways until either side closes, then closes the other. Frames from the browser are bounded
    (`max_message_bytes`, closed 1009 beyond), upstream frames by `max_upstream_bytes`; at most
    `max_clients` relays at once (1013 beyond); a browser's messages are paced to `max_messages_per_s` (200).

`auth` is anything with `origin_ok(conn) -> bool`, `viewer_station(conn) -> str | None` and
`may_watch(conn) -> bool`
(`console.door.auth.Auth`); `scene` anything with `port` and `issue_ticket(station) -> str` (a LiveScene).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import importlib.util
from pathlib import Path
from typing import Any

import websockets
from fastapi import APIRouter, Request, WebSocket
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from starlette.websockets import WebSocketDisconnect, WebSocketState
from websockets.typing import Subprotocol

from .guard import TokenBucket

__all__ = ["viewer_router", "viser_client_page"]   # and VISER_SUBPROTOCOL (module __getattr__: imports viser)

@functools.cache
def _subprotocol() -> str:
    # viser is imported when the viewer is first used, not with the front door: a console without a viewer
    # (serve --no-viewer) starts without it (a fifth of its start-up).
    import viser

    return f"viser-v{viser.__version__}"


def __getattr__(name: str) -> Any:
    if name == "VISER_SUBPROTOCOL":   # the subprotocol viser's client offers and its server requires (versions match)
        return _subprotocol()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

_PAGE_HEADERS = {
    "Cache-Control": "no-cache",
    "X-Frame-Options": "SAMEORIGIN",               # only the console's own dashboard may frame the viewer
    "Content-Security-Policy": "frame-ancestors 'self'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
}


def viser_client_page() -> bytes:
    """The installed viser package's client page (its client build's index.html), read from disk."""
    spec = importlib.util.find_spec("viser")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("viser is not installed; reinstall tugswarm")
    p = Path(next(iter(spec.submodule_search_locations))).resolve() / "client" / "build" / "index.html"
    try:
        return p.read_bytes()
    except OSError as e:
        raise RuntimeError(f"viser's client build is missing ({p}: {e.strerror or e}); reinstall viser") from None


def viewer_router(scene, auth, *, prefix: str = "/viewer", max_message_bytes: int = 1 << 20,
                  max_upstream_bytes: int = 64 << 20, max_clients: int = 32,
                  upstream_host: str = "127.0.0.1", max_messages_per_s: float = 200.0) -> APIRouter:
    """The `/viewer` routes (page and websocket relay) for `scene` behind `auth` (see the module doc)."""
    r = APIRouter()
    page: dict[str, bytes] = {}
    active = {"n": 0}

    @r.get(prefix, include_in_schema=False)
    async def viewer_redirect() -> Response:
        return RedirectResponse(prefix + "/", status_code=307)

    @r.get(prefix + "/", include_in_schema=False)
    async def viewer_page(request: Request) -> Response:
        if request.headers.get("sec-fetch-dest") in ("iframe", "frame"):
            q = request.url.query
            return RedirectResponse(prefix + "/embed/" + (f"?{q}" if q else ""), status_code=307,
                                    headers={"Cache-Control": "no-cache", "Vary": "Sec-Fetch-Dest"})
        return await _page()

    @r.get(prefix + "/embed/", include_in_schema=False)
    async def viewer_page_embedded() -> Response:
        return await _page()

    async def _page() -> Response:
        if "html" not in page:
            page["html"] = await asyncio.to_thread(viser_client_page)
        return HTMLResponse(page["html"], headers=_PAGE_HEADERS | {"Vary": "Sec-Fetch-Dest"})

    async def relay_embedded(ws: WebSocket) -> None:
        await relay(ws, embedded=True)

    async def relay(ws: WebSocket, embedded: bool = False) -> None:
        # Checks on the upgrade request, before anything is accepted (a close now is an HTTP 403).
        if not auth.origin_ok(ws):
            await ws.close(code=1008, reason="origin not allowed")
            return
        station = auth.viewer_station(ws)
        if station is None and not auth.may_watch(ws):
            await ws.close(code=1008, reason="sign in to open the viewer (a dashboard session: open it from "
                                             "the dashboard, which asks for a viewer pass)")
            return
        offered = list(ws.scope.get("subprotocols") or ())
        proto = _subprotocol()
        if proto not in offered:
            await ws.close(code=1002, reason=f"the viewer speaks {proto}")
            return
        if active["n"] >= max_clients:
            await ws.close(code=1013, reason="too many viewer connections")
            return
        active["n"] += 1
        try:
            door = getattr(scene, "door", None)   # viser's internal port admits only what this relay sends
            params = ([] if door is None else [f"door={door.issue()}"]) + \
                ([] if station is None else [f"ticket={scene.issue_ticket(station)}"]) + \
                (["embed=1"] if embedded else [])
            query = ("?" + "&".join(params)) if params else ""
            try:
                up = await websockets.connect(f"ws://{upstream_host}:{scene.port}/{query}",
                                              subprotocols=[Subprotocol(proto)],
                                              max_size=max_upstream_bytes, compression=None, open_timeout=10,
                                              ping_interval=None)
            except (TimeoutError, OSError, websockets.InvalidHandshake):
                await ws.close(code=1011, reason="the viewer is not running")
                return
            try:
                await ws.accept(subprotocol=proto)
                await _pump(ws, up, max_message_bytes, max_messages_per_s)
            finally:
                with contextlib.suppress(Exception):
                    await up.close()
                if ws.application_state != WebSocketState.DISCONNECTED \
                        and ws.client_state != WebSocketState.DISCONNECTED:
                    with contextlib.suppress(Exception):
                        await ws.close(code=1000)
        finally:
            active["n"] -= 1

    r.add_api_websocket_route(prefix, relay)
    r.add_api_websocket_route(prefix + "/", relay)
    r.add_api_websocket_route(prefix + "/embed", relay_embedded)
    r.add_api_websocket_route(prefix + "/embed/", relay_embedded)
    return r


async def _pump(ws: WebSocket, up, max_bytes: int, max_rate: float = 200.0) -> None:
    """Relay frames both ways until either side closes (then the caller closes the other)."""

    async def down() -> None:  # viser -> browser
        async for msg in up:
            if isinstance(msg, bytes):
                await ws.send_bytes(msg)
            else:
                await ws.send_text(msg)

    bucket = TokenBucket(max_rate, max_rate)

    async def upward() -> None:  # browser -> viser
        while True:
            # A browser sends a few dozen messages a second (camera, gizmo drags, GUI); a flood is slowed to
            # `max_rate`, never dropped (a dropped drag end would lose the drag): its socket fills, not our CPU.
            while not bucket.take():
                await asyncio.sleep(1.0 / max_rate)
            m = await ws.receive()
            if m["type"] == "websocket.disconnect":
                return
            data = m.get("bytes")
            if data is None:
                data = m.get("text")
            if data is None:
                continue
            if len(data) > max_bytes:
                await ws.close(code=1009, reason="message too big")
                return
            await up.send(data)

    tasks = [asyncio.ensure_future(down()), asyncio.ensure_future(upward())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, websockets.ConnectionClosed,
                                     RuntimeError, Exception):
                await t
