"""Commands: the only way anything outside the loop asks for a change. Each is immutable and validated on
the loop thread, which answers with a result or `Refused` (an HTTP-like status and a reason)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "AcceptTug",
    "AckAlarms",
    "AddTug",
    "ArmAll",
    "Command",
    "DeleteRecording",
    "DisarmAll",
    "EStop",
    "EStopReset",
    "Hold",
    "Refused",
    "RemoveTug",
    "ResetEstimates",
    "ResetSim",
    "SetEnvironment",
    "SetGains",
    "SetGoal",
    "SetTug",
    "TakeCommand",
]


#: Why a command other than the e-stop is refused while the e-stop is latched.
LATCHED = "e-stop latched: reset first"

class Refused(Exception):
    def __init__(self, status: int, reason: str) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason


@dataclass(frozen=True)
class Command:
    source: str = "api"     # for display ("api", "viewer", "dashboard", ...)
    station: str = "api"    # who sent it, for command authority: "api", "api-<name>", "dashboard-<8 hex>"


@dataclass(frozen=True)
class TakeCommand(Command):
    """Make the sending station the one in command (the one whose goals, holds, layout and gain changes count)."""


@dataclass(frozen=True)
class SetGoal(Command):
    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0          # rad
    regulate: bool = False    # True: regulate at the goal (Section VI) instead of planning a trapezoid


@dataclass(frozen=True)
class Hold(Command):
    pass


@dataclass(frozen=True)
class EStop(Command):
    pass


@dataclass(frozen=True)
class EStopReset(Command):
    pass


@dataclass(frozen=True)
class SetGains(Command):
    kp: float | None = None
    kr: float | None = None
    gamma: tuple | None = None


@dataclass(frozen=True)
class SetTug(Command):
    id: int = 0
    theta: float | None = None   # rad: on the hull boundary at this angle
    x: float | None = None       # m, body frame (instead of theta)
    y: float | None = None
    alpha: float | None = None   # rad
    u_max: float | None = None
    enabled: bool | None = None
    force: bool = False
    snap_normal: bool = False    # with theta and no alpha: push along the inward normal


@dataclass(frozen=True)
class AddTug(Command):
    theta: float | None = None
    x: float | None = None
    y: float | None = None
    alpha: float | None = None
    u_max: float = 1.0
    force: bool = False


@dataclass(frozen=True)
class RemoveTug(Command):
    id: int = 0
    force: bool = False


@dataclass(frozen=True)
class ResetSim(Command):
    pass


@dataclass(frozen=True)
class SetEnvironment(Command):
    """The simulated plant's current (world m/s, the way it sets) and wind (world N, N, N m): sim plant only."""
    current: tuple = (0.0, 0.0)
    wind: tuple = (0.0, 0.0, 0.0)


# Live tugs (tugswarm serve --live): answered with a Future that resolves once the tugs' COMMAND_ACKs are in.
@dataclass(frozen=True)
class ArmAll(Command):
    """Arm every tug, or only the tug `id` (POST /api/tugs/{id}/arm)."""
    id: int | None = None


@dataclass(frozen=True)
class DisarmAll(Command):
    """Disarm every tug, or only the tug `id` (POST /api/tugs/{id}/disarm)."""
    id: int | None = None
    force: bool = False       # MAV_CMD_COMPONENT_ARM_DISARM param2 = 21196: disarm even if the tug objects


@dataclass(frozen=True)
class AcceptTug(Command):
    """Let a tug that was lost (or disarmed itself) rejoin the allocation; re-arms it if the fleet is armed."""
    id: int = 0


@dataclass(frozen=True)
class AcceptFleet(Command):
    """After a console stall: clear the stall alarm and let every tug whose link is back rejoin (console/loop/stall.py)."""


@dataclass(frozen=True)
class AckAlarms(Command):
    """Acknowledge alarms of the active list (`ids`; None: all). Any signed-in station, in command or not (as the
    e-stop: acknowledging changes nothing of the mission); the alarm records which station acknowledged it."""
    ids: tuple[int, ...] | None = None


@dataclass(frozen=True)
class ResetEstimates(Command):
    """Reset the adaptive drag estimates (Th_hat) to the scenario's `drag_initial` (the station in command;
    refused while the e-stop is latched)."""


@dataclass(frozen=True)
class SuggestPlacement(Command):
    """Design a layout for the tugs in the allocation (engine.placement, starting from where they are): shown as
    ghost tugs with the capability before and after, applied only by ApplyPlacement. tolerate None: 1 when the
    swarm is big enough to tolerate a loss (6 or more tugs), else 0. objective "demand": designed for the
    present estimated environment (the load estimate b_hat at every heading, plus the regulator's demand to hold
    here) instead of the capability in every direction."""
    tolerate: int | None = None
    objective: str = "capability"


@dataclass(frozen=True)
class ApplyPlacement(Command):
    """Move the tugs to the suggestion `proposal` (its id, so the layout applied is the one the operator saw)."""
    proposal: int = 0


@dataclass(frozen=True)
class AcceptRegrasp(Command):
    """Start the re-grasp plan `plan` (its id) the console proposed after a loss."""
    plan: int = 0


@dataclass(frozen=True)
class Install(Command):
    """Internal: a worker thread hands the loop a finished computation (a suggestion, a re-grasp plan)."""
    what: str = ""
    value: object = None


@dataclass(frozen=True)
class DeleteRecording(Command):
    """Delete the recording `name` at `path` (the API resolved it inside the recordings folder): a command of the
    station in command, recorded as an event; refused (409) for the recording being written."""
    name: str = ""
    path: str = ""
