"""The API's calls, each written once: its method, path, body or query, and the model its answer is parsed into.
`Console` (sync) and `AsyncConsole` (asyncio) send the same `Call`s (console/client/client.py); only how they
wait differs. No I/O here."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import console.api.models as models  # a lazy package: each model's module loads when an answer is first parsed
from engine.heading import psi_of_compass

__all__ = ["ROUTE_ACTIONS", "SSE", "Call"]

ROUTE_ACTIONS = ("pause", "resume", "skip", "abort")


@dataclass(frozen=True)
class Call:
    """One request and how its answer is read."""
    method: str
    path: str
    parse: Callable[[Any], Any]
    json: Any = None
    params: dict[str, Any] | None = None

    def kwargs(self) -> dict[str, Any]:
        kw: dict[str, Any] = {}
        if self.json is not None:
            kw["json"] = self.json
        if self.params is not None:
            kw["params"] = self.params
        return kw


def _one(model: str) -> Callable[[Any], Any]:
    """The answer parsed into console.api.models' `model` (looked up at the first answer, not at import)."""
    return lambda body: getattr(models, model).model_validate(body)


def _many(model: str) -> Callable[[Any], list]:
    one = _one(model)
    return lambda body: [one(x) for x in body]


#: one event of GET /api/stream
parse_state = _one("State")


def state() -> Call:
    return Call("GET", "/api/state", parse_state)


def tugs() -> Call:
    return Call("GET", "/api/tugs", _many("Tug"))


def command() -> Call:
    return Call("GET", "/api/command", _one("CommandInfo"))


def session() -> Call:
    return Call("GET", "/api/session", _one("SessionInfo"))


def recordings() -> Call:
    return Call("GET", "/api/recordings", _many("RecordingInfo"))


def alarms() -> Call:
    return Call("GET", "/api/alarms", _one("Alarms"))


def ack_alarms(ids: Sequence[int] | None) -> Call:
    body = {"all": True} if ids is None else {"ids": [int(i) for i in ids]}
    return Call("POST", "/api/alarms/ack", _one("AckResult"), json=body)


def reset_estimates() -> Call:
    return Call("POST", "/api/estimates/reset", _one("EstimatesResult"))


def history(seconds: float) -> Call:
    return Call("GET", "/api/history", _one("History"), params={"seconds": seconds})


def take_command() -> Call:
    return Call("POST", "/api/command/take", _one("CommandInfo"))


def goal(x: float, y: float, psi_deg: float, regulate: bool, heading: float | None = None) -> Call:
    if heading is not None:
        if psi_deg:
            raise ValueError("give either psi_deg (math angle) or heading (compass), not both")
        psi_deg = math.degrees(psi_of_compass(heading))
    body = {"x": float(x), "y": float(y), "psi_deg": float(psi_deg), "regulate": bool(regulate)}
    return Call("POST", "/api/goal", _one("Plan"), json=body)


def hold() -> Call:
    return Call("POST", "/api/hold", _one("HoldResult"))


def route(waypoints: Sequence[dict] | None, name: str | None) -> Call:
    if waypoints is None:
        return Call("GET", "/api/route", _one("RouteInfo"))
    body: dict[str, Any] = {"waypoints": [dict(w) for w in waypoints]}
    if name is not None:
        body["name"] = name
    return Call("POST", "/api/route", _one("RouteInfo"), json=body)


def route_control(action: str) -> Call:
    if action not in ROUTE_ACTIONS:
        raise ValueError(f"route action: pause, resume, skip or abort, got {action!r}")
    if action == "abort":
        return Call("DELETE", "/api/route", _one("RouteInfo"))
    return Call("POST", f"/api/route/{action}", _one("RouteInfo"))


def route_plan(x: float, y: float, psi_deg: float) -> Call:
    return Call("POST", "/api/route/plan", dict,   # a dict, as ever (RouteProposal documents its fields)
                json={"to": {"x": x, "y": y, "psi_deg": psi_deg}})


def estop(reset: bool) -> Call:
    return Call("POST", "/api/estop/reset" if reset else "/api/estop", _one("EStopResult"))


def arm() -> Call:
    return Call("POST", "/api/arm", _one("ArmResult"))


def disarm(force: bool) -> Call:
    return Call("POST", "/api/disarm", _one("ArmResult"), params={"force": "true"} if force else None)


class SSE:
    """Server-sent events, line by line: `feed(line)` answers the JSON of each complete `data:` event."""

    def __init__(self) -> None:
        self._data: list[str] = []

    def feed(self, line: str) -> Any:
        if line == "":
            if self._data:
                text, self._data = "\n".join(self._data), []
                return json.loads(text)
        elif line.startswith("data:"):
            self._data.append(line[5:].lstrip(" "))
        return None

    def end(self) -> Any:
        return json.loads("\n".join(self._data)) if self._data else None
