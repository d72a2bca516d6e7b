"""Request and response models of the REST API, one module per resource: the one source of truth for the field names the API answers with.

`console.client` parses every answer into these; the API can declare them as `response_model=` (see the table
below), so the OpenAPI schema, the server's answers and the client's attributes all come from one place.
Models allow extra fields: a newer console may add fields without breaking an older client. `Tug`, `Alarm` and
`LoopStats` are generated from the state's dataclasses (console.state: TugState, Alarm, LoopStats; `model_of`),
where each field is declared once with its description; `State` names every key `Snapshot.as_dict` serves
(tests/api/test_response_models.py checks both).

Route -> model (what the API answers with 200):

    GET  /api/state                 State          (503: StalledError {error, stalled, age_s, state})
    GET  /api/stream                State, one per server-sent event (`data: {...}`)
    GET  /api/tugs                  list[Tug]
    GET  /api/command               CommandInfo
    POST /api/command/take          CommandInfo    (without `you`)
    POST /api/goal                  Plan
    POST /api/hold                  HoldResult
    POST /api/estop                 EStopResult
    POST /api/estop/reset           EStopResult
    POST /api/arm, /api/disarm      ArmResult
    GET  /api/recordings            list[RecordingInfo]
    GET  /api/plan                  PlanPath       (the active plan sampled: the dashboard's planned path)
    GET  /api/replay, DELETE        ReplayState    (the caller's viewer clients: replaying what; DELETE: back to live)
    POST /api/session, GET          SessionInfo
    GET  /api/alarms                Alarms         (the active list and the history)
    POST /api/alarms/ack            AckResult
    POST /api/estimates/reset       EstimatesResult
    GET  /api/history               History        (the charts' last minutes, decimated)
    any error                       ApiError       ({"error": reason, ...})

Units: m, rad (degrees where a name says _deg), s, N, N m.

Modules: base (ApiModel, model_of, ApiError), state, alarms, mission, session, recordings, fleet, placement,
requests (the bodies), table (ROUTE_MODELS). Each name is importable from here; a module is loaded the first time
one of its names is asked for, so a client that reads the state loads the state's models only (`tugswarm ctl`
starts in a fraction of the time: pydantic builds each class as it is defined).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .alarms import AckResult, Alarms, EstimatesResult, History
    from .base import ApiError, ApiModel, model_of
    from .fleet import EnvironmentSet, FleetAccepted, Removed, ResetResult, TugAccepted
    from .mission import ArmResult, EStopResult, HoldResult, Plan, PlanPath, PoseOut, RouteInfo, RouteProposal
    from .placement import Applied, Capability, CurrentCapability, PlacementView, Proposal, Regrasp, RegraspAccepted
    from .recordings import Deleted, RecordingInfo, ReplayStarted, ReplayState
    from .requests import (
        AcceptRegraspIn,
        AckIn,
        ApplyIn,
        EnvironmentIn,
        GainsIn,
        GoalIn,
        PoseIn,
        RouteIn,
        RoutePlanIn,
        TugIn,
        TugPatch,
        WaypointIn,
    )
    from .session import SessionInfo, SignedIn, SignedOut, SignIn, ViewerInfo, ViewerPass
    from .state import (
        Alarm,
        Closure,
        CommandInfo,
        Environment,
        Event,
        Gains,
        LoopStats,
        StalledError,
        State,
        Tug,
        Watchdog,
    )
    from .table import ROUTE_MODELS

#: name -> the module of this package that defines it
_HOME: dict[str, str] = {
    **dict.fromkeys(('AckResult', 'Alarms', 'EstimatesResult', 'History'), 'alarms'),
    **dict.fromkeys(('ApiError', 'ApiModel', 'model_of'), 'base'),
    **dict.fromkeys(('EnvironmentSet', 'FleetAccepted', 'Removed', 'ResetResult', 'TugAccepted'), 'fleet'),
    **dict.fromkeys(('ArmResult', 'EStopResult', 'HoldResult', 'Plan', 'PlanPath', 'PoseOut', 'RouteInfo', 'RouteProposal'), 'mission'),
    **dict.fromkeys(('Applied', 'Capability', 'CurrentCapability', 'PlacementView', 'Proposal', 'Regrasp', 'RegraspAccepted'), 'placement'),
    **dict.fromkeys(('Deleted', 'RecordingInfo', 'ReplayStarted', 'ReplayState'), 'recordings'),
    **dict.fromkeys(('AcceptRegraspIn', 'AckIn', 'ApplyIn', 'EnvironmentIn', 'GainsIn', 'GoalIn', 'PoseIn', 'RouteIn', 'RoutePlanIn', 'TugIn', 'TugPatch', 'WaypointIn'), 'requests'),
    **dict.fromkeys(('SessionInfo', 'SignIn', 'SignedIn', 'SignedOut', 'ViewerInfo', 'ViewerPass'), 'session'),
    **dict.fromkeys(('Alarm', 'Closure', 'CommandInfo', 'Environment', 'Event', 'Gains', 'LoopStats', 'StalledError', 'State', 'Tug', 'Watchdog'), 'state'),
    **dict.fromkeys(('ROUTE_MODELS',), 'table'),
}

__all__ = [  # every name of _HOME (tests/api/test_response_models.py)
    "ROUTE_MODELS",
    "AcceptRegraspIn",
    "AckIn",
    "AckResult",
    "Alarm",
    "Alarms",
    "ApiError",
    "ApiModel",
    "Applied",
    "ApplyIn",
    "ArmResult",
    "Capability",
    "Closure",
    "CommandInfo",
    "CurrentCapability",
    "Deleted",
    "EStopResult",
    "Environment",
    "EnvironmentIn",
    "EnvironmentSet",
    "EstimatesResult",
    "Event",
    "FleetAccepted",
    "Gains",
    "GainsIn",
    "GoalIn",
    "History",
    "HoldResult",
    "LoopStats",
    "PlacementView",
    "Plan",
    "PlanPath",
    "PoseIn",
    "PoseOut",
    "Proposal",
    "RecordingInfo",
    "Regrasp",
    "RegraspAccepted",
    "Removed",
    "ReplayStarted",
    "ReplayState",
    "ResetResult",
    "RouteIn",
    "RouteInfo",
    "RoutePlanIn",
    "RouteProposal",
    "SessionInfo",
    "SignIn",
    "SignedIn",
    "SignedOut",
    "StalledError",
    "State",
    "Tug",
    "TugAccepted",
    "TugIn",
    "TugPatch",
    "ViewerInfo",
    "ViewerPass",
    "Watchdog",
    "WaypointIn",
    "model_of",
]


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
