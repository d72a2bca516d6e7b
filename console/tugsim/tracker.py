"""The simulated motion tracker of tugsim."""

from __future__ import annotations

import math
import time

from console.live.signing import Signing
from console.live.wire import make_endpoint
from console.live.wire import mavlink as M
from engine import PoseSensor, VelocityEstimator

from .errors import TugsimError


class Tracker:
    """The simulated motion tracker: the barge pose through the scenario's camera model (quantization, noise,
    latency; velocities by backward difference and low-pass when the scenario estimates them), published as
    ODOMETRY or ATT_POS_MOCAP at the fleet's tracker rate, signed with the fleet's key. `frozen`: the camera
    repeats its last frame (stale timestamp)."""

    def __init__(self, fleet, scenario, endpoints: dict, key, seed: int) -> None:
        tr = fleet.tracker
        if tr.sim_endpoint is None:
            raise TugsimError(f"tracker is on {tr.endpoint}: give it a sim_endpoint")
        self.message = tr.message
        shared = next((e for k, e in endpoints.items() if k[0] == tr.sim_endpoint and len(k) == 1), None)
        self.ep = shared or make_endpoint(tr.sim_endpoint, system_id=tr.system_id or 200,
                                          component_id=tr.component_id)
        self.tx = M.MAVLink(None, tr.system_id or 200, tr.component_id)
        self.signing = None
        if key is not None:
            self.signing = Signing(key, 0)
            self.signing.attach(self.tx)
        self.period = 1.0 / tr.rate_hz
        s = scenario.sensor
        self.sensor = PoseSensor(self.period, s.quantization, s.noise_std, s.latency_s, seed)
        self.vel_est = VelocityEstimator(self.period, s.filter_tau) if s.velocity == "estimated" else None
        self.frozen = False
        self._frozen_msg = None
        self.sent = 0

    def publish(self, state) -> None:
        """One frame of the barge `state` (x, y, psi, u, v, r)."""
        ep = self.ep
        if ep.sock is None:
            return
        if self.frozen and self._frozen_msg is not None:
            msg = self._frozen_msg
        else:
            x, y, psi, u, v, r = state
            meas = self.sensor.measure((x, y, math.atan2(math.sin(psi), math.cos(psi))))
            vel = self.vel_est.update(meas) if self.vel_est is not None else (u, v, r)
            half = 0.5 * meas[2]
            q = [math.cos(half), 0.0, 0.0, math.sin(half)]
            tu = time.monotonic_ns() // 1000
            if self.message == "ODOMETRY":
                nan21 = [float("nan")] + [0.0] * 20
                msg = M.MAVLink_odometry_message(tu, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, meas[0], meas[1],
                                                 0.0, q, vel[0], vel[1], 0.0, 0.0, 0.0, vel[2], nan21, nan21, 0,
                                                 M.MAV_ESTIMATOR_TYPE_VISION, 100)
            else:
                msg = M.MAVLink_att_pos_mocap_message(tu, q, meas[0], meas[1], 0.0, [float("nan")] + [0.0] * 20)
            self._frozen_msg = msg
        tx = self.tx
        if self.signing is not None:
            self.signing.stamp(tx)
        buf = msg.pack(tx)
        tx.seq = (tx.seq + 1) % 256
        if ep.send_raw(buf):
            self.sent += 1

    def state(self) -> dict:
        return {"frozen": self.frozen, "sent": self.sent,
                "rejected": None if self.signing is None else dict(self.signing.rejected)}
