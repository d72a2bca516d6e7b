"""Response models of the REST API: the one source of truth for the field names the API answers with.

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
"""

from __future__ import annotations

import dataclasses
import typing
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, create_model

from console.state import Alarm as _AlarmRow
from console.state import LoopStats as _LoopStats
from console.state import TugState as _TugState
from engine.heading import compass_deg

__all__ = [
    "ROUTE_MODELS",
    "AckResult",
    "Alarm",
    "Alarms",
    "ApiError",
    "ApiModel",
    "Applied",
    "ArmResult",
    "Capability",
    "Closure",
    "CommandInfo",
    "CurrentCapability",
    "Deleted",
    "EStopResult",
    "EnvironmentSet",
    "EstimatesResult",
    "Event",
    "FleetAccepted",
    "Gains",
    "History",
    "HoldResult",
    "LoopStats",
    "PlacementView",
    "Plan",
    "PlanPath",
    "PoseOut",
    "Proposal",
    "RecordingInfo",
    "Regrasp",
    "RegraspAccepted",
    "Removed",
    "ReplayStarted",
    "ReplayState",
    "ResetResult",
    "RouteInfo",
    "RouteProposal",
    "SessionInfo",
    "SignedOut",
    "StalledError",
    "State",
    "Tug",
    "TugAccepted",
    "ViewerInfo",
    "Watchdog",
]


class ApiModel(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True, defer_build=True)


def model_of(cls: type, name: str, doc: str | None = None, **extra: Any) -> type[ApiModel]:
    """The response model of a state dataclass (console.state): its fields, types, defaults and descriptions
    (`console.state.doc`), declared once there; `extra` adds computed fields (name=(type, Field(...)))."""
    hints = typing.get_type_hints(cls)
    spec: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        default = ... if f.default is dataclasses.MISSING else f.default
        spec[f.name] = (hints[f.name], Field(default, description=f.metadata.get("doc")))
    m = create_model(name, __base__=ApiModel, __doc__=doc or cls.__doc__, __module__=__name__, **spec, **extra)
    return m


if TYPE_CHECKING:
    # What a type checker sees: the model with the state type's attributes (the same names and types). (pydantic's
    # dataclass_transform makes mypy read a model as a non-frozen dataclass, hence the ignores; never run.)
    class Tug(ApiModel, _TugState): ...  # type: ignore[misc]
    class Alarm(ApiModel, _AlarmRow): ...  # type: ignore[misc]
    class LoopStats(ApiModel, _LoopStats): ...  # type: ignore[misc]
else:
    Tug = model_of(_TugState, "Tug", "One tug as the loop publishes it (console.state.TugState).")
    Alarm = model_of(
        _AlarmRow, "Alarm", "One alarm of the alarm book (console.state.Alarm): *_t in mission time (s; restarts "
        "after a sim reset), *_wall in POSIX seconds.",
        active=(bool, Field(description="the condition holds (acknowledged or not)")),
        acked=(bool, Field(description="somebody acknowledged it")))
    LoopStats = model_of(_LoopStats, "LoopStats", "The loop's timing (console.state.LoopStats).")


class ApiError(ApiModel):
    error: str = Field(description="the reason, one line")


class Alarms(ApiModel):
    active: list[Alarm] = Field(description="the active list, newest first (every state but cleared)")
    history: list[Alarm] = Field(description="every alarm (the newest 500), newest first, in its latest state")
    unacked: int = Field(description="alarms and warnings in the active list nobody acknowledged")
    version: int = Field(description="changes with every change of the alarm book")


class AckResult(ApiModel):
    acknowledged: list[int]
    already: list[int] = Field(description="ids that were acknowledged before")
    station: str = Field(description="the station recorded as acknowledging")


class EstimatesResult(ApiModel):
    drag_estimate: list[float] = Field(description="[Xu N s/m, Yv N s/m, Nr N m s] after the reset")


class History(ApiModel):
    """GET /api/history: samples of the last `seconds` (oldest first) at `rate_hz` of mission time."""
    seconds: float
    rate_hz: float
    t: list[float] = Field(description="mission time, s")
    wall_time: list[float]
    wrench_command: list[list[float]] = Field(description="[Fx N, Fy N, Mz N m] per sample")
    wrench_allocated: list[list[float]]
    drag_estimate: list[list[float]]
    tug_ids: list[list[int]] = Field(description="per sample, which tug each thrust column is")
    thrust: list[list[float]] = Field(description="thrust setpoints, N")
    thrust_feedback: list[list[float] | None] = Field(description="applied thrust, N (None: the plant cannot tell)")
    pose: list[list[float] | None] = Field(description="the barge's [x m, y m, psi rad] per sample (the position "
                                                       "plot's trail)")


class Closure(ApiModel):
    ok: bool
    margin: float


class Event(ApiModel):
    t: float
    kind: str
    level: int = Field(description="1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL")
    message: str


class CommandInfo(ApiModel):
    station: str | None = Field(None, description="the station in command (None: nobody)")
    previous: str | None = None
    since_t: float | None = None
    you: str | None = Field(None, description="the caller's station (GET /api/command only)")


class Watchdog(ApiModel):
    ok: bool
    reason: str | None = None
    age_s: float


class Gains(ApiModel):
    kp: float
    kr: float
    gamma: list[float]


class Environment(ApiModel):
    """The estimated environmental load (the controller's b_hat) and its equivalent current."""
    force_n: list[float] = Field(description="[Fx N, Fy N], world frame: the load on the barge")
    moment_nm: float = Field(description="Mz, N m")
    body: list[float] = Field(description="[Fx N, Fy N, Mz N m], body frame")
    current_mps: float | None = Field(description="equivalent current speed, m/s, from the drag estimate "
                                                  "(null: undetermined)")
    current_dir_deg: float | None = Field(description="compass direction the equivalent current sets toward, deg")
    estimate_on: bool = Field(description="the load estimate runs (controller.gamma_bias > 0)")


class State(ApiModel):
    """GET /api/state: the loop's latest snapshot (`Snapshot.as_dict()` and the watchdog's status)."""
    t: float = Field(description="sim time, s")
    pose: list[float] = Field(description="[x m, y m, psi rad], world frame")
    velocity: list[float] = Field(description="[u m/s, v m/s, r rad/s], body frame")
    pose_desired: list[float]
    goal: list[float] | None = None
    mode: str = Field(description='"hold", "track", "regulate", "on_station" (a track or regulate goal reached), '
                                  '"estop", "safe"')
    estop: bool
    wrench_command: list[float]
    wrench_allocated: list[float]
    drag_estimate: list[float]
    tugs: list[Tug]
    closure: Closure
    alarms: list[str]
    plan: dict[str, Any] | None = None
    loop: LoopStats
    gains: Gains
    plant: str
    seq: int
    events: list[Event]
    hull: list[list[float]]
    live: dict[str, Any] | None = None
    command: CommandInfo
    wall_time: float
    proposal: dict[str, Any] | None = Field(None, description="a suggested layout on show: ghost tugs (id, x, y, "
                                            "alpha_deg, moved_m), capability before and after")
    regrasp: dict[str, Any] | None = Field(None, description="the re-grasp proposed, under way or last done: "
                                           "state, each tug's station, transit and progress")
    environment: Environment | None = Field(None, description="the estimated environment (issue 20)")
    watchdog: Watchdog
    alarm_list: list[Alarm] = Field(default_factory=list, description="the alarm book's active list, newest first")
    alarms_unacked: int = 0
    alarms_version: int = 0
    cross_track_m: float | None = Field(None, description="while tracking: the signed distance (m) of the barge's "
                                        "centre off the plan's straight track line, left of travel positive")
    along_track_m: float | None = Field(None, description="while tracking: the distance (m) along the track line "
                                        "from the plan's start")
    route: dict[str, Any] | None = Field(None, description="the route (GET /api/route), None before any")

    # Derived, for scripts (not fields of the answer) --------------------------------------------------
    def distance_to(self, x: float, y: float) -> float:
        return ((self.pose[0] - x) ** 2 + (self.pose[1] - y) ** 2) ** 0.5

    @property
    def speed(self) -> float:
        """|(u, v)|, m/s."""
        return (self.velocity[0] ** 2 + self.velocity[1] ** 2) ** 0.5

    @property
    def heading(self) -> float:
        """The barge's compass heading (deg, clockwise from north) of `pose`'s math angle."""
        return compass_deg(self.pose[2])


class StalledError(ApiModel):
    error: str
    stalled: bool
    age_s: float
    state: dict[str, Any]


class Plan(ApiModel):
    """POST /api/goal: the plan (a trapezoid), or for `regulate` goals {duration_s 0, regulate, goal, slowed}."""
    duration_s: float
    goal: list[float]
    slowed: bool = False
    regulate: bool = False
    velocity: list[float] | None = None
    acceleration: list[float] | None = None
    scale: float | None = None
    peak_utilization: float | None = None
    synchronized: bool | None = None
    max_speed_mps: float | None = None
    start: list[float] | None = None


class RouteInfo(ApiModel):
    """GET /api/route and the answers of POST /api/route (legs, eta_s) and its pause/resume/skip/abort."""
    name: str | None = None
    state: str | None = Field(None, description="running, holding, paused, done, aborted (None: no route yet)")
    leg: int | None = Field(None, description="the active leg, 1-based")
    legs: list[dict[str, Any]] = Field(default_factory=list, description="leg, from, to, length_m, duration_s, "
                                       "speed_mps, hold_s, slowed")
    distance_to_go_m: float | None = None
    eta_s: float | None = None


class HoldResult(ApiModel):
    goal: list[float]


class EStopResult(ApiModel):
    estop: bool


class ArmResult(ApiModel):
    tugs: list[dict[str, Any]] = Field(default_factory=list, description="each tug's COMMAND_ACK outcome")

    def text(self) -> str:
        """What the tugs answered, as one line for a person: "tug 1 ACCEPTED, tug 2 SKIPPED (link LOST)"."""
        parts = []
        for t in self.tugs:
            name, tid = t.get("name"), t.get("id")
            who = f"tug {tid}" + (f" ({name})" if name and name != f"tug-{tid}" else "")
            parts.append(f"{who} {t.get('result', '?')}" + (f" ({t['reason']})" if t.get("reason") else ""))
        return ", ".join(parts) or "no tug"


class RecordingInfo(ApiModel):
    name: str
    size_bytes: int
    start_s: float | None = None
    end_s: float | None = None
    duration_s: float | None = None
    scenario: str | None = None
    message_count: int
    damaged: bool
    modified: float = Field(description="POSIX time of the last write")
    recording_now: bool = False


class SessionInfo(ApiModel):
    ok: bool
    station: str | None = None


class ViewerPass(ApiModel):
    ok: bool
    station: str
    expires_s: float = Field(..., description="the pass (a cookie scoped to /viewer) is good once, this long")


class SignIn(ApiModel):
    """POST /api/session's body (optional): the station's name, and whether to answer a bearer credential (an
    API client) instead of setting the dashboard's session cookie."""
    model_config = ConfigDict(extra="forbid", strict=True, defer_build=True)
    station: str | None = Field(None, pattern=r"^[A-Za-z0-9_-]{1,32}$", description="the station's name (1-32 letters, digits, '-', '_'); "
                                                  "409 while a live station holds it; default: a fresh name")
    credential: bool = Field(False, description="answer a station credential (Authorization: Bearer <it>) "
                                                "instead of setting the session cookie")


class SignedIn(ApiModel):
    ok: bool
    station: str
    csrf: str | None = Field(None, description="the session's anti-CSRF token: send it as X-Tugswarm-CSRF "
                                               "with every mutating cookie request (dashboard sessions)")
    credential: str | None = Field(None, description="the station's bearer credential (credential: true)")
    idle_s: float = Field(..., description="the station ends after this long without a request")


class PlanPath(ApiModel):
    """GET /api/plan: the active plan and its path sampled evenly in time (empty when holding or regulating)."""
    plan: dict[str, Any] | None = Field(None, description="the plan of /api/state (None: no plan)")
    regulate: bool = Field(False, description="regulating at the goal: no path")
    path: list[list[float]] = Field(default_factory=list, description="[[t s, x m, y m, psi rad], ...], world frame")


class ReplayState(ApiModel):
    """GET /api/replay: what the caller's viewer clients show (DELETE /api/replay: they go back to live)."""
    replaying: str | None = Field(None, description="the recording replayed (None: live)")
    clients: list[int] = Field(default_factory=list, description="the caller's viewer clients replaying it")
    viewer: bool = Field(True, description="a 3D viewer is running")


class Removed(ApiModel):
    """DELETE /api/tugs/{id}."""
    removed: int = Field(description="the removed tug's id")


class TugAccepted(ApiModel):
    """POST /api/tugs/{id}/accept: the tug whose link came back rejoins the allocation."""
    id: int
    name: str
    accepted: bool
    changed: bool = Field(description="false: it was accepted already")
    armed: bool | None = None
    arm: dict[str, Any] | None = Field(None, description="its re-arming's answer (ArmResult's tug row), if re-armed")


class FleetAccepted(ApiModel):
    """POST /api/fleet/accept: after a console stall."""
    stall: str | None = Field(description="the stall alarm cleared (None: there was none)")
    accepted: list[int] = Field(description="ids of the tugs accepted back")
    still_lost: list[int] = Field(description="ids of the tugs still LOST")
    arm: list[dict[str, Any]] | None = Field(None, description="the re-arming's answers, if any tug was re-armed")


class ResetResult(ApiModel):
    """POST /api/sim/reset."""
    t: float = Field(description="sim time of the new timeline, s (0)")


class EnvironmentSet(ApiModel):
    """POST /api/sim/environment: what the simulated plant now has."""
    current: list[float] = Field(description="[cx, cy] m/s, world frame, the way it sets")
    wind: list[float] = Field(description="[Fx N, Fy N, Mz N m], world frame")


class Deleted(ApiModel):
    """DELETE /api/recordings/{name}."""
    deleted: str
    station: str | None = None


class SignedOut(ApiModel):
    """DELETE /api/session."""
    ok: bool
    ended: str | bool | None = Field(None, description="the station that ended (None: the caller had none)")


class ViewerInfo(ApiModel):
    """GET /api/viewer: where the 3D viewer runs (url None: no viewer)."""
    url: str | None
    embed_url: str | None = None
    port: int | None = None
    internal_port: int | None = Field(None, description="viser's loopback port (only the front door reaches it)")


class PoseOut(ApiModel):
    x: float
    y: float
    psi_deg: float


class RouteProposal(ApiModel):
    """POST /api/route/plan: a route around the no-go zones, to POST to /api/route if wanted (nothing moved)."""
    model_config = ConfigDict(extra="allow", frozen=True, defer_build=True, populate_by_name=True)
    start: PoseOut = Field(alias="from", description="the present pose")
    waypoints: list[PoseOut]
    length_m: float
    zones: list[str] = Field(description="the no-go zones' names")


class Capability(ApiModel):
    """GET /api/capability: capability curves (force per heading, moments) intact and after each single loss."""
    intact: dict[str, Any]
    losses: dict[str, Any] = Field(description="by layout position (kept for old clients)")
    losses_by_id: dict[str, Any] = Field(default_factory=dict, description="by the tugs' ids")
    worst: int | None = None
    worst_tug_id: int | None = None
    redundant: bool
    tug_ids: list[int] = Field(default_factory=list)
    tug_names: list[str] = Field(default_factory=list)


class CurrentCapability(ApiModel):
    """GET /api/capability/current: the limiting current per compass direction (engine.capability)."""
    heading_deg: float
    direction_deg: list[float]
    limit_mps: list[float | None] = Field(description="intact (null: unlimited, zero drag)")
    limit_worst_loss_mps: list[float | None] = Field(description="after the worst single loss")
    worst_tug_id: list[int] = Field(description="the worst loss' tug id per direction (0: none)")
    closure: bool
    present: dict[str, Any] | None = Field(None, description="the present estimated environment")


class Proposal(ApiModel):
    """A suggested layout (POST /api/placement/suggest; GET /api/placement's `proposal`)."""
    id: int
    t: float
    source: str
    tolerate: int
    objective: str
    design_load: list[float] | None = None
    tugs: list[dict[str, Any]] = Field(description="per tug: id, name, x, y, alpha_deg, from_x, from_y, moved_m")
    before: dict[str, Any]
    after: dict[str, Any]
    length_m: float
    applies: str


class PlacementView(ApiModel):
    """GET /api/placement."""
    proposal: Proposal | None
    heat: dict[str, Any] = Field(description="the heat map along the hull: s_m, points, gain_n, ...")


class Applied(ApiModel):
    """POST /api/placement/apply: simulated tugs take the layout at once (`tugs`), live ones move (`regrasp`)."""
    applied: int
    after: dict[str, Any]
    tugs: list[Tug] | None = None
    regrasp: dict[str, Any] | None = None


class Regrasp(ApiModel):
    """GET /api/regrasp: the re-grasp proposed, moving, or the last one done ({state: none}: never one)."""
    state: str = Field(description="none, proposed, moving, halted, done")
    id: int | None = None
    tugs: list[dict[str, Any]] = Field(default_factory=list)


class ReplayStarted(ApiModel):
    """POST /api/replay/{name}: the recording now replayed in the caller's viewer clients."""
    replaying: str
    start_s: float | None = None
    end_s: float | None = None
    damaged: bool = False
    clients: list[int] = Field(default_factory=list, description="the caller's viewer clients showing it")


class RegraspAccepted(ApiModel):
    """POST /api/regrasp/accept."""
    id: int
    state: str
    changed: bool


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


# Requests -------------------------------------------------------------------------------------------------

Finite = Annotated[float, Field(allow_inf_nan=False)]
# Angles in degrees: bounded so a huge number cannot become a meaningless heading (ten turns either way).
Degrees = Annotated[float, Field(allow_inf_nan=False, ge=-3600.0, le=3600.0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, defer_build=True)  # no "1.5" or true for a number: the schema is the contract


class GoalIn(_Strict):
    x: Finite = Field(description="m, world frame")
    y: Finite = Field(description="m, world frame")
    psi_deg: Degrees = Field(0.0, description="heading, degrees")
    regulate: bool = Field(False, description="regulate at the goal (Section VI) instead of planning a trapezoid")


class PoseIn(_Strict):
    x: Finite = Field(description="m, world frame")
    y: Finite = Field(description="m, world frame")
    psi_deg: Degrees = Field(0.0, description="heading, degrees")


class RoutePlanIn(_Strict):
    to: PoseIn = Field(description="where the route should end")


class WaypointIn(_Strict):
    x: Finite = Field(description="m, world frame")
    y: Finite = Field(description="m, world frame")
    psi_deg: Degrees = Field(0.0, description="heading at the waypoint, degrees")
    speed_mps: float | None = Field(None, gt=0.0, le=100.0, allow_inf_nan=False,
                                    description="speed limit along the leg ending here, m/s (default: the scenario's)")
    hold_s: float = Field(0.0, ge=0.0, le=86400.0, allow_inf_nan=False, description="hold here this long, s")


class RouteIn(_Strict):
    waypoints: list[WaypointIn] = Field(min_length=1, max_length=200, description="in order, from the present pose")
    name: str | None = Field(None, max_length=80)


class TugIn(_Strict):
    theta_deg: Degrees | None = Field(None, description="contact on the hull boundary at this angle from the centroid")
    x: Finite | None = Field(None, description="contact x, m, body frame (instead of theta_deg)")
    y: Finite | None = Field(None, description="contact y, m, body frame")
    alpha_deg: Degrees | None = Field(None, description="push direction, degrees (default: inward normal)")
    u_max: Annotated[float, Field(gt=0, le=1e7, allow_inf_nan=False)] = Field(..., description="N")
    force: bool = Field(False, description="accept a layout without force closure (the alarm stays up)")


class TugPatch(_Strict):
    theta_deg: Degrees | None = None
    x: Finite | None = None
    y: Finite | None = None
    alpha_deg: Degrees | None = None
    u_max: Annotated[float, Field(gt=0, le=1e7, allow_inf_nan=False)] | None = None
    enabled: bool | None = None
    force: bool = False


class EnvironmentIn(_Strict):
    """POST /api/sim/environment: the simulated plant's current and wind (world frame)."""
    current: Annotated[list[Annotated[float, Field(ge=-50, le=50, allow_inf_nan=False)]],
                       Field(min_length=2, max_length=2, description="[cx, cy] m/s, world frame, the way it sets")]
    wind: Annotated[list[Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]],
                    Field(min_length=3, max_length=3, description="[Fx N, Fy N, Mz N m], world frame")] = [0.0, 0.0, 0.0]


class GainsIn(_Strict):
    kp: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] | None = None
    kr: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] | None = None
    gamma: Annotated[list[Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]],
                     Field(min_length=3, max_length=3)] | None = None


class AckIn(_Strict):
    ids: Annotated[list[int], Field(min_length=1, max_length=1000)] | None = Field(
        None, description="the alarms to acknowledge (ids from GET /api/alarms)")
    all: bool = Field(False, description="acknowledge every alarm in the active list")


class ApplyIn(_Strict):
    proposal: Annotated[int, Field(ge=1)] = Field(..., description="the suggestion's id (GET /api/placement)")


class AcceptRegraspIn(_Strict):
    plan: Annotated[int, Field(ge=1)] = Field(..., description="the re-grasp plan's id (GET /api/regrasp)")
