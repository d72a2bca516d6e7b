"""The control loop: the only writer of mission state. Commands in, immutable snapshots out.

    control.py    ControlLoop: owns the plant, the controller, the estimator and the allocation; runs each tick,
                  answers each command's Future after the snapshot that shows its effect is published
    authority.py  commands in: the queue, coalescing, the station in command (a composed part, loop.commands)
    publish.py    snapshot publishing (a composed part, loop.publisher): the tick's Snapshot, its conditions stated
                  to the alarm book
    gateway.py    the one way in for commands from REST and the viewer: the e-stop first, a stalled loop refuses
                  the rest (503)
    dispatch.py   the explicit {command type: handler} registry and which commands skip command authority
    schedule.py   the loop's thread on its clock (a composed part, loop.schedule): late and missed ticks, tick times
    clock.py      the loop's clocks: WallClock (real time, or `speed` times it: serve --speed) and LockstepClock
                  (each tick as soon as the previous one is done: tests); they pace the loop and time its timers
    commands.py   the commands other threads may submit (goal, hold, e-stop, gains, tugs, arming, command
                  authority, placement suggestions, re-grasp), and `Refused` (HTTP status and reason)
    placement.py  the loop's placement part (loop.placement): suggestions (ghost layouts), the live re-grasp
                  after a tug is LOST (plan proposed, accepted by the station in command, tugs sent to their
                  stations, resumed)
    supervision.py  the loop's live supervision (loop.supervision): link states -> the allocation, events and
                  alarms; the safe state after a loss that breaks closure; the operator's acceptance of a tug back;
                  arming
    route.py      routes (issue 21): the track line's cross/along-track of the snapshot; the route state machine
                  (loop.routes)
    recorder.py   the recording, supervised (a composed part): failures contained, new files retried, the folder
                  watched, recordings deleted (a command of the station in command)
    tugs.py       the loop's record of a tug (its one id, contact, push direction, limit) and the tug set's commands
                  (a composed part, loop.tugset: SetTug, AddTug, RemoveTug, the force-closure commit)
    plant.py      the Plant contract (read, write, fail_safe, optional capabilities) and the simulated plant
    alarms.py     the alarm book: conditions -> alarms (active / acknowledged / cleared), acknowledgement by station
    watch.py      the alarm watch (a composed part, loop.watch): saturation per tug, estimates at a bound, on / off
                  station, each debounced with its events
    saturation.py  saturation judged on time at the limit over the last second (chatter caught too)
    gains.py      the warning while a controller gain is far (10x) from the scenario's
    incident.py   one alarm per incident: a tug loss's consequences folded into its alarm; proposals as prompts
    history.py    the last 10 minutes of the charts' signals, decimated (GET /api/history)
    environment.py  the estimated environment as published (Snapshot.environment), the current-capability
                  table at the present heading; the loop's part loop.environment: the sim plant's current and
                  wind (SetEnvironment), the consequence conditions, the /environment record (issue 20)
    consequence.py  the consequence analysis: the worst single loss against the present environment, with
                  hysteresis (warning "consequence", alarm "capability")
    watchdog.py   stall detection from outside the loop: a stalled loop is visible and live tugs go safe
    stall.py      a pause between two ticks (loop or process frozen) as a latched alarm (loop.stall); the fleet
                  accepted back

Imports engine and console.state only; never the API, the viewer, the CLI or the server wiring
(tests/test_imports.py).
"""

from .clock import Clock, LockstepClock, WallClock
from .commands import (
                       AcceptFleet,
                       AcceptRegrasp,
                       AcceptTug,
                       AckAlarms,
                       AddTug,
                       ApplyPlacement,
                       ArmAll,
                       Command,
                       DisarmAll,
                       EStop,
                       EStopReset,
                       Hold,
                       Refused,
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
from .control import ControlLoop
from .plant import Measurement, Plant, SimPlant, sim_identities
from .watchdog import Watchdog, WatchdogStatus

__all__ = [
                       "AcceptFleet",
                       "AcceptRegrasp",
                       "AcceptTug",
                       "AckAlarms",
                       "AddTug",
                       "ApplyPlacement",
                       "ArmAll",
                       "Clock",
                       "Command",
                       "ControlLoop",
                       "DisarmAll",
                       "EStop",
                       "EStopReset",
                       "Hold",
                       "LockstepClock",
                       "Measurement",
                       "Plant",
                       "Refused",
                       "RemoveTug",
                       "ResetEstimates",
                       "ResetSim",
                       "SetEnvironment",
                       "SetGains",
                       "SetGoal",
                       "SetTug",
                       "SimPlant",
                       "SuggestPlacement",
                       "TakeCommand",
                       "WallClock",
                       "Watchdog",
                       "WatchdogStatus",
                       "sim_identities",
]
