"""GET /api/state (and each event of /api/stream): `State` and the parts it is made of. `Tug`, `Alarm` and
`LoopStats` are generated from the state's dataclasses (console.state), where each field is declared once."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pydantic import Field

from console.state import Alarm as _AlarmRow
from console.state import LoopStats as _LoopStats
from console.state import TugState as _TugState
from engine.heading import compass_deg

from .base import ApiModel, model_of

__all__ = ["Alarm", "Closure", "CommandInfo", "Environment", "Event", "Gains", "LoopStats", "StalledError", "State", "Tug",
           "Watchdog"]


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
