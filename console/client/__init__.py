"""Clients of a running console.

    client.py   Console / AsyncConsole: a typed Python client over httpx (fields from console.api.models),
                `stream()` iterates the state stream
    ctl.py      `tugswarm ctl`: state, watch, goal --wait, hold, estop, arm, tugs, recordings, command take
"""

from .client import DEFAULT_URL, AsyncConsole, Console, ConsoleError, OnStation

__all__ = ["Console", "AsyncConsole", "ConsoleError", "OnStation", "DEFAULT_URL"]
