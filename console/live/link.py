"""The fleet link: the console's side of MAVLink to every tug and to the tracker.

One I/O thread (`mavlink-io`) owns the receive side and the timers: it decodes what arrives, keeps per-tug
heartbeat age, armed state, mode, packet loss and the last COMMAND_ACK, runs arming / mode commands with
retries, sends the GCS heartbeat and keeps the latest tracker sample. The control loop's thread calls
`send_setpoints` (the stream; sent at once, so setpoint latency is one UDP hop) and reads `status()` /
`tracker()` (immutable values) and `drain_events()`. Nothing is ever sent to a LOST tug except the GCS
heartbeat, which is not a command and is what lets a restarted tug find the console again.

Fail-safe: `fail_safe()` (any thread; the loop's watchdog calls it when the loop stalls) sends every tug a zero
setpoint at once and has the I/O thread keep sending zeros at setpoint_hz until the loop sends setpoints again.
The I/O thread does the same by itself when no setpoint came from the loop for `deadman_s` (0.5 s; the console's
own dead-man, quicker than the tugs' 1 s one, and it keeps working when the loop thread is gone).

Link state from heartbeat age (or any packet's, with `liveness = "any"`): OK below stale_s, STALE below lost_s,
LOST beyond (and before the first heartbeat).

Arming: a COMMAND_ACK ACCEPTED to an arm (disarm) command marks the tug armed (disarmed) at once, so a goal
sent right after `arm()` answers is planned; the tug's next heartbeat confirms it or revokes it (an event).

Trust: a tug's packets are taken only from its configured peer: on a `udpout` link, the tug's address and port
(wire.py drops the rest); behind a router (`udpin`) or on a shared radio (`serial`), its system and component id.
Everything else is counted per reason (`stats()["dropped"]`: wrong_peer, unknown_source, unknown_system,
wrong_component, bad_crc and the signing rejections) and dropped, and only accepted packets teach an endpoint where
a system is. Strangers are sorted out by source address before any parsing: on a `udpin` link, datagrams from an
address no accepted packet came from are parsed at most wire.STRANGER_PARSE_PER_S a second, the rest dropped
unread (unknown_source), so a flood costs a recvfrom each and never starves the learnt peers; the I/O thread
drains each socket in bounded batches (256 datagrams), so one flooded socket cannot starve the others.
Serial radios that go away are reopened by the I/O thread until they are back (`alarms()` says so meanwhile).

Profiles:
  * "actuator" (custom tug firmware): SET_ACTUATOR_CONTROL_TARGET, group 0, controls[0] = normalized command
    (u / u_max with the default linear thrust curve), time_usec = the sender's CLOCK_MONOTONIC in us.
  * "rover" (stock ArduPilot Rover, boat frame): MANUAL mode (MAV_CMD_DO_SET_MODE, custom mode 0) before
    arming, then MANUAL_CONTROL with z = 1000 * command (x = y = r = 0), sent from the GCS system id; the Rover
    accepts it only from MAV_GCS_SYSID (formerly SYSID_MYGCS) and times it out after RC_OVERRIDE_TIME.
"""

from __future__ import annotations

import math
import selectors
import threading
import time
from collections import deque
from concurrent.futures import Future
from dataclasses import dataclass

from .acks import AckedCommands, _Job, _Step
from .fleet import Fleet, TugSpec
from .signing import Signing
from .wire import Waker, make_endpoint, mavlink

__all__ = ["LOST", "OK", "ROVER_MODES", "STALE", "FleetLink", "TrackerSample", "TugStatus"]

OK, STALE, LOST = "OK", "STALE", "LOST"
M = mavlink
ROVER_MODES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW", 7: "SIMPLE",
               10: "AUTO", 11: "RTL", 12: "SMART_RTL", 15: "GUIDED", 16: "INITIALISING"}
_WORLD_FRAMES = {M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD, M.MAV_FRAME_LOCAL_FLU, M.MAV_FRAME_LOCAL_ENU}
SEVERITY_LEVEL = {0: 4, 1: 4, 2: 4, 3: 4, 4: 3, 5: 2, 6: 2, 7: 1}  # MAV_SEVERITY -> foxglove.Log level
FORCE_DISARM = 21196.0


@dataclass(frozen=True)
class TugStatus:
    index: int                     # position in the fleet file (layout order; never shown to an operator)
    system_id: int
    name: str
    profile: str
    link: str                      # OK / STALE / LOST
    heartbeat_age_s: float | None  # None: never heard
    armed: bool
    want_armed: bool               # what the operator last asked for
    mode: str
    packet_loss: float             # fraction lost over the last 5 s (gaps in the tug's sequence numbers)
    packets: int
    packets_lost: int              # since start, from sequence gaps
    last_ack: str | None
    setpoints: int
    command: float                 # last normalized command sent
    seen: bool                     # ever heard
    station: tuple | None = None   # (x, y, vx, vy) m, m/s, barge frame: where the tug last said its contact
                                   # point is and how fast it moves (LOCAL_POSITION_NED, during and after a
                                   # re-grasp transit); None: never

    @property
    def id(self) -> int:
        """The tug's id everywhere in the console: its system id (TugSpec.id)."""
        return self.system_id


@dataclass(frozen=True)
class TrackerSample:
    t: float                       # time.monotonic() when this sample (a new timestamp) arrived
    time_usec: int
    pose: tuple[float, float, float]
    velocity: tuple[float, float, float] | None  # body frame, None if the message has none
    count: int


class _Tug:
    def __init__(self, spec: TugSpec, ep):
        self.spec = spec
        self.ep = ep
        self.last_hb: float | None = None
        self.last_rx: float | None = None
        self.armed = False
        self.want_armed = False
        self.custom_mode: int | None = None
        self.base_mode = 0
        self.seq: int | None = None
        self.rx = 0
        self.lost = 0
        self.win: deque = deque([(0, 0)], maxlen=6)   # (rx, lost) at each of the last seconds
        self.loss = 0.0
        self.last_ack: str | None = None
        self.setpoints = 0
        self.command = 0.0
        self.jobs: deque[_Job] = deque()
        self.unconfirmed: bool | None = None    # armed state set by a COMMAND_ACK, not yet seen in a heartbeat
        self.station: tuple | None = None       # (x, y, vx, vy) from its last LOCAL_POSITION_NED (barge frame)


DEADMAN_S = 0.5
# SET_POSITION_TARGET_LOCAL_NED type_mask of a re-grasp station: use x, y, z and yaw; ignore velocity (bits
# 3-5), acceleration (6-8) and yaw rate (11).
STATION_TYPE_MASK = 0b0000_1001_1111_1000


class FleetLink:
    def __init__(self, fleet: Fleet, *, clock=time.monotonic, deadman_s: float | None = DEADMAN_S) -> None:
        """`deadman_s`: zero setpoints from the I/O thread when the loop sent none for this long (None: off)."""
        self.fleet = fleet
        self.clock = clock
        con = fleet.console
        self.signing = (Signing(fleet.signing_key, fleet.signing_link_id)
                        if fleet.signing_key is not None else None)
        self.endpoints: dict = {}
        for url in [t.endpoint for t in fleet.tugs] + [fleet.tracker.endpoint]:
            if url not in self.endpoints:
                self.endpoints[url] = make_endpoint(url, system_id=con.system_id, component_id=con.component_id,
                                                    signing=self.signing)
        self._streams = [ep for ep in self.endpoints.values() if ep.kind == "serial"]
        self._sysids = {url: {t.system_id for t in fleet.tugs if t.endpoint == url} for url in self.endpoints}
        self.dropped = {"unknown_system": 0, "wrong_component": 0}
        self.tugs = [_Tug(t, self.endpoints[t.endpoint]) for t in fleet.tugs]
        self._route = {(t.spec.endpoint, t.spec.system_id): t for t in self.tugs}
        self.tracker_ep = self.endpoints[fleet.tracker.endpoint]
        # A tracker on a port of its own has one sender: its socket is connected to it once heard, so a flood
        # from strangers is dropped by the kernel and never queued ahead of a pose.
        if self.tracker_ep.kind == "udpin" and all(t.endpoint != fleet.tracker.endpoint for t in fleet.tugs):
            self.tracker_ep.lock_peer = True
        self._tracker: TrackerSample | None = None
        self._tracker_count = 0
        self._tracker_last_usec: int | None = None
        self.events: deque = deque(maxlen=1000)
        self.unknown_packets = 0
        self.acks = AckedCommands(self)   # arm, disarm, set mode: COMMAND_LONG answered by COMMAND_ACK
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._waker = Waker()
        self._sp_period = 1.0 / con.setpoint_hz
        self._next_sp = 0.0
        self._stale, self._lost = con.stale_s, con.lost_s
        self._any = con.liveness == "any"
        self.setpoints_skipped_lost = 0
        self.deadman_s = None if deadman_s is None else float(deadman_s)
        self._sp_lock = threading.Lock()   # the loop's setpoints and the I/O thread's zeros
        self._last_loop_sp: float | None = None   # clock() of the loop's last send_setpoints call
        self._failsafe = False             # fail_safe() asked for zeros until the loop sends again
        self._zeroing = False              # the I/O thread is sending zeros (fail-safe or dead-man)
        self._next_zero = 0.0
        self.zero_setpoints = 0            # zero setpoint rounds sent by the fail-safe / dead-man
        self.immediate_zeros = 0           # zero rounds sent out of schedule by zero_now() (the e-stop)

    # Life cycle -------------------------------------------------------------------------------------------
    def start(self) -> FleetLink:
        opened = []
        try:
            for ep in self.endpoints.values():
                ep.open()
                opened.append(ep)
        except Exception:
            for ep in opened:
                ep.close()
            raise
        self._thread = threading.Thread(target=self._run, name="mavlink-io", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(2.0)
        for ep in self.endpoints.values():
            ep.close()
        self._waker.close()

    def alarms(self) -> list[str]:
        """Standing conditions for the operator: radios not connected, the fleet file's warnings."""
        out = list(self.fleet.warnings)
        for ep in self._streams:
            if not ep.connected:
                out.append(f"radio {ep.url} not connected: {ep.error or 'closed'} (reopening every "
                           f"{ep.reopen_s:g} s); its tugs go LOST")
        return out

    def _wake(self) -> None:
        self._waker.wake()

    # Link state ---------------------------------------------------------------------------------------------
    def link_state(self, tug: _Tug, now: float) -> str:
        last = tug.last_rx if self._any else tug.last_hb
        if last is None:
            return LOST
        age = now - last
        return OK if age < self._stale else (STALE if age < self._lost else LOST)

    def status(self) -> tuple[TugStatus, ...]:
        now = self.clock()
        out = []
        for t in self.tugs:
            s = t.spec
            out.append(TugStatus(
                s.index, s.system_id, s.name, s.profile, self.link_state(t, now),
                None if t.last_hb is None else now - t.last_hb, t.armed, t.want_armed, self._mode(t),
                t.loss, t.rx, t.lost, t.last_ack, t.setpoints, t.command, t.last_hb is not None, t.station))
        return tuple(out)

    def _mode(self, t: _Tug) -> str:
        if t.custom_mode is None:
            return "?"
        if t.spec.profile == "rover":
            return ROVER_MODES.get(t.custom_mode, str(t.custom_mode))
        return str(t.custom_mode)

    def tracker(self) -> TrackerSample | None:
        return self._tracker

    def drain_events(self) -> list[tuple[str, int, str]]:
        out = []
        ev = self.events
        while ev:
            out.append(ev.popleft())
        return out

    def stats(self) -> dict:
        keys = ("rx_packets", "tx_packets", "rejected", "bad_crc", "tx_no_peer", "tx_errors", "wrong_peer",
                "unknown_source")
        total = {k: 0 for k in keys}
        eps = {}
        for url, ep in self.endpoints.items():
            st = ep.stats
            for k in keys:
                total[k] += st[k]
            e = {"rx": st["rx_packets"], "tx": st["tx_packets"], "rejected": st["rejected"],
                 "wrong_peer": st["wrong_peer"], "unknown_source": st["unknown_source"], "bad_crc": st["bad_crc"],
                 "peers": len(ep.peers)}
            if getattr(ep, "lock_peer", False):
                e["locked_to"] = None if ep.locked is None else f"{ep.locked[0]}:{ep.locked[1]}"
            if ep.kind == "serial":
                e |= {"connected": ep.connected, "error": ep.error, "opens": st["opens"],
                      "disconnects": st["disconnects"], "tx_overflow": st["tx_overflow"]}
            elif ep.bound is not None:
                e["bound"] = f"{ep.bound[0]}:{ep.bound[1]}"
            eps[url] = e
        sig = None if self.signing is None else self.signing.counters()
        dropped = {"wrong_peer": total["wrong_peer"], "unknown_source": total["unknown_source"], **self.dropped,
                   "bad_crc": total["bad_crc"]}
        if sig is not None:
            dropped |= sig["rejected"]
        d = {"packets": total, "endpoints": eps, "unknown_packets": self.unknown_packets,
             "dropped": dropped, "dropped_total": sum(dropped.values()),
             "setpoints_skipped_lost": self.setpoints_skipped_lost, "immediate_zeros": self.immediate_zeros,
             "signing": sig, "t": self.clock()}
        return d

    # Setpoints (the loop's thread) ----------------------------------------------------------------------------
    def send_setpoints(self, thrust, *, force: bool = False) -> bool:
        """Send each tug its thrust (N) as a setpoint, at most at setpoint_hz (force: now). LOST tugs get none.
        Called by the loop: it also ends a fail-safe and feeds the console's dead-man."""
        now = self.clock()
        self._last_loop_sp = now
        self._failsafe = False
        if not force and now < self._next_sp:
            return False
        nxt = self._next_sp + self._sp_period
        self._next_sp = nxt if nxt > now - self._sp_period else now + self._sp_period
        with self._sp_lock:
            self._send(thrust, now)
        return True

    def zero_now(self) -> None:
        """A zero setpoint to every tug at once (the e-stop, on the loop's thread), whatever the stream's schedule:
        the tugs are at zero one UDP hop after the e-stop latches, not up to a setpoint period later. The stream
        goes on as before (the loop writes its zeros next)."""
        with self._sp_lock:
            self._send([0.0] * len(self.tugs), self.clock())
        self.immediate_zeros += 1

    def fail_safe(self) -> None:
        """Zero thrust to every tug now, and from the I/O thread at setpoint_hz until the loop sends setpoints
        again (any thread; never waits for the loop)."""
        if not self._failsafe:
            self.events.append(("link", 4, "FAIL-SAFE: the control loop stalled: zero thrust to every tug until "
                                           "it sends setpoints again"))
        self._failsafe = True
        with self._sp_lock:
            self._send([0.0] * len(self.tugs), self.clock())
            self.zero_setpoints += 1
        self._wake()

    def _zero_due(self, now) -> bool:
        if self._failsafe:
            return True
        last = self._last_loop_sp
        return self.deadman_s is not None and last is not None and now - last > self.deadman_s

    def _zero_deadline(self, now) -> float:
        if self._zeroing or self._failsafe:
            return self._next_zero
        last = self._last_loop_sp
        if self.deadman_s is not None and last is not None:
            return last + self.deadman_s + 1e-3
        return now + 1.0

    def _service_zero(self, now) -> None:
        """I/O thread: zero setpoints at setpoint_hz while the fail-safe or the dead-man is on."""
        due = self._zero_due(now)
        if due and not self._zeroing:
            self._zeroing = True
            self._next_zero = now
            if not self._failsafe:
                self.events.append(("link", 4, f"console dead-man: no setpoint from the control loop for "
                                               f"{self.deadman_s:g} s: zero thrust to every tug"))
        elif not due and self._zeroing:
            self._zeroing = False
            self.events.append(("link", 2, "setpoints from the control loop again: zero thrust from the console "
                                           "link ended"))
        if self._zeroing and now >= self._next_zero:
            with self._sp_lock:
                if self._zero_due(self.clock()):   # the loop may have just written
                    self._send([0.0] * len(self.tugs), now)
                    self.zero_setpoints += 1
            self._next_zero = max(self._next_zero + self._sp_period, now)

    def _send(self, thrust, now) -> None:
        t_us = time.monotonic_ns() // 1000
        for t, u in zip(self.tugs, thrust):
            if self.link_state(t, now) == LOST:
                self.setpoints_skipped_lost += 1
                continue
            s = t.spec
            c = s.command(float(u))
            if s.profile == "actuator":
                msg = M.MAVLink_set_actuator_control_target_message(t_us, 0, s.system_id, s.component_id,
                                                                    [c, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            else:
                msg = M.MAVLink_manual_control_message(s.system_id, 0, 0, int(round(1000.0 * c)), 0, 0)
            if t.ep.send(msg, s.system_id):
                t.setpoints += 1
                t.command = c

    def send_station(self, index: int, x: float, y: float, yaw: float) -> bool:
        """Send tug `index` its re-grasp station (the loop's thread): SET_POSITION_TARGET_LOCAL_NED with x, y the
        contact point in the barge's body frame (m), z 0, yaw the push direction in that frame (rad),
        coordinate_frame MAV_FRAME_BODY_OFFSET_NED, type_mask STATION_TYPE_MASK (position and yaw only). The
        tug goes there along the hull (pushing nothing) and reports LOCAL_POSITION_NED (its contact point, the
        same frame, with its velocity along the hull: 0 once there) on the way and on arrival. False if the tug
        is LOST (nothing sent)."""
        t = self.tugs[index]
        now = self.clock()
        if self.link_state(t, now) == LOST:
            return False
        s = t.spec
        msg = M.MAVLink_set_position_target_local_ned_message(
            int(time.monotonic() * 1000) & 0xFFFFFFFF, s.system_id, s.component_id, M.MAV_FRAME_BODY_OFFSET_NED,
            STATION_TYPE_MASK, float(x), float(y), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, float(yaw), 0.0)
        with self._sp_lock:
            return bool(t.ep.send(msg, s.system_id))

    # Commands (any thread) -------------------------------------------------------------------------------------
    def arm(self, indices=None, arm: bool = True, *, force: bool = False) -> Future:
        """Arm (or disarm) tugs; the Future gives {"tugs": [...per-tug result...]}. LOST tugs are skipped."""
        idx = range(len(self.tugs)) if indices is None else list(indices)
        now = self.clock()
        futures, out = [], []
        for i in idx:
            t = self.tugs[i]
            s = t.spec
            if self.link_state(t, now) == LOST:
                out.append({"id": s.id, "name": s.name, "system_id": s.system_id, "result": "SKIPPED",
                            "reason": "link LOST"})
                continue
            t.want_armed = bool(arm)
            steps = []
            if arm and s.profile == "rover" and t.custom_mode != 0:
                steps.append(_Step(M.MAV_CMD_DO_SET_MODE, (float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), 0.0),
                                   "set MANUAL"))
            steps.append(_Step(M.MAV_CMD_COMPONENT_ARM_DISARM,
                               (1.0 if arm else 0.0, FORCE_DISARM if (force and not arm) else 0.0),
                               "arm" if arm else "disarm"))
            job = _Job(steps, "arm" if arm else "disarm")
            futures.append((i, job.future))
            self.acks.submit(t, job)
        self._wake()
        result: Future = Future()
        if not futures:
            result.set_result({"tugs": out})
            return result
        order = {t.spec.id: k for k, t in enumerate(self.tugs)}   # answers in layout order
        pending = [len(futures)]
        lock = threading.Lock()

        def done(_f):
            with lock:
                pending[0] -= 1
                if pending[0]:
                    return
            res = list(out) + [f.result() for _, f in futures]
            result.set_result({"tugs": sorted(res, key=lambda r: order[r["id"]])})

        for _, f in futures:
            f.add_done_callback(done)
        return result

    # The I/O thread -------------------------------------------------------------------------------------------
    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._waker.r, selectors.EVENT_READ, None)
        registered: dict = {}      # endpoint -> the descriptor registered for it
        for ep in self.endpoints.values():
            if ep.sock is not None:
                sel.register(ep.sock, selectors.EVENT_READ, ep)
                registered[ep] = ep.sock
        hb_period = 1.0 / self.fleet.console.heartbeat_hz
        clock = self.clock
        next_hb = clock()
        next_house = next_hb + 1.0
        streams = self._streams
        next_stream = next_hb if streams else float("inf")
        events = self.events
        for ep in streams:
            events.extend(ep.take_events())
        try:
            while not self._stop.is_set():
                now = clock()
                deadline = min(next_hb, next_house, self.acks.next_deadline(now), self._zero_deadline(now), next_stream)
                for key, _ in sel.select(max(0.0, deadline - now)):
                    ep = key.data
                    if ep is None:
                        self._waker.drain()
                        continue
                    for r in ep.receive(learn=False):
                        if self._dispatch(ep, r):
                            ep.learn(r)
                now = clock()
                if streams:   # serial radios: close what failed, reopen what is due, write what was held back
                    next_stream = now + 1.0
                    for ep in streams:
                        if ep.due(now):
                            fd = registered.pop(ep, None)
                            if fd is not None:
                                sel.unregister(fd)
                            next_stream = min(next_stream, ep.service(now))
                            if ep.sock is not None:
                                sel.register(ep.sock, selectors.EVENT_READ, ep)
                                registered[ep] = ep.sock
                            events.extend(ep.take_events())
                        elif ep.sock is None:
                            next_stream = min(next_stream, ep._next_open)
                        else:
                            ep.flush()
                now = clock()
                self.acks.take_requests()
                self.acks.service(now)
                self._service_zero(now)
                if now >= next_hb:
                    self._heartbeat()
                    next_hb += hb_period
                    if next_hb < now:
                        next_hb = now + hb_period
                if now >= next_house:
                    self._housekeeping()
                    next_house = now + 1.0
        except Exception as e:  # pragma: no cover - must never die silently
            self.events.append(("fault", 4, f"MAVLink I/O thread failed: {type(e).__name__}: {e}"))
            raise
        finally:
            sel.close()

    def _heartbeat(self) -> None:
        msg = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)
        for ep in self.endpoints.values():
            ep.send(msg)

    def _housekeeping(self) -> None:
        for t in self.tugs:  # loss over the last 5 s, from gaps in the tug's MAVLink sequence numbers
            t.win.append((t.rx, t.lost))
            r0, l0 = t.win[0]
            dr, dl = t.rx - r0, t.lost - l0
            t.loss = dl / (dr + dl) if dr + dl > 0 else t.loss
        ep = self.tracker_ep
        if getattr(ep, "lock_peer", False):
            said = ep.check_lock(time.monotonic())   # (receive stamps packets with time.monotonic())
            if said is not None:
                self.events.append(("link", 2, f"tracker {said}"))

    def _dispatch(self, ep, r) -> bool:
        """Take one packet; False (counted in `dropped`) if it is not from a system this endpoint serves."""
        msg = r.msg
        sid = msg.get_srcSystem()
        tug = self._route.get((ep.url, sid))
        mt = msg.get_msgId()
        if tug is not None:
            if msg.get_srcComponent() != tug.spec.component_id:
                self.dropped["wrong_component"] += 1   # another component of the tug's system: not its autopilot
                return False
            self._seq(tug, msg.get_seq())
            tug.last_rx = r.t
            if mt == M.MAVLINK_MSG_ID_HEARTBEAT:
                if msg.type == M.MAV_TYPE_GCS:
                    return False
                tug.last_hb = r.t
                was = tug.armed
                tug.base_mode = msg.base_mode
                tug.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                tug.custom_mode = msg.custom_mode
                if tug.unconfirmed is not None and tug.unconfirmed != tug.armed and not tug.jobs:
                    self.events.append(("tug", 4, f"tug {tug.spec.id} ({tug.spec.name}): its heartbeat says "
                                                  f"{'armed' if tug.armed else 'disarmed'} although the "
                                                  f"{'arm' if tug.unconfirmed else 'disarm'} command was ACCEPTED"))
                elif was != tug.armed:
                    self.events.append(("tug", 2, f"tug {tug.spec.id} ({tug.spec.name}) "
                                                  f"{'armed' if tug.armed else 'disarmed'}"))
                if not tug.jobs:
                    tug.unconfirmed = None
            elif mt == M.MAVLINK_MSG_ID_COMMAND_ACK:
                self.acks.ack(tug, msg, r.t)
            elif mt == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                if all(math.isfinite(v) for v in (msg.x, msg.y, msg.vx, msg.vy)):
                    tug.station = (float(msg.x), float(msg.y), float(msg.vx), float(msg.vy))
            elif mt == M.MAVLINK_MSG_ID_STATUSTEXT:
                text = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else str(msg.text)
                self.events.append(("statustext", SEVERITY_LEVEL.get(msg.severity, 2),
                                    f"tug {tug.spec.id} ({tug.spec.name}): {text}"))
            return True
        if ep is self.tracker_ep:
            tsid = self.fleet.tracker.system_id
            if tsid == sid or (tsid is None and sid not in self._sysids[ep.url]):
                if mt == M.MAVLINK_MSG_ID_ODOMETRY or mt == M.MAVLINK_MSG_ID_ATT_POS_MOCAP:
                    self._track(msg, mt, r.t)
                return True   # the tracker's (its heartbeat too): its address may be learnt
        self.unknown_packets += 1
        self.dropped["unknown_system"] += 1
        return False

    @staticmethod
    def _seq(t: _Tug, seq: int) -> None:
        if t.seq is not None:
            gap = (seq - t.seq - 1) % 256
            if gap < 128:
                t.lost += gap
        t.seq = seq
        t.rx += 1

    def _track(self, msg, mt, now) -> None:
        tu = int(msg.time_usec)
        if tu == self._tracker_last_usec and tu != 0:
            return  # the same sample again (a frozen tracker): not news
        self._tracker_last_usec = tu
        w, qx, qy, qz = msg.q
        yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        vel = None
        if mt == M.MAVLINK_MSG_ID_ODOMETRY:
            vx, vy, r = msg.vx, msg.vy, msg.yawspeed
            if math.isfinite(vx) and math.isfinite(vy) and math.isfinite(r):
                if msg.child_frame_id in _WORLD_FRAMES:
                    c, s = math.cos(yaw), math.sin(yaw)
                    vx, vy = c * vx + s * vy, -s * vx + c * vy
                vel = (float(vx), float(vy), float(r))
        self._tracker_count += 1
        self._tracker = TrackerSample(now, tu, (float(msg.x), float(msg.y), yaw), vel, self._tracker_count)
