"""The loop's command registry and command authority, written down in one place.

`handlers(loop)` is the explicit table {command type: the loop's handler}: a command type not in it is refused
(400), never looked up by name. `OPEN_TO_ANY_STATION` are the commands that skip the authority check:

    EStop        the e-stop always wins: any station, in command or not
    Install      the loop's own workers handing back a result (a placement design, a route plan)
    AckAlarms    acknowledging changes nothing of the mission
    TakeCommand  taking command is how a station comes to be in command

Every other command needs the station in command (or nobody in command: the first accepted command takes it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .commands import (
    AcceptFleet,
    AcceptRegrasp,
    AcceptTug,
    AckAlarms,
    AddTug,
    ApplyPlacement,
    ArmAll,
    Command,
    DeleteRecording,
    DisarmAll,
    EStop,
    EStopReset,
    Hold,
    Install,
    RemoveTug,
    ResetEstimates,
    ResetSim,
    SetEnvironment,
    SetGains,
    SetGoal,
    SetTug,
    SuggestPlacement,
    TakeCommand,
)
from .route import LoadRoute, RouteAbort, RoutePause, RouteResume, RouteSkip

__all__ = ["OPEN_TO_ANY_STATION", "handlers"]

OPEN_TO_ANY_STATION: frozenset[type[Command]] = frozenset({EStop, Install, AckAlarms, TakeCommand})


def handlers(loop: Any) -> dict[type[Command], Callable[[Any], Any]]:
    """The loop's handler of every command type (bound methods of `loop`, a ControlLoop, or of its parts)."""
    return {
        # mission
        TakeCommand: loop.commands.take_command,
        SetGoal: loop._cmd_SetGoal,
        Hold: loop._cmd_Hold,
        EStop: loop._cmd_EStop,
        EStopReset: loop._cmd_EStopReset,
        SetGains: loop._cmd_SetGains,
        ResetEstimates: loop._cmd_ResetEstimates,
        AckAlarms: loop._cmd_AckAlarms,
        ResetSim: loop._cmd_ResetSim,
        SetEnvironment: loop.environment.set,
        # routes
        LoadRoute: loop.routes.load,
        RoutePause: loop.routes.pause,
        RouteResume: loop.routes.resume,
        RouteSkip: loop.routes.skip,
        RouteAbort: loop.routes.abort,
        # the tug set and placement
        SetTug: loop.tugset.set_tug,
        AddTug: loop.tugset.add_tug,
        RemoveTug: loop.tugset.remove_tug,
        SuggestPlacement: loop.placement.suggest,
        ApplyPlacement: loop.placement.apply,
        AcceptRegrasp: loop.placement.accept_regrasp,
        Install: loop.placement.install,
        # live fleet
        ArmAll: loop.supervision.arm_all,
        DisarmAll: loop.supervision.disarm_all,
        AcceptTug: loop.supervision.accept_tug,
        AcceptFleet: loop.stall.accept_fleet,
        # recordings
        DeleteRecording: loop.recording.delete,
    }
