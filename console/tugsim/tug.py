"""One simulated tug: its MAVLink endpoint and codecs, arming, mode, dead-man, thrust curve and counters."""

from __future__ import annotations

import time

from console.live.signing import Signing

HEARTBEAT_HZ = 5.0     # the defaults of a fleet file's tug heartbeat_hz and deadman_s
DEADMAN_S = 1.0
ROVER_MANUAL, ROVER_HOLD = 0, 4


class _SimTug:
    def __init__(self, spec, ep, key, M, gcs_sysid):
        self.spec = spec
        self.ep = ep
        self.key = key
        self.M = M
        self.gcs_sysid = gcs_sysid
        self.tx = M.MAVLink(None, spec.system_id, spec.component_id)
        self.signing = None
        self._Signing = Signing
        self.alive = True
        self.boot_pending = False
        self.refuse_arm = False
        self.drop = 0.0
        self.latency = 0.0
        self.latencies: list[float] = []      # console send -> the tug's socket (kernel receive stamp)
        self.latencies_handler: list[float] = []  # console send -> this simulator's handler (user space)
        self.counters = {"rx": 0, "accepted": 0, "setpoints": 0, "commands": 0, "acks": 0, "ignored_not_gcs": 0,
                         "ignored_mode": 0, "dropped_in": 0, "dropped_out": 0, "tx": 0, "deadman_trips": 0}
        self.deadman_s = float(getattr(spec, "deadman_s", DEADMAN_S))
        self.hb_period = 1.0 / float(getattr(spec, "heartbeat_hz", HEARTBEAT_HZ))
        self.rejected_total = {"unsigned": 0, "bad_signature": 0, "replay": 0, "stale_stream": 0}
        self.transit: dict | None = None      # a re-grasp transit under way (TugSim._station)
        self.index = 0
        self.boot()

    def boot(self):
        self.armed = False
        self.mode = ROVER_HOLD if self.spec.profile == "rover" else 0
        self.command = 0.0
        self.zero_since: float | None = None   # CLOCK_MONOTONIC of the setpoint that brought the command to 0
        self.last_sp = None
        self.last_gcs = None
        self.deadman = True
        self.boot_t = time.monotonic()
        if self.key is not None:
            if self.signing is not None:  # keep the counts of the previous life
                for k, v in self.signing.rejected.items():
                    self.rejected_total[k] += v
            self.signing = self._Signing(self.key, 0)
            self.signing.attach(self.tx)

    def rejected(self) -> dict:
        d = dict(self.rejected_total)
        if self.signing is not None:
            for k, v in self.signing.rejected.items():
                d[k] += v
        return d

    def thrust(self, now) -> float:
        if not (self.alive and self.armed) or self.deadman:
            return 0.0
        if self.spec.profile == "rover" and self.mode != ROVER_MANUAL:
            return 0.0
        return self.spec.thrust(self.command)

    def pack(self, msg) -> bytes:
        if self.signing is not None:
            self.signing.stamp(self.tx)
        b = msg.pack(self.tx)
        self.tx.seq = (self.tx.seq + 1) % 256
        return b
