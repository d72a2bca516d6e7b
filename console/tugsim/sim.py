"""`tugswarm tugsim`: the tug fleet and the barge, simulated, speaking MAVLink (for hardware-in-the-loop tests).

One process stands in for the real fleet described by a FLEET.toml:
  * the barge: the scenario's vessel (engine.Vessel, RK4 at --physics-hz) driven by the thrust the tugs
    actually produce: B u with u_i = the tug's bollard-pull curve inverted at the command it received;
  * per tug one MAVLink endpoint (the mirror of the console's, or the tug's `sim_endpoint`: UDP, a serial
    device, or `pty:PATH`, a simulated radio whose far end the console opens as `serial:PATH`; tugs sharing
    one are told apart by system id): HEARTBEAT at the tug's heartbeat_hz (default 5 Hz; MAV_TYPE_SURFACE_BOAT,
    armed in base_mode, the mode in custom_mode), COMMAND_LONG arm/disarm and set-mode answered by COMMAND_ACK,
    STATUSTEXT on arming, disarming and the dead-man; a tug-side dead-man (the tug's deadman_s, default 1 s)
    that zeroes the thrust when no setpoint, or nothing at all from the console, arrived for that long: the
    keep-alive is the setpoint stream itself plus the GCS heartbeat (trips are counted). Profile "actuator" takes
    SET_ACTUATOR_CONTROL_TARGET controls[0]; profile "rover" behaves like a stock ArduPilot Rover: boots in
    HOLD, takes MANUAL_CONTROL z only in MANUAL mode and only from the GCS system id (MAV_GCS_SYSID);
  * re-grasp transits: SET_POSITION_TARGET_LOCAL_NED (x, y the new contact point and yaw the push direction,
    in the barge's body frame) sends a tug to a new station; it moves there along the hull by the shorter way
    at the fleet's console.tug_speed pushing nothing, reports LOCAL_POSITION_NED (its contact point, the same
    frame) at 5 Hz on the way and when it arrives (and again whenever the same station is sent), then pushes
    from there: the barge's physics use the new contact;
  * a tracker endpoint publishing the barge pose as ODOMETRY (or ATT_POS_MOCAP) at the fleet's tracker rate,
    with the scenario's camera model (quantization, noise, latency) and, for scenarios with estimated
    velocities, velocities by backward difference and low-pass as a camera system would give them;
  * MAVLink 2 signing with the fleet's key (every packet signed, unsigned / bad / replayed ones rejected and
    counted per tug, HMAC checked first);
  * faults from the command line or the control endpoint (HTTP on loopback, JSON):
        GET  /state                      truth pose and velocity, per-tug state and counters (`zero_since`:
                                         the CLOCK_MONOTONIC receive stamp of the setpoint that brought the
                                         tug's command from non-zero to zero; null while it is non-zero)
        GET  /latency[?reset=1]          setpoint latency (console send -> tug receipt) p50 / p99 / max
        POST /tugs/SYSID/kill            the tug goes dark (thrust zero, socket closed); SYSID is the tug's id,
                                         the same as the console's (POST /api/tugs/SYSID/accept)
        POST /tugs/SYSID/restart         it boots again: disarmed, fresh replay window
        POST /tugs/SYSID/refuse_arm      {"on": true} answers arming with DENIED
        POST /faults                     {"drop": 0.2, "latency_ms": 30, "tugs": [SYSID, ...] or null (all)}
        POST /tracker/freeze | /tracker/unfreeze   the camera repeats its last frame (stale timestamp)
        POST /serial/unplug | /serial/replug       {"endpoint": "pty:PATH" or null (all)}: the simulated radio
                                         goes away (its pty closed: the console's device fails) / comes back
        POST /stop
    Every POST answers with "mono": the CLOCK_MONOTONIC time it took effect (shared with the console on one
    machine, so detection latencies can be measured).

On start it prints one JSON line on stdout: {"tugsim": "ready", "control": "HOST:PORT" | null, ...}.
"""

from __future__ import annotations

import argparse
import gc
import heapq
import json
import math
import queue
import random
import selectors
import signal
import sys
import threading
import time
from concurrent.futures import Future
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from console.live.fleet import FleetError, load_fleet
from console.live.signing import Signing
from console.live.wire import EndpointError, Waker, make_endpoint
from console.live.wire import mavlink as M
from engine import PoseSensor, ScenarioError, VelocityEstimator, load_scenario
from engine.placement import Perimeter

__all__ = ["TugSim", "add_tugsim_parser", "run_tugsim", "main"]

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


class TugSim:
    """The simulated fleet. `run()` blocks (the sim thread); `stop()` from anywhere."""

    def __init__(self, fleet, scenario, *, physics_hz: float = 100.0, seed: int = 0, control=None,
                 start_pose=None, quiet: bool = True, schedule=(), drop: float = 0.0, latency_ms: float = 0.0,
                 refuse_arm=()) -> None:

        self.M = M
        self.fleet = fleet
        self.scenario = scenario
        self.quiet = quiet
        self.layout = fleet.layout(scenario.hull)
        self.B = self.layout.B
        self.perimeter = Perimeter(scenario.hull)
        self.tug_speed = float(fleet.console.tug_speed)
        self.vessel = scenario.vessel
        p = tuple(scenario.mission.start) if start_pose is None else tuple(start_pose)
        self.state = (float(p[0]), float(p[1]), float(p[2]), 0.0, 0.0, 0.0)
        self.dt = 1.0 / physics_hz
        self.rng = random.Random(seed)
        key = fleet.signing_key
        # Tug endpoints: a udpout per tug (each its own radio); a shared udpin serves several tugs.
        self.endpoints: dict = {}
        self.tugs: list[_SimTug] = []
        for spec in fleet.tugs:
            if spec.sim_endpoint is None:
                raise TugsimError(f"tug[{spec.index}] (system {spec.system_id}) is on {spec.endpoint}: give it a "
                                 f"sim_endpoint (e.g. \"pty:PATH\" for a simulated radio the console opens as "
                                 f"serial:PATH)")
            kind = spec.sim_endpoint.split(":")[0]
            k = (spec.sim_endpoint, spec.system_id) if kind == "udpout" else (spec.sim_endpoint,)
            ep = self.endpoints.get(k)
            if ep is None:
                ep = self.endpoints[k] = make_endpoint(spec.sim_endpoint, system_id=spec.system_id,
                                                       component_id=spec.component_id, kernel_timestamps=True)
            self.tugs.append(_SimTug(spec, ep, key, M, fleet.console.system_id))
            self.tugs[-1].index = len(self.tugs) - 1
        self.by_sysid = {t.spec.system_id: t for t in self.tugs}
        self.ep_tugs: dict[int, list[_SimTug]] = {}
        for t in self.tugs:
            self.ep_tugs.setdefault(id(t.ep), []).append(t)
        tr = fleet.tracker
        if tr.sim_endpoint is None:
            raise TugsimError(f"tracker is on {tr.endpoint}: give it a sim_endpoint")
        shared = next((e for k, e in self.endpoints.items() if k[0] == tr.sim_endpoint and len(k) == 1), None)
        self.tracker_ep = shared or make_endpoint(tr.sim_endpoint, system_id=tr.system_id or 200,
                                                  component_id=tr.component_id)
        self.tracker_tx = M.MAVLink(None, tr.system_id or 200, tr.component_id)
        self.tracker_signing = None
        if key is not None:
            self.tracker_signing = Signing(key, 0)
            self.tracker_signing.attach(self.tracker_tx)
        self.tracker_period = 1.0 / tr.rate_hz
        s = scenario.sensor
        self.sensor = PoseSensor(self.tracker_period, s.quantization, s.noise_std, s.latency_s, seed)
        self.vel_est = VelocityEstimator(self.tracker_period, s.filter_tau) if s.velocity == "estimated" else None
        self.frozen = False
        self._frozen_msg = None
        self.tracker_sent = 0
        self.control_addr = control
        self._cmds: queue.SimpleQueue = queue.SimpleQueue()
        self._heap: list = []
        self._hseq = 0
        self._stop = threading.Event()
        self._waker = Waker()
        self._http: _ControlServer | None = None
        self.t0: float | None = None   # time.monotonic() when run() started
        self.sim_t = 0.0
        self._schedule = sorted(schedule, key=lambda a: a[0])  # (at_s, action, sysid)
        for t in self.tugs:
            t.drop, t.latency = float(drop), float(latency_ms) / 1000.0
            t.refuse_arm = t.spec.system_id in set(refuse_arm)

    # Public -------------------------------------------------------------------------------------------------
    def open(self) -> "TugSim":
        for ep in self.endpoints.values():
            ep.open()
        if self.tracker_ep not in self.endpoints.values():
            self.tracker_ep.open()
        if self.control_addr is not None:
            self._http = _ControlServer(self, *self.control_addr)
            threading.Thread(target=self._http.serve_forever, kwargs={"poll_interval": 0.05},
                             name="tugsim-control", daemon=True).start()
        return self

    @property
    def control_port(self):
        return None if self._http is None else self._http.server_address[1]

    def stop(self) -> None:
        self._stop.set()
        self._waker.wake()

    def call(self, fn, timeout=5.0):
        """Run fn() on the sim thread; return its result (for the control endpoint)."""
        fut: Future = Future()
        self._cmds.put((fn, fut))
        self._waker.wake()
        return fut.result(timeout)

    def close(self) -> None:
        if self._http is not None:
            self._http.shutdown()
            self._http.server_close()
        for ep in self.endpoints.values():
            ep.close()
        self.tracker_ep.close()
        self._waker.close()

    def _serial(self, action: str, url) -> dict:
        """Unplug / replug simulated radios (pty endpoints): all, or the one at `url`."""
        eps = [ep for ep in dict.fromkeys(list(self.endpoints.values()) + [self.tracker_ep])
               if ep.kind == "pty" and (url is None or ep.url == url)]
        if not eps:
            raise _Bad(f"no simulated radio (pty endpoint) {url or ''}".strip())
        now = time.monotonic()
        for ep in eps:
            if action == "unplug" and ep.sock is not None:
                self._unreg(ep)
                ep.unplug()
                self._log(f"radio {ep.url} unplugged")
            elif action == "replug" and ep.sock is None:
                ep.replug()
                self._reg(ep)
                self._log(f"radio {ep.url} plugged in again")
        return {"ok": True, "mono": now, "endpoints": [ep.url for ep in eps]}

    # The sim thread ------------------------------------------------------------------------------------------
    def run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._waker.r, selectors.EVENT_READ, None)
        registered = {}

        def reg(ep):
            if ep.sock is not None and id(ep) not in registered:
                sel.register(ep.sock, selectors.EVENT_READ, ep)
                registered[id(ep)] = ep.sock

        def unreg(ep):
            s = registered.pop(id(ep), None)
            if s is not None:
                sel.unregister(s)

        self._reg, self._unreg = reg, unreg
        for ep in self.endpoints.values():
            reg(ep)
        reg(self.tracker_ep)
        clock = time.monotonic
        self.t0 = t0 = clock()
        next_phys = t0 + self.dt
        n_tugs = len(self.tugs)
        hb_next = [t0 + t.hb_period * i / n_tugs for i, t in enumerate(self.tugs)]   # spread over the period
        next_hb = min(hb_next)
        next_tr = t0
        k = 0
        try:
            while not self._stop.is_set():
                now = clock()
                due = min(next_phys, next_hb, next_tr, self._heap[0][0] if self._heap else next_hb)
                if self._schedule:
                    due = min(due, t0 + self._schedule[0][0])
                for key, _ in sel.select(max(0.0, due - now)):
                    ep = key.data
                    if ep is None:
                        self._waker.drain()
                        continue
                    self._receive(ep)
                now = clock()
                self._run_commands()
                while self._heap and self._heap[0][0] <= now:
                    _, _, fn = heapq.heappop(self._heap)
                    fn()
                while self._schedule and t0 + self._schedule[0][0] <= now:
                    at, action, sid = self._schedule.pop(0)
                    self._fault(action, sid)
                if now >= next_phys:
                    n = 0
                    while next_phys <= now and n < 50:
                        self._physics(next_phys)
                        next_phys += self.dt
                        k += 1
                        n += 1
                    if next_phys <= now:  # far behind (suspended): do not try to catch up
                        next_phys = now + self.dt
                if now >= next_hb:  # each tug at its own rate, spread over the period (tugs are independent)
                    for i, t in enumerate(self.tugs):
                        if hb_next[i] <= now:
                            self._heartbeat(t)
                            hb_next[i] += t.hb_period
                            if hb_next[i] < now:
                                hb_next[i] = now + t.hb_period
                    next_hb = min(hb_next)
                if now >= next_tr:
                    self._publish_tracker(now)
                    next_tr += self.tracker_period
                    if next_tr < now:
                        next_tr = now + self.tracker_period
        finally:
            sel.close()

    def _run_commands(self) -> None:
        while True:
            try:
                fn, fut = self._cmds.get_nowait()
            except queue.Empty:
                return
            try:
                fut.set_result(fn())
            except Exception as e:
                fut.set_exception(e)

    def _later(self, delay: float, fn) -> None:
        self._hseq += 1
        heapq.heappush(self._heap, (time.monotonic() + delay, self._hseq, fn))

    def _physics(self, t_now: float) -> None:
        tugs = self.tugs
        u = np.zeros(len(tugs))
        for i, t in enumerate(tugs):
            if t.armed and t.alive:
                dm = t.deadman_s
                dead = (t.last_sp is None or t_now - t.last_sp > dm or
                        t.last_gcs is None or t_now - t.last_gcs > dm)
                if dead != t.deadman:
                    t.deadman = dead
                    if dead:
                        t.counters["deadman_trips"] += 1
                        why = "setpoint" if (t.last_sp is None or t_now - t.last_sp > dm) else "GCS packet"
                        self._statustext(t, self.M.MAV_SEVERITY_WARNING, f"Dead-man: no {why} for {dm:g} s, thrust 0")
                    else:
                        self._statustext(t, self.M.MAV_SEVERITY_INFO, "Setpoint stream OK")
                u[i] = t.thrust(t_now)
            if t.transit is not None:
                u[i] = 0.0      # in transit: pushes nothing
                self._advance_transit(t, t_now)
        w = self.B @ u
        self.state = self.vessel.step_tuple(self.state, (float(w[0]), float(w[1]), float(w[2])), self.dt)
        self.sim_t += self.dt

    # Re-grasp transits --------------------------------------------------------------------------------------
    def _station(self, t: _SimTug, msg) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: go to the station (x, y, yaw) along the hull (see the module doc)."""
        if msg.target_component not in (0, t.spec.component_id) or not (
                math.isfinite(msg.x) and math.isfinite(msg.y) and math.isfinite(msg.yaw)):
            t.counters["ignored_mode"] += 1
            return
        t.counters["stations"] = t.counters.get("stations", 0) + 1
        per = self.perimeter
        i = t.index
        here = self.layout.points[i]
        s0 = float(per.project([here])[0])
        s1 = float(per.project([[msg.x, msg.y]])[0])
        d = (s1 - s0 + per.length / 2) % per.length - per.length / 2   # the shorter way round
        if t.transit is not None and abs(t.transit["s1"] - s1) < 1e-9:
            return                                 # the same station again: on the way already
        if abs(d) < 1e-6 and t.transit is None:
            self._set_contact(t, per.point(np.array([s1]))[0], float(msg.yaw))
            self._report_position(t)
            return
        t.transit = {"s0": s0, "d": d, "s1": s1, "t0": time.monotonic(), "yaw": float(msg.yaw), "sent": -math.inf}
        self._log(f"tug {t.spec.id}: to station ({msg.x:.3f}, {msg.y:.3f}) m, {abs(d):.3f} m along the hull")

    def _advance_transit(self, t: _SimTug, t_now: float) -> None:
        tr = t.transit
        assert tr is not None
        run = min(abs(tr["d"]), max(0.0, t_now - tr["t0"]) * self.tug_speed)
        s = tr["s0"] + math.copysign(run, tr["d"])
        p = self.perimeter.point(np.array([s]))[0]
        done = run >= abs(tr["d"]) - 1e-12
        lo, hi = self.perimeter.allowed(s, 0.0)
        self._set_contact(t, p, tr["yaw"] if done else 0.5 * (lo + hi))
        if done:
            t.transit = None
            t.counters["arrivals"] = t.counters.get("arrivals", 0) + 1
            self._report_position(t)
            self._statustext(t, self.M.MAV_SEVERITY_INFO, "on station")
        elif t_now - tr["sent"] >= 0.2:
            tr["sent"] = t_now
            q = self.perimeter.point(np.array([s + math.copysign(1e-3, tr["d"])]))[0]   # the way it goes
            v = (q - p) / max(1e-12, float(np.hypot(*(q - p)))) * self.tug_speed
            self._report_position(t, (float(v[0]), float(v[1])))

    def _set_contact(self, t: _SimTug, p, alpha: float) -> None:
        i = t.index
        self.layout = self.layout.replace(i, point=(float(p[0]), float(p[1])), alpha=float(alpha))
        self.B = self.layout.B

    def _report_position(self, t: _SimTug, v=(0.0, 0.0)) -> None:
        """LOCAL_POSITION_NED: the contact point (barge frame) and the velocity along the hull (0: stopped)."""
        x, y = (float(a) for a in self.layout.points[t.index])
        ms = int((time.monotonic() - (self.t0 or 0.0)) * 1000) & 0xFFFFFFFF
        self._send(t, self.M.MAVLink_local_position_ned_message(ms, x, y, 0.0, v[0], v[1], 0.0))

    # MAVLink out ------------------------------------------------------------------------------------------------
    def _send(self, t: _SimTug, msg) -> None:
        if not t.alive or t.ep.sock is None:
            return
        buf = t.pack(msg)
        if t.drop and self.rng.random() < t.drop:
            t.counters["dropped_out"] += 1
            return
        t.counters["tx"] += 1
        if t.latency > 0:
            self._later(t.latency, lambda: t.ep.send_raw(buf, self.fleet.console.system_id))
        else:
            t.ep.send_raw(buf, self.fleet.console.system_id)

    def _heartbeat(self, t: _SimTug) -> None:
        M = self.M
        if t.alive:
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if t.armed else 0)
            if t.spec.profile == "rover" and t.mode == ROVER_MANUAL:
                base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            ap = M.MAV_AUTOPILOT_ARDUPILOTMEGA if t.spec.profile == "rover" else M.MAV_AUTOPILOT_GENERIC
            st = M.MAV_STATE_ACTIVE if t.armed else M.MAV_STATE_STANDBY
            self._send(t, M.MAVLink_heartbeat_message(M.MAV_TYPE_SURFACE_BOAT, ap, base, t.mode, st, 3))

    def _statustext(self, t: _SimTug, severity: int, text: str) -> None:
        self._send(t, self.M.MAVLink_statustext_message(severity, text.encode()[:50]))

    def _ack(self, t: _SimTug, msg, result: int) -> None:
        t.counters["acks"] += 1
        self._send(t, self.M.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                         msg.get_srcComponent()))

    def _publish_tracker(self, now) -> None:
        M = self.M
        ep = self.tracker_ep
        if ep.sock is None:
            return
        if self.frozen and self._frozen_msg is not None:
            msg = self._frozen_msg
        else:
            x, y, psi, u, v, r = self.state
            meas = self.sensor.measure((x, y, math.atan2(math.sin(psi), math.cos(psi))))
            if self.vel_est is not None:
                vel = self.vel_est.update(meas)
            else:
                vel = (u, v, r)
            half = 0.5 * meas[2]
            q = [math.cos(half), 0.0, 0.0, math.sin(half)]
            tu = time.monotonic_ns() // 1000
            if self.fleet.tracker.message == "ODOMETRY":
                nan21 = [float("nan")] + [0.0] * 20
                msg = M.MAVLink_odometry_message(tu, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, meas[0], meas[1],
                                                 0.0, q, vel[0], vel[1], 0.0, 0.0, 0.0, vel[2], nan21, nan21, 0,
                                                 M.MAV_ESTIMATOR_TYPE_VISION, 100)
            else:
                msg = M.MAVLink_att_pos_mocap_message(tu, q, meas[0], meas[1], 0.0, [float("nan")] + [0.0] * 20)
            self._frozen_msg = msg
        tx = self.tracker_tx
        if self.tracker_signing is not None:
            self.tracker_signing.stamp(tx)
        buf = msg.pack(tx)
        tx.seq = (tx.seq + 1) % 256
        if ep.send_raw(buf):
            self.tracker_sent += 1

    # MAVLink in ---------------------------------------------------------------------------------------------------
    def _receive(self, ep) -> None:
        if ep is self.tracker_ep and id(ep) not in self.ep_tugs:
            for r in ep.receive(learn=False):
                if self.tracker_signing is None or self.tracker_signing.verify(r.frame).ok:
                    ep.learn(r)
            return
        tugs = self.ep_tugs[id(ep)]
        for r in ep.receive(learn=False):
            msg = r.msg
            tgt = getattr(msg, "target_system", getattr(msg, "target", None))
            for t in tugs:
                if not t.alive or (tgt not in (None, 0) and tgt != t.spec.system_id):
                    continue
                t.counters["rx"] += 1
                if t.drop and self.rng.random() < t.drop:
                    t.counters["dropped_in"] += 1
                    continue
                if t.signing is not None and not t.signing.verify(r.frame).ok:
                    continue
                t.counters["accepted"] += 1
                ep.learn(r)
                if t.latency > 0:
                    self._later(t.latency, lambda t=t, r=r: self._handle(t, r.msg, r))
                else:
                    self._handle(t, msg, r)

    def _handle(self, t: _SimTug, msg, r) -> None:
        M = self.M
        mid = msg.get_msgId()
        now = time.monotonic()
        src = msg.get_srcSystem()
        if src == t.gcs_sysid:
            t.last_gcs = now    # the keep-alive: anything from the console (setpoints, heartbeats, commands)
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            if msg.type == M.MAV_TYPE_GCS and (t.spec.profile != "rover" or src == t.gcs_sysid):
                t.last_gcs = now
                if t.boot_pending:
                    t.boot_pending = False
                    self._statustext(t, M.MAV_SEVERITY_INFO, "tugsim: booted")
        elif mid == M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET:
            if t.spec.profile != "actuator" or msg.group_mlx != 0 or msg.target_component not in (0, t.spec.component_id):
                t.counters["ignored_mode"] += 1
                return
            c = msg.controls[0]
            self._zero_mark(t, min(1.0, max(0.0, c)) if math.isfinite(c) else 0.0, r, now)
            t.last_sp = now
            t.counters["setpoints"] += 1
            sent = msg.time_usec * 1e-6
            lat = (r.t_kernel if r.t_kernel is not None else r.t) - sent
            if -1e-4 <= lat < 10.0 and len(t.latencies) < 200_000:
                t.latencies.append(max(0.0, lat))
                t.latencies_handler.append(now - sent)
        elif mid == M.MAVLINK_MSG_ID_MANUAL_CONTROL:
            if t.spec.profile != "rover":
                t.counters["ignored_mode"] += 1
                return
            if src != t.gcs_sysid:
                t.counters["ignored_not_gcs"] += 1
                return
            if t.mode != ROVER_MANUAL:
                t.counters["ignored_mode"] += 1
                return
            self._zero_mark(t, min(1.0, max(0.0, msg.z / 1000.0)), r, now)
            t.last_sp = now
            t.counters["setpoints"] += 1
        elif mid == M.MAVLINK_MSG_ID_COMMAND_LONG:
            if msg.target_component not in (0, t.spec.component_id):
                return
            t.counters["commands"] += 1
            self._command(t, msg)
        elif mid == M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            if src != t.gcs_sysid:
                t.counters["ignored_not_gcs"] += 1
                return
            self._station(t, msg)

    @staticmethod
    def _zero_mark(t: _SimTug, command: float, r, now: float) -> None:
        """Set the tug's command; note when it went from non-zero to zero (the kernel's receive stamp of that
        setpoint: `zero_since` in /state, what an e-stop latency is measured against)."""
        if command == 0.0 and t.command != 0.0:
            t.zero_since = r.t_kernel if r.t_kernel is not None else now
        elif command != 0.0:
            t.zero_since = None
        t.command = command

    def _command(self, t: _SimTug, msg) -> None:
        M = self.M
        if msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = msg.param1 >= 0.5
            if arm and t.refuse_arm:
                self._ack(t, msg, M.MAV_RESULT_DENIED)
                self._statustext(t, M.MAV_SEVERITY_CRITICAL, "Arm: refused (pre-arm check)")
                return
            if arm != t.armed:
                t.armed = arm
                if arm:
                    t.command, t.last_sp, t.deadman = 0.0, None, True
                self._statustext(t, M.MAV_SEVERITY_INFO, "Arming motors" if arm else "Disarming motors")
            self._ack(t, msg, M.MAV_RESULT_ACCEPTED)
        elif msg.command == M.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self._ack(t, msg, M.MAV_RESULT_UNSUPPORTED)
                return
            mode = int(msg.param2)
            if t.spec.profile == "rover" and mode not in (ROVER_MANUAL, ROVER_HOLD):
                self._ack(t, msg, M.MAV_RESULT_DENIED)
                return
            t.mode = mode
            self._ack(t, msg, M.MAV_RESULT_ACCEPTED)
        else:
            self._ack(t, msg, M.MAV_RESULT_UNSUPPORTED)

    # Faults --------------------------------------------------------------------------------------------------------
    def _fault(self, action: str, sid: int | None):
        now = time.monotonic()
        if action in ("kill", "restart"):
            t = self.by_sysid[sid]
            if action == "kill" and t.alive:
                t.alive = False
                t.armed = False
                shared = len(self.ep_tugs[id(t.ep)]) > 1
                if not shared:
                    self._unreg(t.ep)
                    t.ep.close()
                self._log(f"tug {sid} ({t.spec.name}, system {sid}) killed")
            elif action == "restart" and not t.alive:
                if t.ep.sock is None:
                    t.ep.open()
                    self._reg(t.ep)
                t.boot()
                t.alive = True
                t.boot_pending = True  # said once the link has a peer again (a udpin endpoint must hear first)
                self._log(f"tug {sid} ({t.spec.name}, system {sid}) restarted")
        elif action == "freeze":
            self.frozen = True
            self._log("tracker frozen")
        elif action == "unfreeze":
            self.frozen = False
            self._log("tracker unfrozen")
        return {"ok": True, "mono": now}

    def _log(self, s: str) -> None:
        if not self.quiet:
            print(f"tugsim: {s}", file=sys.stderr, flush=True)

    def state_dict(self) -> dict:
        x, y, psi, u, v, r = self.state
        tugs = []
        for t in self.tugs:
            tugs.append({"id": t.spec.id, "system_id": t.spec.system_id, "name": t.spec.name, "profile": t.spec.profile,
                         "alive": t.alive, "armed": t.armed, "mode": t.mode, "command": t.command,
                         "zero_since": t.zero_since,
                         "thrust": 0.0 if t.transit is not None else t.thrust(time.monotonic()),
                         "deadman": t.deadman, "refuse_arm": t.refuse_arm,
                         "drop": t.drop, "latency_ms": t.latency * 1e3, "counters": dict(t.counters),
                         "rejected": t.rejected(), "x": float(self.layout.points[t.index][0]),
                         "y": float(self.layout.points[t.index][1]),
                         "alpha_deg": math.degrees(float(self.layout.alpha[t.index])),
                         "transit": None if t.transit is None else {k: v for k, v in t.transit.items() if k != "sent"}})
        return {"mono": time.monotonic(), "t": self.sim_t, "pose": [x, y, math.atan2(math.sin(psi), math.cos(psi))],
                "velocity": [u, v, r], "tugs": tugs,
                "tracker": {"frozen": self.frozen, "sent": self.tracker_sent,
                            "rejected": None if self.tracker_signing is None else
                            dict(self.tracker_signing.rejected)}}

    def latency(self, reset: bool = False) -> dict:
        """Setpoint latency (SET_ACTUATOR_CONTROL_TARGET time_usec = the console's CLOCK_MONOTONIC at send):
        to the tug's socket (the kernel's receive stamp), and to this simulator's handler (adds its own
        scheduling in Python, which a tug's firmware would not have)."""
        lat = np.array([a for t in self.tugs for a in t.latencies]) * 1e3
        lh = np.array([a for t in self.tugs for a in t.latencies_handler]) * 1e3
        per = [np.percentile(np.array(t.latencies) * 1e3, 99) if t.latencies else None for t in self.tugs]
        if reset:
            for t in self.tugs:
                t.latencies, t.latencies_handler = [], []
        if lat.size == 0:
            return {"n": 0}
        return {"n": int(lat.size), "p50_ms": float(np.percentile(lat, 50)), "p99_ms": float(np.percentile(lat, 99)),
                "max_ms": float(lat.max()), "mean_ms": float(lat.mean()),
                "handler_p50_ms": float(np.percentile(lh, 50)), "handler_p99_ms": float(np.percentile(lh, 99)),
                "handler_max_ms": float(lh.max()),
                "p99_ms_per_tug": [None if v is None else round(float(v), 3) for v in per]}


class _ControlServer(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, sim: TugSim, host: str, port: int):
        self.sim = sim
        super().__init__((host, port), _Handler)


class _Handler(BaseHTTPRequestHandler):
    server: _ControlServer

    def log_message(self, *a):  # quiet
        pass

    def _reply(self, code: int, obj) -> None:
        b = json.dumps(obj).encode()
        self.send_response(code)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(b)))
        self.end_headers()
        self.wfile.write(b)

    def _body(self) -> dict:
        n = int(self.headers.get("Content-Length") or 0)
        if not n:
            return {}
        try:
            d = json.loads(self.rfile.read(n))
        except ValueError:
            raise _Bad("the body must be JSON") from None
        if not isinstance(d, dict):
            raise _Bad("the body must be a JSON object")
        return d

    def do_GET(self):
        sim = self.server.sim
        path, _, query = self.path.partition("?")
        try:
            if path == "/state":
                return self._reply(200, sim.call(sim.state_dict))
            if path == "/latency":
                return self._reply(200, sim.call(lambda: sim.latency("reset=1" in query)))
            self._reply(404, {"error": f"no such resource {path}"})
        except Exception as e:
            self._reply(500, {"error": f"{type(e).__name__}: {e}"})

    def do_POST(self):
        sim = self.server.sim
        parts = [p for p in self.path.split("?")[0].split("/") if p]
        try:
            body = self._body()
            if len(parts) == 3 and parts[0] == "tugs" and parts[2] in ("kill", "restart", "refuse_arm"):
                try:
                    sid = int(parts[1])
                except ValueError:
                    raise _Bad(f"tug system id must be a number, got {parts[1]!r}") from None
                if sid not in sim.by_sysid:
                    return self._reply(404, {"error": f"no tug with system id {sid}"})
                if parts[2] == "refuse_arm":
                    on = bool(body.get("on", True))

                    def f():
                        sim.by_sysid[sid].refuse_arm = on
                        return {"ok": True, "mono": time.monotonic()}
                    return self._reply(200, sim.call(f))
                return self._reply(200, sim.call(lambda: sim._fault(parts[2], sid)))
            if parts in (["serial", "unplug"], ["serial", "replug"]):
                url = body.get("endpoint")
                if url is not None and not isinstance(url, str):
                    raise _Bad("endpoint: a pty:PATH endpoint or null (all)")
                return self._reply(200, sim.call(lambda: sim._serial(parts[1], url)))
            if parts == ["tracker", "freeze"] or parts == ["tracker", "unfreeze"]:
                return self._reply(200, sim.call(lambda: sim._fault(parts[1], None)))
            if parts == ["faults"]:
                drop = body.get("drop")
                lat = body.get("latency_ms")
                sids = body.get("tugs")
                if drop is not None and not (isinstance(drop, (int, float)) and 0 <= drop <= 1):
                    raise _Bad("drop: a share between 0 and 1")
                if lat is not None and not (isinstance(lat, (int, float)) and 0 <= lat <= 10000):
                    raise _Bad("latency_ms: between 0 and 10000")
                if sids is not None and (not isinstance(sids, list) or any(s not in sim.by_sysid for s in sids)):
                    raise _Bad("tugs: a list of tug system ids, or null for all")

                def f():
                    for t in sim.tugs:
                        if sids is None or t.spec.system_id in sids:
                            if drop is not None:
                                t.drop = float(drop)
                            if lat is not None:
                                t.latency = float(lat) / 1000.0
                    return {"ok": True, "mono": time.monotonic()}
                return self._reply(200, sim.call(f))
            if parts == ["stop"]:
                self._reply(200, {"ok": True, "mono": time.monotonic()})
                sim.stop()
                return
            self._reply(404, {"error": f"no such action {self.path}"})
        except _Bad as e:
            self._reply(400, {"error": str(e)})
        except Exception as e:
            self._reply(500, {"error": f"{type(e).__name__}: {e}"})


class _Bad(Exception):
    pass


# Command line ------------------------------------------------------------------------------------------------------
def _at(kind):
    def conv(s: str):
        try:
            sid, _, at = s.partition("@")
            v = (int(sid), float(at))
            if not (v[1] >= 0 and math.isfinite(v[1])):
                raise ValueError
            return v
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{kind}: expected SYSID@SECONDS (e.g. 3@5.0), got {s!r}") from None
    return conv


def _host_port(s: str):
    host, _, port = s.rpartition(":")
    try:
        p = int(port)
        if not 0 <= p <= 65535:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"--control: expected HOST:PORT (port 0 = any free), got {s!r}") from None
    return (host or "127.0.0.1", p)


def _seconds(s: str) -> float:
    try:
        v = float(s)
        if v >= 0 and math.isfinite(v):
            return v
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {s!r}")


def add_tugsim_parser(sub) -> argparse.ArgumentParser:
    t = sub.add_parser(
        "tugsim", help="simulate the tug fleet and the barge over MAVLink (hardware-in-the-loop tests)",
        description="Serve one MAVLink endpoint per tug of FLEET.toml and a tracker endpoint, and integrate the "
                    "scenario's barge with the thrust the tugs receive. Faults from the command line or the "
                    "control endpoint (HTTP JSON on loopback: GET /state, POST /tugs/SYSID/kill, ...).")
    t.add_argument("fleet", metavar="FLEET.toml", help="the fleet file (the same one `serve --live` uses)")
    t.add_argument("--scenario", metavar="NAME|FILE",
                   help="barge physics, start pose and camera model (default: the fleet's scenario, else paper-sim)")
    t.add_argument("--control", type=_host_port, metavar="HOST:PORT",
                   help="serve the control endpoint here (port 0: any free port; printed on start)")
    t.add_argument("--physics-hz", type=float, default=100.0, metavar="HZ", help="integration rate (default 100)")
    t.add_argument("--start", metavar="X,Y,PSI_DEG", help="initial barge pose (default: the scenario's start)")
    t.add_argument("--seed", type=int, default=0, help="seed of the camera noise and packet drops")
    t.add_argument("--kill", type=_at("kill"), action="append", default=[], metavar="SYSID@S",
                   help="kill a tug S seconds after start (repeatable)")
    t.add_argument("--restart", type=_at("restart"), action="append", default=[], metavar="SYSID@S",
                   help="restart a killed tug S seconds after start (repeatable)")
    t.add_argument("--freeze-tracker-at", type=_seconds, metavar="S", help="freeze the tracker S seconds after start")
    t.add_argument("--unfreeze-tracker-at", type=_seconds, metavar="S", help="unfreeze it again")
    t.add_argument("--drop", type=float, default=0.0, metavar="P", help="drop this share of packets (0-1) both ways")
    t.add_argument("--latency-ms", type=float, default=0.0, metavar="MS", help="delay every packet both ways")
    t.add_argument("--refuse-arm", type=int, action="append", default=[], metavar="SYSID",
                   help="answer this tug's arming with DENIED (repeatable)")
    t.add_argument("--quiet", action="store_true", help="no log lines on stderr")
    return t


class TugsimError(Exception):
    pass


def build_tugsim(a) -> TugSim:

    try:
        fleet = load_fleet(a.fleet)
    except FleetError as e:
        raise TugsimError(str(e)) from None
    try:
        sc = load_scenario(a.scenario or fleet.scenario or "paper-sim")
    except ScenarioError as e:
        raise TugsimError(str(e)) from None
    if not (0 <= a.drop <= 1):
        raise TugsimError(f"--drop must be a share between 0 and 1, got {a.drop:g}")
    if not (0 <= a.latency_ms <= 10000):
        raise TugsimError(f"--latency-ms must be between 0 and 10000, got {a.latency_ms:g}")
    if not (1 <= a.physics_hz <= 2000):
        raise TugsimError(f"--physics-hz must be between 1 and 2000, got {a.physics_hz:g}")
    start = None
    if a.start:
        try:
            x, y, p = (float(v) for v in a.start.split(","))
            start = (x, y, math.radians(p))
        except ValueError:
            raise TugsimError(f"--start: expected X,Y,PSI_DEG, got {a.start!r}") from None
    sids = set(fleet.sysids())
    sched = []
    for sid, at in a.kill:
        sched.append((at, "kill", sid))
    for sid, at in a.restart:
        sched.append((at, "restart", sid))
    for _, _, sid in sched:
        if sid not in sids:
            raise TugsimError(f"no tug with system id {sid} in {a.fleet} (system ids: {sorted(sids)})")
    for sid in a.refuse_arm:
        if sid not in sids:
            raise TugsimError(f"--refuse-arm: no tug with system id {sid} in {a.fleet}")
    if a.freeze_tracker_at is not None:
        sched.append((a.freeze_tracker_at, "freeze", None))
    if a.unfreeze_tracker_at is not None:
        sched.append((a.unfreeze_tracker_at, "unfreeze", None))
    try:
        fleet.layout(sc.hull)
    except FleetError as e:
        raise TugsimError(str(e)) from None
    return TugSim(fleet, sc, physics_hz=a.physics_hz, seed=a.seed, control=a.control, start_pose=start,
                  quiet=a.quiet, schedule=sched, drop=a.drop, latency_ms=a.latency_ms, refuse_arm=a.refuse_arm)


def run_tugsim(a) -> int:
    """The `tugswarm tugsim` command. Errors: one line on stderr, exit status 2."""

    try:
        sim = build_tugsim(a)
        sim.open()
    except (TugsimError, EndpointError, OSError) as e:
        print(f"tugswarm: error: {e}", file=sys.stderr)
        return 2
    ready = {"tugsim": "ready", "control": None if sim.control_port is None else
             f"{sim.control_addr[0]}:{sim.control_port}", "tugs": len(sim.tugs), "fleet": sim.fleet.name,
             "scenario": sim.scenario.name, "signing": sim.fleet.signing_key is not None}
    print(json.dumps(ready), flush=True)
    if not a.quiet:
        print(f"tugsim: {len(sim.tugs)} tugs of {sim.fleet.name}, scenario {sim.scenario.name}; Ctrl-C to stop",
              file=sys.stderr, flush=True)

    def _term(*_):
        sim.stop()
    try:
        signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not the main thread
        pass
    gc.freeze()   # start-up's objects out of the cyclic GC's reach: its pauses would delay the tugs' heartbeats
    try:
        sim.run()
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tugswarm")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    add_tugsim_parser(sub)
    a = p.parse_args(["tugsim"] + list(sys.argv[1:] if argv is None else argv))
    return run_tugsim(a)


if __name__ == "__main__":
    sys.exit(main())
