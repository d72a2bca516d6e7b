"""What every route depends on: who is asking (station, credential), and running a command through the loop.

One `ApiDeps` per application, built by `create_app` and handed to each router factory in `routes/`.
"""

from __future__ import annotations

import asyncio
import threading
import time
from concurrent.futures import Future as ConcurrentFuture
from dataclasses import dataclass, field
from typing import Any

from fastapi import Depends, Request
from fastapi.responses import JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from console.door.auth import Auth
from console.loop.commands import Refused, SuggestPlacement
from console.loop.gateway import CommandGateway

__all__ = ["ApiDeps", "Unauthorized", "bearer", "error"]

#: Declared for the OpenAPI's security scheme; `Auth` does the checking.
bearer = HTTPBearer(auto_error=False)


class Unauthorized(Exception):
    """401 with `WWW-Authenticate: Bearer` (the app's exception handler)."""


def error(status: int, reason: str, **extra) -> JSONResponse:
    """Every error is a JSON body `{"error": reason, ...}`."""
    return JSONResponse({"error": reason, **extra}, status_code=status)


#: The 504 of slow work the loop started that did not finish within slow_command_timeout_s, by command: the tugs'
#: COMMAND_ACKs (arming, accepting back), or a layout design that goes on and is shown when done.
SLOW_WORK_LATE: dict[type | None, str] = {
    None: "the tugs did not answer in time (see /api/state for their last ACK)",
    SuggestPlacement: "the layout suggestion is still being designed: it shows as the proposal of GET "
                      "/api/placement (and /api/state) when done",
}


@dataclass
class ApiDeps:
    loop: Any
    auth: Auth
    require_token_for_reads: bool = False
    watchdog: Any = None
    command_timeout_s: float = 2.0
    slow_command_timeout_s: float = 10.0
    #: The one way in for commands (REST and the viewer): built from loop and watchdog unless given; its watchdog
    #: is the one `watch()` reports.
    gateway: Any = None
    #: Set when the server shuts down (app.state.streams_stopping): open state streams end at once.
    stopping: threading.Event = field(default_factory=threading.Event)

    def __post_init__(self) -> None:
        if self.gateway is None:
            self.gateway = CommandGateway(self.loop, self.watchdog)

    def station(self, request: Request) -> str:
        st = self.auth.station_of(request)
        if st is None:
            raise Unauthorized(self.auth.credential_problem(request) or "not signed in")
        return st

    async def need_token(self, request: Request,
                         cred: HTTPAuthorizationCredentials | None = Depends(bearer)) -> str:
        """The caller's station; 401 without a credential (async: no threadpool hop)."""
        return self.station(request)

    async def read_token(self, request: Request,
                         cred: HTTPAuthorizationCredentials | None = Depends(bearer)) -> None:
        """Reads need the credential only when the console is served beyond loopback."""
        if self.require_token_for_reads:
            self.station(request)

    async def run(self, cmd) -> Any:
        """Submit `cmd` through the command gateway and await its answer (given after the snapshot showing its
        effect). A stalled loop refuses everything but the e-stop, which the watchdog's fail-safe honours anyway."""
        fut = self.gateway.submit(cmd)   # the viewer's policy too (console/loop/gateway.py): refused when stalled
        try:
            res = await asyncio.wait_for(asyncio.wrap_future(fut), self.command_timeout_s)
        except TimeoutError:
            fut.cancel()
            raise Refused(503, "the control loop did not answer in time") from None
        if isinstance(res, ConcurrentFuture):  # slow work started by the loop (arming waits for COMMAND_ACKs)
            try:
                return await asyncio.wait_for(asyncio.wrap_future(res), self.slow_command_timeout_s)
            except TimeoutError:
                raise Refused(504, SLOW_WORK_LATE.get(type(cmd), SLOW_WORK_LATE[None])) from None
        return res

    def watch(self) -> dict:
        wd = self.gateway.watchdog   # the gateway's: the one whose verdict refuses commands
        if wd is None:
            return {"ok": True, "reason": None, "age_s": max(0.0, time.time() - self.loop.snapshot.wall_time)}
        ws = wd.status()
        return {"ok": ws.ok, "reason": ws.reason, "age_s": ws.age_s}

    def state_dict(self) -> dict:
        return self.loop.snapshot.as_dict() | {"watchdog": self.watch()}
