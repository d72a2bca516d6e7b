"""The one way commands come into the loop from outside its thread: the REST API (and so `ctl` and the typed
client) and the 3D viewer both submit through a `CommandGateway`, so one policy decides for every path.

In order, for every command:
  1. the e-stop first: `EStop` is never refused here, whatever else holds (the loop applies it within one tick,
     and a stalled loop's watchdog has put the live fleet in its safe state already);
  2. a stalled or stopped loop (the watchdog's verdict, console/loop/watchdog.py) refuses everything else, 503
     with the watchdog's reason: nothing is queued for a loop that is not ticking;
  3. the loop's queue, where command authority, the e-stop latch and coalescing are decided on the loop thread
     (console/loop/authority.py).
The credential and the rate are checked by each front door before a command is made (a bearer token or session
cookie for HTTP, the viewer's pass on its websocket), since what they check differs by transport.
"""

from __future__ import annotations

from concurrent.futures import Future
from typing import Any

from .commands import Command, EStop, Refused

__all__ = ["CommandGateway"]


class CommandGateway:
    """`submit(cmd)` -> the loop's Future for it, or an already-failed Future (`Refused`) when the loop is stalled.
    `watchdog` may be set after construction (serve starts it once the loop runs)."""

    def __init__(self, loop: Any, watchdog: Any = None) -> None:
        self.loop = loop
        self.watchdog = watchdog

    def refusal(self, cmd: Command) -> Refused | None:
        """Why `cmd` is refused before it reaches the loop (None: it goes in)."""
        if isinstance(cmd, EStop) or self.watchdog is None:
            return None
        ws = self.watchdog.status()
        return None if ws.ok else Refused(503, ws.reason or "control loop stalled")

    def submit(self, cmd: Command) -> Future:
        why = self.refusal(cmd)
        if why is None:
            return self.loop.submit(cmd)
        fut: Future = Future()
        fut.set_exception(why)
        return fut
