"""ROUTE_MODELS: (method, path) -> the model of a 200 answer; the app declares them as `response_model=`."""

from __future__ import annotations

from .alarms import AckResult, Alarms, EstimatesResult, History
from .base import ApiModel
from .mission import ArmResult, EStopResult, HoldResult, Plan, PlanPath, RouteInfo
from .placement import Capability, CurrentCapability, PlacementView, Regrasp
from .recordings import RecordingInfo, ReplayState
from .session import SessionInfo, ViewerInfo
from .state import CommandInfo, State, Tug

__all__ = ["ROUTE_MODELS"]


#: (method, path) -> the model of a 200 answer (a list of it where the route answers a list)
ROUTE_MODELS: dict[tuple[str, str], tuple[type[ApiModel], bool]] = {
    ("get", "/api/state"): (State, False),
    ("get", "/api/tugs"): (Tug, True),
    ("get", "/api/command"): (CommandInfo, False),
    ("post", "/api/command/take"): (CommandInfo, False),
    ("post", "/api/goal"): (Plan, False),
    ("post", "/api/hold"): (HoldResult, False),
    ("post", "/api/estop"): (EStopResult, False),
    ("post", "/api/estop/reset"): (EStopResult, False),
    ("post", "/api/arm"): (ArmResult, False),
    ("post", "/api/disarm"): (ArmResult, False),
    ("get", "/api/recordings"): (RecordingInfo, True),
    ("get", "/api/session"): (SessionInfo, False),
    ("get", "/api/alarms"): (Alarms, False),
    ("post", "/api/alarms/ack"): (AckResult, False),
    ("post", "/api/estimates/reset"): (EstimatesResult, False),
    ("get", "/api/history"): (History, False),
    ("get", "/api/plan"): (PlanPath, False),
    ("get", "/api/replay"): (ReplayState, False),
    ("delete", "/api/replay"): (ReplayState, False),
    ("get", "/api/tugs/{tug_id}"): (Tug, False),
    ("get", "/api/route"): (RouteInfo, False),
    ("get", "/api/viewer"): (ViewerInfo, False),
    ("get", "/api/capability"): (Capability, False),
    ("get", "/api/capability/current"): (CurrentCapability, False),
    ("get", "/api/placement"): (PlacementView, False),
    ("get", "/api/regrasp"): (Regrasp, False),
}
