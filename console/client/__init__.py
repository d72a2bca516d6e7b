"""Clients of a running console.

    config.py   the console's URL, the bearer token, the station header, ConsoleError (no httpx, no models)
    calls.py    the API's calls, each written once (method, path, body, the model of its answer), and the
                server-sent events' parser: what Console and AsyncConsole both send
    client.py   Console / AsyncConsole: a typed Python client (fields from console.api.models), `stream()`
                iterates the state stream
    transport.py  Console's HTTP/1.1 on the standard library (http.client): ctl starts without httpx
    ctl.py      `tugswarm ctl`: state, watch, goal --wait, hold, estop, arm, tugs, recordings, command take

The names below are loaded when first used (`from console.client import Console` works as ever), so `tugswarm
ctl --help` and a bad argument answer before the client and the API's models are imported.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .config import DEFAULT_URL, ConsoleError

if TYPE_CHECKING:
    from .client import AsyncConsole, Console, OnStation

__all__ = ["DEFAULT_URL", "AsyncConsole", "Console", "ConsoleError", "OnStation"]


def __getattr__(name: str) -> Any:
    if name in ("Console", "AsyncConsole", "OnStation"):
        from . import client

        return getattr(client, name)
    raise AttributeError(f"module 'console.client' has no attribute {name!r}")
