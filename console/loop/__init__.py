"""The control loop: the only writer of mission state. Commands in, immutable snapshots out.

    control.py    ControlLoop: owns the plant, the controller, the estimator and the allocation; runs each tick,
                  answers each command's Future after the snapshot that shows its effect is published
    commands.py   the commands other threads may submit (goal, hold, e-stop, gains, tugs, arming, command
                  authority), and `Refused` (HTTP status and reason)
    plant.py      the Plant contract (read, write, fail_safe, optional capabilities) and the simulated plant
    alarms.py     the alarm book: conditions -> alarms (active / acknowledged / cleared), acknowledgement by station
    history.py    the last 10 minutes of the charts' signals, decimated (GET /api/history)
    watchdog.py   stall detection from outside the loop: a stalled loop is visible and live tugs go safe

Imports engine and console.state only; never the API, the viewer, the CLI or the server wiring
(tests/test_imports.py).
"""

from .commands import (
                       AcceptTug,
                       AckAlarms,
                       AddTug,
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
                       SetGains,
                       SetGoal,
                       SetTug,
                       TakeCommand,
)
from .control import ControlLoop
from .plant import Measurement, Plant, SimPlant, sim_identities
from .watchdog import Watchdog, WatchdogStatus

__all__ = ["ControlLoop", "Plant", "Measurement", "SimPlant", "sim_identities", "Watchdog", "WatchdogStatus",
           "Command", "Refused", "TakeCommand", "SetGoal", "Hold", "EStop", "EStopReset", "SetGains", "SetTug",
           "AddTug", "RemoveTug", "ResetSim", "ArmAll", "DisarmAll", "AcceptTug", "AckAlarms", "ResetEstimates"]
