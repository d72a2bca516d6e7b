"""MavlinkPlant: the control loop's Plant over the fleet link (real tugs, or `tugswarm tugsim`).

`read()` gives the tracker's latest pose and a body velocity (ODOMETRY's, or estimated here from the tracker's
timestamped poses: backward difference over the real sample interval and a first-order low-pass), plus the per-tug
link status, whether the tracker is fresh, the link's events (STATUSTEXT, ACK results), its standing alarms
(radios not connected, unsigned links beyond loopback) and counters (fresh every read, with the link's clock
`t`). `write()` streams the thrusts as setpoints. All of it runs on the loop's thread; the I/O on the link's.

`arm()` answers once the loop has read a status that includes the tugs' COMMAND_ACKs (a goal sent after the
answer is planned with them armed), or after 0.5 s if the loop is not reading.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np

from console.loop.plant import Measurement, Plant
from engine import wrap_angle

from .fleet import Fleet
from .link import DEADMAN_S, LOST, FleetLink, TugStatus

__all__ = ["LiveMeasurement", "MavlinkPlant"]


@dataclass(frozen=True)
class LiveMeasurement(Measurement):
    """The Measurement's live fields filled in (declared, with their meaning, on console.loop.plant.Measurement)."""
    tug_status: tuple[TugStatus, ...] = ()
    tracker_age_s: float | None = None


class _Estimator:
    """Body velocity from timestamped poses (world-frame difference, low-pass, rotated by the heading)."""

    def __init__(self, tau: float) -> None:
        self.tau = tau
        self.prev: tuple[int, tuple] | None = None   # (time_usec, pose) of the last update
        self.vw = [0.0, 0.0, 0.0]

    def update(self, time_usec: int, pose) -> None:
        if self.prev is not None:
            t0, p0 = self.prev
            dt = (time_usec - t0) * 1e-6
            if not 0.0 < dt < 1.0:
                self.prev = (time_usec, pose)
                if dt >= 1.0:
                    self.vw = [0.0, 0.0, 0.0]
                return
            raw = ((pose[0] - p0[0]) / dt, (pose[1] - p0[1]) / dt, wrap_angle(pose[2] - p0[2]) / dt)
            a = dt / (self.tau + dt)
            for i in range(3):
                self.vw[i] += a * (raw[i] - self.vw[i])
        self.prev = (time_usec, pose)

    def body(self, psi: float) -> tuple[float, float, float]:
        c, s = math.cos(psi), math.sin(psi)
        vx, vy, r = self.vw
        return (c * vx + s * vy, -s * vx + c * vy, r)


class MavlinkPlant(Plant):
    kind = "live"
    fixed_tugs = True   # the tug set is the fleet file's: no adding or removing from the console
    can_arm = True
    can_move_tugs = True   # re-grasp stations: SET_POSITION_TARGET_LOCAL_NED (FleetLink.send_station)

    def __init__(self, fleet: Fleet, scenario=None, *, start: bool = True, stats_every: int = 1,
                 deadman_s: float | None = DEADMAN_S) -> None:
        self.fleet = fleet
        self.link = FleetLink(fleet, deadman_s=deadman_s)
        self.safe_action = fleet.console.safe_action
        self.tug_speed = fleet.console.tug_speed   # m/s along the hull: a re-grasp's transit speed
        self.startup_grace_s = fleet.console.startup_grace_s
        self._pose = tuple(scenario.mission.start) if scenario is not None else (0.0, 0.0, 0.0)
        self._est = _Estimator(fleet.tracker.filter_tau)
        self._est_count = -1
        self._use_tracker_vel = fleet.tracker.velocity == "tracker"
        self._stats_every = max(1, int(stats_every))
        self._reads = 0
        self._live: dict | None = None
        self._answers: deque = deque()     # (link future, answer future): released by the next read()
        self._answers_lock = threading.Lock()
        if start:
            self.link.start()

    def tug_identities(self, n: int) -> list[tuple[int, str]]:
        """The fleet file's identities: each tug's MAVLink system id (the id tugsim's endpoints, the fleet file
        and the tug itself use) and its name (default `tug-<system id>`)."""
        return [(t.id, t.name) for t in self.fleet.tugs]

    def start(self) -> MavlinkPlant:
        self.link.start()
        return self

    def read(self) -> LiveMeasurement:
        link = self.link
        now = link.clock()
        smp = link.tracker()
        tr = self.fleet.tracker
        age = None if smp is None else now - smp.t
        ok = age is not None and age < tr.timeout_s
        if smp is not None:
            self._pose = smp.pose
            if smp.count != self._est_count:
                self._est.update(smp.time_usec, smp.pose)
                self._est_count = smp.count
        if self._use_tracker_vel and smp is not None and smp.velocity is not None:
            vel = smp.velocity
        else:
            vel = self._est.body(self._pose[2])
        ready = [a for a in self._answers if a[0].done()] if self._answers else ()
        st = link.status()
        avail = np.array([s.link != LOST and s.armed for s in st], dtype=bool)
        if self._reads % self._stats_every == 0:
            self._live = self._stats(smp, age, ok)
        self._reads += 1
        m = LiveMeasurement(self._pose, vel, None, None, avail, tug_status=st, tracker_ok=ok, tracker_age_s=age,
                            events=tuple(link.drain_events()), live=self._live, alarms=tuple(link.alarms()))
        for a in ready:                    # this status includes their COMMAND_ACKs: answer now
            self._release(a)
        return m

    def _release(self, a) -> None:
        inner, outer = a
        with self._answers_lock:
            try:
                self._answers.remove(a)
            except ValueError:
                return
            try:
                outer.set_result(inner.result())
            except Exception as e:
                outer.set_exception(e)

    def _stats(self, smp, age, ok) -> dict:
        d = self.link.stats()
        d["tracker"] = {"ok": ok, "age_s": age, "samples": 0 if smp is None else smp.count,
                        "endpoint": self.fleet.tracker.endpoint, "message": self.fleet.tracker.message}
        d["fleet"] = self.fleet.name
        return d

    def write(self, thrust: np.ndarray, dt: float) -> None:
        self.link.send_setpoints(thrust)

    def zero_now(self) -> None:
        """The e-stop latched: a zero setpoint to every tug now, out of the stream's schedule (FleetLink.zero_now)."""
        self.link.zero_now()

    def send_station(self, index: int, x: float, y: float, yaw: float) -> bool:
        """A re-grasp station for tug `index` (barge frame; see FleetLink.send_station)."""
        return self.link.send_station(index, x, y, yaw)

    def arm(self, indices=None, arm: bool = True, *, force: bool = False):
        """Future -> {"tugs": [...]} with each tug's COMMAND_ACK outcome (LOST tugs are skipped), answered by the
        loop's next read() after the last ACK (so what the loop acts on next includes them)."""
        inner = self.link.arm(indices, arm, force=force)
        outer: Future = Future()
        a = (inner, outer)
        self._answers.append(a)

        def late(_f):   # the loop is not reading (stalled, or a test without it): answer anyway
            t = threading.Timer(0.5, lambda: self._release(a) if a in self._answers else None)
            t.daemon = True
            t.start()
        inner.add_done_callback(late)
        return outer

    def fail_safe(self) -> None:
        """Zero thrust to every tug, kept up by the link's I/O thread until the loop writes again (any thread)."""
        self.link.fail_safe()

    def close(self) -> None:
        self.link.close()
