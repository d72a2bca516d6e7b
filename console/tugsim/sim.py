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

import heapq
import math
import queue
import random
import selectors
import sys
import threading
import time
from concurrent.futures import Future

import numpy as np

from console.live.wire import Waker, make_endpoint
from console.live.wire import mavlink as M
from engine.placement import Perimeter

from .control import _ControlServer
from .errors import TugsimError, _Bad
from .tracker import Tracker
from .tug import ROVER_HOLD, ROVER_MANUAL, _SimTug

__all__ = ["TugSim", "TugsimError"]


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
        self.tracker = Tracker(fleet, scenario, self.endpoints, key, seed)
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
    def open(self) -> TugSim:
        for ep in self.endpoints.values():
            ep.open()
        if self.tracker.ep not in self.endpoints.values():
            self.tracker.ep.open()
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
        self.tracker.ep.close()
        self._waker.close()

    def _serial(self, action: str, url) -> dict:
        """Unplug / replug simulated radios (pty endpoints): all, or the one at `url`."""
        eps = [ep for ep in dict.fromkeys([*list(self.endpoints.values()), self.tracker.ep])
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
        reg(self.tracker.ep)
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
                    _at, action, sid = self._schedule.pop(0)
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
                    self.tracker.publish(self.state)
                    next_tr += self.tracker.period
                    if next_tr < now:
                        next_tr = now + self.tracker.period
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

    # MAVLink in ---------------------------------------------------------------------------------------------------
    def _receive(self, ep) -> None:
        if ep is self.tracker.ep and id(ep) not in self.ep_tugs:
            for r in ep.receive(learn=False):
                if self.tracker.signing is None or self.tracker.signing.verify(r.frame).ok:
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
            self.tracker.frozen = True
            self._log("tracker frozen")
        elif action == "unfreeze":
            self.tracker.frozen = False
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
                "tracker": self.tracker.state()}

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

