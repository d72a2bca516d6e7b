"""Plants behind one interface: what the loop reads measurements from and writes thrusts to.

`SimPlant` is the vessel model with the camera model; the live-mode MAVLink plant implements the same interface.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field

import numpy as np

from engine import Layout, PoseSensor, Scenario, wrap_angle

__all__ = ["Measurement", "Plant", "SimPlant", "sim_identities"]


def sim_identities(n: int, start: int = 1) -> list[tuple[int, str]]:
    """The identities of simulated tugs: ids start, start + 1, ... in the scenario's order, named `tug-<id>`."""
    return [(i, f"tug-{i}") for i in range(start, start + n)]


@dataclass(frozen=True)
class Measurement:
    pose: tuple[float, float, float]             # what the controller sees (measured)
    velocity: tuple[float, float, float] | None  # body velocity, or None to estimate it from poses
    true_pose: tuple[float, float, float] | None = None  # the simulator's truth, for display and recording
    true_velocity: tuple[float, float, float] | None = None
    tug_available: np.ndarray | None = None      # per tug link health (None: all fine)
    # Live plants only (a simulator leaves the defaults):
    tug_status: tuple | None = None              # per tug link status (console.live.link.TugStatus), layout order
    tracker_ok: bool = True                      # a fresh barge pose (False: thrust zero until it is back)
    events: tuple = ()                           # (kind, level, message) the link raised since the last read
    live: dict | None = None                     # link counters for /api/state's `live`
    alarms: tuple = ()                           # the plant's standing alarms (radios, unsigned links)
    # Per tug, N: the thrust applied over the last period (None: unknown). Keyword-only, so that positional
    # constructions of the fields above keep their meaning.
    thrust_feedback: np.ndarray | None = field(default=None, kw_only=True)


class Plant(ABC):
    """The barge and its tugs as the loop sees them. Called only from the loop thread (except `fail_safe`).

    Optional capabilities are declared here with their defaults, so the loop never probes a plant for them."""

    kind: str = "plant"
    #: The tug set comes from outside the console (a fleet file): adding and removing tugs is refused.
    fixed_tugs: bool = False
    #: What the safe state does after a loss that breaks force closure: "hold" with what remains, or "zero".
    safe_action: str = "hold"
    #: The tugs are armed and disarmed by command (`arm`).
    can_arm: bool = False

    #: The tugs can be sent to new stations on the hull (`send_station`): a re-grasp, or a suggestion applied,
    #: moves them there (live tugs report where they are in TugStatus.station). `tug_speed`: their transit speed.
    can_move_tugs: bool = False
    tug_speed: float = 0.5
    #: s after the first live status during which a tug never heard raises no alarm (live plants).
    startup_grace_s: float = 5.0

    def send_station(self, index: int, x: float, y: float, yaw: float) -> bool:
        """Send the tug at layout position `index` to the contact (x, y) pushing along yaw (barge frame, m and
        rad). Only plants with `can_move_tugs`."""
        raise NotImplementedError(f"{self.kind} plants cannot move their tugs")

    def arm(self, indices: list[int] | None, arm: bool = True, *, force: bool = False) -> Future:
        """Arm (or disarm) the tugs at these layout positions (None: all); a Future with the tugs' answers
        ({"tugs": [...]}), completed off the loop thread. Only plants with `can_arm`."""
        raise NotImplementedError(f"{self.kind} plants have no arming")

    @abstractmethod
    def read(self) -> Measurement: ...

    @abstractmethod
    def write(self, thrust: np.ndarray, dt: float) -> None:
        """Apply tug thrusts (N) for the next period dt (s); a simulator advances its time by dt."""

    def reset(self) -> None:  # pragma: no cover - optional
        pass

    def tug_identities(self, n: int) -> list[tuple[int, str]]:
        """(id, name) of each of the n tugs, in layout order: the one id a tug has everywhere (REST paths, state,
        events, alarms, viewer, recording). Simulated tugs: 1..n in the scenario's order, `tug-<id>`; a live fleet
        gives its own (MavlinkPlant: each tug's MAVLink system id and the fleet file's name)."""
        return sim_identities(n)

    def set_layout(self, layout: Layout) -> None:
        """The tug layout changed (a simulator needs the new B to turn thrusts into a wrench)."""

    def close(self) -> None:
        pass

    def zero_now(self) -> None:
        """Zero thrust now, not at the setpoint stream's next period (the loop's thread, the moment the e-stop
        latches). The loop's own zero writes follow. The default does nothing (a simulator's next write is the
        same tick)."""

    def fail_safe(self) -> None:
        """Put the vessel in its safe state now (live tugs: zero thrust setpoints, kept up until the loop writes
        again). Called from ANOTHER thread (the watchdog) when the loop has stalled or died, so it must be
        thread-safe and must not wait for the loop. The default does nothing (a simulator just stops moving
        when the loop stops writing)."""


class SimPlant(Plant):
    kind = "sim"

    def __init__(self, scenario: Scenario, dt: float) -> None:
        self.scenario = scenario
        self.dt = dt
        self._B = scenario.layout.B
        self.reset()

    def reset(self, pose: Sequence[float] | None = None) -> None:
        sc = self.scenario
        p = sc.mission.start if pose is None else tuple(float(a) for a in pose)
        self.state = (*tuple(p), 0.0, 0.0, 0.0)
        s = sc.sensor
        self.sensor = PoseSensor(self.dt, s.quantization, s.noise_std, s.latency_s, s.seed)
        self._estimate = s.velocity == "estimated"
        self._applied: np.ndarray | None = None

    def set_layout(self, layout: Layout) -> None:
        self._B = layout.B

    def read(self) -> Measurement:
        st = self.state
        pose = (st[0], st[1], wrap_angle(st[2]))
        meas = self.sensor.measure(pose)
        vel = (st[3], st[4], st[5])
        return Measurement(meas, None if self._estimate else vel, pose, vel, thrust_feedback=self._applied)

    def write(self, thrust: np.ndarray, dt: float) -> None:
        # The simulated tugs are ideal thrusters: what they apply is the setpoint, reported on the next read.
        self._applied = np.array(thrust, dtype=float)
        w = self._B @ thrust
        self.state = self.scenario.vessel.step_tuple(self.state, (float(w[0]), float(w[1]), float(w[2])), dt)
