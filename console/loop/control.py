"""The control loop: the one thread that owns all mutable mission state.

Everything else (REST handlers, the Viser scene, live links) talks to the loop in two ways only:
  * `submit(command)` puts a command on a thread-safe queue and returns a Future; the loop applies queued
    commands at the start of its next tick and resolves the Future with a result or a `Refused` error;
  * `snapshot` is the latest immutable `Snapshot`, replaced (never mutated) once per tick.

The loop's thread (console/loop/schedule.py) ticks on its clock (console/loop/clock.py): by default in real time at a fixed rate on absolute deadlines
(so it never drifts); a tick that starts late is counted as late, and a loop that falls a whole period behind
re-anchors its schedule and counts every period it missed. `WallClock(speed=X)` runs a simulated mission X times
faster than real time (serve --speed) and `LockstepClock()` ticks as fast as the machine steps (tests).

Commands in (console/loop/authority.py, `loop.commands`): exactly one station is in command (`TakeCommand`, or
the first accepted command while nobody is); `EStop` is accepted from every station, always; goals of one station
queued in one tick are coalesced to the newest, a drag's SetTug / a slider's SetGains applied once. While the e-stop
is latched, goals, holds and sim resets are refused (409 "e-stop latched: reset first").

Parts: the loop holds its parts as objects, each with a small face: `commands` (authority.py), `schedule`
(schedule.py), `recording` (recorder.py), `watch` (watch.py), `publisher` (publish.py), `tugset` (tugs.py),
`environment` (environment.py), `stall` (stall.py), `routes` (route.py), `placement` (placement.py),
`supervision` (supervision.py: the live fleet). The loop itself keeps the mission (goal, hold, e-stop, gains,
estimates, sim reset) and the tick.

Modes: "hold", "track" (a planned goal), "regulate" (a regulate goal), "on_station" (a track or regulate goal
reached: the reference at the goal and the barge within STATION_POSITION_M, STATION_HEADING_DEG and at rest; off
station again beyond twice that, back to track / regulate with a warning), "estop", "safe" (live).

Alarms: every tick the loop states its conditions (e-stop, closure, saturation per tug with hysteresis, live link
troubles, recording and plant faults, estimates held at a bound of the projection, excursions off station, on
station as info) to its `alarm_book` (console/loop/alarms.py), which keeps the alarm list with acknowledgement
(`AckAlarms`, from any station) and records every change on /events. `ResetEstimates` puts the drag estimates
back to the scenario's `drag_initial`. `history` keeps the charts' signals of the last 10 minutes.

The loop never dies silently: every call a tick makes into the plant, the recorder or the autopilot is contained.
A failure raises an alarm in the snapshot (and an event) and the loop goes on: plant read failure -> zero thrust
that tick; recorder failure (e.g. disk full) or a recordings folder that disappears or turns unwritable ->
"recording stopped: <reason>", the loop goes on without recording and, given a `recorder_factory`, tries a new
recording file every `RECORDER_RETRY_S` seconds, or `DISK_FULL_RETRY_S` (once a minute) while the disk is full
(the alarm clears when that works); a recording that failed before its first tick is removed (writer.py).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import replace
from typing import Any

import numpy as np

from console.state import Snapshot
from engine import Autopilot, Layout, Scenario, Unreachable, build_autopilot
from engine.heading import pose_text

from .alarms import AlarmBook
from .authority import CommandDesk
from .clock import Clock, WallClock
from .commands import (
    LATCHED,
    AckAlarms,
    Command,
    EStop,
    EStopReset,
    Hold,
    Refused,
    ResetEstimates,
    ResetSim,
    SetGains,
    SetGoal,
)
from .dispatch import handlers
from .environment import EnvironmentPart
from .history import HistoryRing, Sample
from .placement import Placement
from .plant import Measurement, Plant, SimPlant, sim_identities
from .publish import SnapshotPublisher
from .recorder import DISK_FULL_RETRY_S, FOLDER_CHECK_S, RECORDER_RETRY_S, RecorderSupervisor, reason_of
from .route import Routes, sample_path
from .schedule import TickSchedule
from .stall import StallAlarm
from .supervision import LiveSupervision
from .tugs import Tug as _Tug
from .tugs import TugSet
from .tugs import ids_text as _ids_text
from .watch import (
    SAT_ON_S,
    STATION_HEADING_DEG,
    STATION_POSITION_M,
    STATION_RATE_DEG_S,
    STATION_SPEED_M_S,
    AlarmWatch,
    estimates_text,
)

__all__ = [
    "DISK_FULL_RETRY_S",
    "FOLDER_CHECK_S",
    "RECORDER_RETRY_S",
    "SAT_ON_S",
    "STATION_HEADING_DEG",
    "STATION_POSITION_M",
    "STATION_RATE_DEG_S",
    "STATION_SPEED_M_S",
    "ControlLoop",
]

FAULT_HOLD_S = 10.0      # an internal-fault alarm stays this long after its last occurrence

def _identities(plant: Any, n: int) -> list[tuple[int, str]]:
    """(id, name) per tug in layout order: the plant's (a live fleet's system ids and names), else 1..n."""
    ids = list(plant.tug_identities(n))
    if len(ids) != n or len({int(i) for i, _ in ids}) != n:
        ids = sim_identities(n)
    return [(int(i), str(name)) for i, name in ids]


class ControlLoop:
    """Owns plant, autopilot, tug set and modes; see the module docstring for how others reach it."""

    def __init__(self, scenario: Scenario, *, rate_hz: float = 50.0, plant: Plant | None = None,
                 recorder: Any = None, allocator: str | None = None,
                 recorder_factory: Callable[[], Any] | None = None, clock: Clock | None = None) -> None:
        """`clock` (console.loop.clock) paces the loop's thread and times its own timers: `WallClock()` (real
        time, the default), `WallClock(speed=X)` (simulated plants only: X times real time) or `LockstepClock()`
        (each tick as soon as the previous one is done). `recorder`: a Recorder to write to (the caller's);
        `recorder_factory`: opens a new Recorder (a new file) whenever the loop needs one: at start if `recorder`
        is None, after a sim reset, and to resume after a recording failure. Recorders the loop replaces are closed by the loop; `self.recorder` is the current
        one (None while recording is stopped) and `close_recorder()` closes it at shutdown."""
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 200.0):
            raise ValueError(f"rate: must be between 1 and 200 Hz, got {rate_hz!r}")
        self.clock: Clock = clock if clock is not None else WallClock()
        self.scenario = scenario
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.stall = StallAlarm(self, self.dt)   # a frozen loop as a latched alarm (console/loop/stall.py)
        # the thread; `step` looked up per tick, so a wrapped loop.step (a test's slow tick) is the one that runs
        self.schedule = TickSchedule(self.clock, self.dt, step=lambda: self.step(), event=self.event,
                                     fault=self._internal_fault, stall_tick=self.stall.tick)
        self.allocator_name = allocator or scenario.allocator
        self.plant = plant if plant is not None else SimPlant(scenario, self.dt)
        self.recording = RecorderSupervisor(self.clock, self.rate_hz, event=self.event,
                                            write_scene=self._record_scene, recorder=recorder,
                                            factory=recorder_factory)
        if self.plant.kind == "live" and self.clock.speed != 1.0:
            raise ValueError(f"clock: a {self.plant.kind} plant runs in real time only, not on {self.clock!r}")
        #: External conditions for the alarm list (e.g. the API's failed sign-ins): callables returning
        #: Conditions, called once a tick on the loop thread; a failing one is skipped (never stops the loop).
        self.condition_sources: list[Callable[[], Any]] = []
        self._events: deque = deque(maxlen=100)
        self.tugset = TugSet(self)                 # SetTug, AddTug, RemoveTug (console/loop/tugs.py)
        self.publisher = SnapshotPublisher(self)   # loop state -> the tick's Snapshot (console/loop/publish.py)
        self.environment = EnvironmentPart(self)   # current and wind, consequence analysis (environment.py)
        self.routes = Routes(self)                 # routes and their legs (console/loop/route.py)
        self.placement = Placement(self)           # suggestions and the live re-grasp (console/loop/placement.py)
        self.supervision = LiveSupervision(self)   # live links -> allocation, safe state (supervision.py)
        self.t = 0.0
        self.commands = CommandDesk(event=self.event, now=lambda: self.t)   # commands in (console/loop/authority.py)
        # Faults the loop contains: latched or condition alarms by key -> text.
        self._alarm: dict[str, str] = {}
        self._fault_until = 0.0
        self._faults = 0
        self._reset_meas: Measurement | None = None
        self._answers: list = []
        self._last_meas: Measurement | None = None
        # Alarms and the charts' history outlive a sim reset (the history restarts with the new timeline).
        self.alarm_book = AlarmBook(lambda kind, level, message: self.event(kind, message, level))
        self.history = HistoryRing()
        self.commands.handlers = handlers(self)
        self._init_state()
        self._meas_pose = tuple(scenario.mission.start)
        if self.recorder is None and recorder_factory is not None:
            self.recording.open("start")
        self._snapshot = self.publisher.make(None, np.zeros(len(self._tugs)))

    # Public, thread-safe -----------------------------------------------------------------------------
    @property
    def snapshot(self) -> Snapshot:
        return self._snapshot

    def submit(self, cmd: Command) -> Future:
        return self.commands.submit(cmd)

    def call(self, cmd: Command, timeout: float = 2.0) -> Any:
        """Submit and wait (for callers that are not on an event loop). Raises Refused."""
        return self.submit(cmd).result(timeout)

    def start(self) -> ControlLoop:
        self.schedule.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self.schedule.stop(timeout)

    def close_recorder(self, timeout: float = 10.0) -> None:
        """Close the current recording and wait (bounded) for those the loop let go of (call after `stop()`)."""
        self.recording.close(timeout)

    # The recording's part (console/loop/recorder.py), by its old names: serve and Foxglove live tee them.
    @property
    def recorder(self) -> Any:
        return self.recording.recorder

    @recorder.setter
    def recorder(self, rec: Any) -> None:
        self.recording.recorder = rec

    @property
    def recorder_factory(self) -> Callable[[], Any] | None:
        return self.recording.factory

    @recorder_factory.setter
    def recorder_factory(self, f: Callable[[], Any] | None) -> None:
        self.recording.factory = f

    @property
    def taps(self) -> list:
        return self.recording.taps

    @property
    def running(self) -> bool:
        return self.schedule.running

    # State (loop thread only) -------------------------------------------------------------------------
    def _init_state(self) -> None:
        sc = self.scenario
        L = sc.layout
        # One identity per tug: the plant's (a live fleet: each tug's system id and name), else a stable 1-based id
        # in the scenario's order named tug-<id>. Tugs added later get the next free id; ids are never reused
        # within a run (a sim reset starts a new run, and a new recording, with the scenario's ids).
        ids = _identities(self.plant, L.n)
        self._tugs = [_Tug(ids[i][0], (float(L.points[i, 0]), float(L.points[i, 1])), float(L.alpha[i]),
                           float(L.u_max[i]), True, ids[i][1]) for i in range(L.n)]
        self.tugset.next_id = max([t.id for t in self._tugs], default=0) + 1
        self.autopilot: Autopilot = build_autopilot(sc, allocator=self.allocator_name, dt=self.dt)
        self._gains0 = self._gains()   # the scenario's gains: what gains_warning judges against
        self.t = 0.0
        self.k = 0
        self.estop = False
        self.mode = "hold"
        self.goal: tuple | None = None
        self.plan: dict | None = None
        # (the plan dict it belongs to, its samples): valid while that dict is self.plan
        self._plan_path: tuple[dict, tuple] | None = None
        self.publisher.closure_alarm = False
        self._link = np.ones(L.n, dtype=bool)
        self._last_u = np.zeros(L.n)
        self.supervision.reset(L.n)
        # Watched for the alarm list (issue 13): saturation per tug id, estimates at a bound, on / off station.
        self.watch = AlarmWatch(self.event)     # console/loop/watch.py
        self.placement.reset()

    def _layout(self, tugs: Sequence[_Tug] | None = None) -> Layout:
        tugs = self._tugs if tugs is None else tugs
        return Layout(np.array([t.point for t in tugs]).reshape(-1, 2), np.array([t.alpha for t in tugs]),
                      np.array([t.u_max for t in tugs]))

    def _mask(self, tugs: Sequence[_Tug] | None = None, link: np.ndarray | None = None) -> np.ndarray:
        tugs = self._tugs if tugs is None else tugs
        link = self._link if link is None else link
        return np.array([t.enabled for t in tugs], dtype=bool) & link

    def event(self, kind: str, message: str, level: int = 2) -> None:
        ev = {"t": self.t, "kind": kind, "level": level, "message": message}
        self._events.append(ev)
        self._record("event", self.t, message, kind=kind, level=level)

    def _record(self, method: str, *args: Any, **kw: Any) -> None:
        self.recording.record(method, *args, **kw)

    def _record_scene(self) -> None:
        self._record("scene", self.t, self.scenario.hull.vertices.tolist(),
                     [{"id": t.id, "name": t.name, "x": t.point[0], "y": t.point[1],
                       "alpha_deg": math.degrees(t.alpha), "u_max": t.u_max, "enabled": t.enabled}
                      for t in self._tugs])

    # Plant (every call contained) -------------------------------------------------------------------------
    def _condition(self, key: str, alarm: str | None, kind: str, ok_message: str) -> None:
        """Raise (alarm text) or clear (None) a condition alarm, with an event on each change."""
        was = self._alarm.get(key)
        if alarm is not None:
            if was is None:
                self.event(kind, alarm, 4)
            self._alarm[key] = alarm
        elif was is not None:
            del self._alarm[key]
            self.event(kind, ok_message, 2)

    def _read(self) -> Measurement | None:
        try:
            meas = self.plant.read()
        except Exception as e:
            self._condition("plant_read", f"plant read failed: {type(e).__name__}: {reason_of(e)}: thrust zero",
                            "plant", "")
            return None
        self._condition("plant_read", None, "plant", "plant read works again")
        return meas

    def _write(self, u: np.ndarray) -> None:
        try:
            self.plant.write(u, self.dt)
        except Exception as e:
            self._condition("plant_write", f"plant write failed: {type(e).__name__}: {reason_of(e)}", "plant", "")
            return
        self._condition("plant_write", None, "plant", "plant write works again")

    def _internal_fault(self, where: str, e: BaseException) -> None:
        self._faults += 1
        alarm = f"control loop fault in {where}: {type(e).__name__}: {reason_of(e)}"
        if "fault" not in self._alarm:
            try:
                self.event("fault", alarm + " (contained; the loop goes on)", 4)
            except Exception:
                pass
        self._alarm["fault"] = alarm
        self._fault_until = self.clock.now() + FAULT_HOLD_S

    # Commands ------------------------------------------------------------------------------------------
    def _cmd_SetGoal(self, c: SetGoal) -> Any:
        goal = (c.x, c.y, c.psi)
        if self.estop:
            raise Refused(409, LATCHED)
        if self.supervision.safe:
            raise Refused(409, "safe state: the remaining tugs have no force closure; accept returning tugs "
                               "(POST /api/tugs/{id}/accept) first")
        if self.supervision.blind:
            raise Refused(409, "no fresh pose from the tracker: goals wait until it is back")
        if (rg := self.placement.rg) is not None and rg["state"] == "moving":
            raise Refused(409, f"re-grasp {rg['id']} under way: tugs are moving to new stations; the "
                               f"mission resumes when they are on station")
        if self.supervision.status is not None and not self.autopilot.closure:
            why = self.supervision.unavailable_tugs()   # the real cause first (not armed, LOST, not accepted back)
            self.event("refusal", f"goal {pose_text(c.x, c.y, c.psi)} refused: {why}", 3)
            raise Refused(409, f"{why}: the swarm has no force closure without them")
        try:
            if c.regulate:
                self.autopilot.regulate(self.t, goal, start=self._meas_pose)
                plan = {"duration_s": 0.0, "regulate": True, "goal": list(goal), "slowed": False}
            else:
                plan = self.autopilot.set_goal(self.t, self._meas_pose, goal).as_dict()
        except Unreachable as e:
            self.event("refusal", f"goal {pose_text(c.x, c.y, c.psi)} refused: {e}", 3)
            raise Refused(422, str(e)) from None
        start = tuple(self._meas_pose)
        self.goal, self.plan = goal, plan
        self._plan_path = None if c.regulate else (plan, sample_path(self.autopilot.trajectory))
        self.mode = "estop" if self.estop else ("regulate" if c.regulate else "track")
        self.watch.excursion = None
        if not c.regulate:
            self.routes.of_goal(start, goal, plan, c.source)   # a goal is a one-leg route (console.loop.route)
        self.event("goal", f"goal {pose_text(c.x, c.y, c.psi)} from {c.source}: "
                           f"{plan['duration_s']:.1f} s" + (" (slowed for capability)" if plan.get("slowed") else ""))
        return plan

    def _cmd_Hold(self, c: Hold) -> Any:
        if self.estop:
            raise Refused(409, LATCHED)
        p = self._meas_pose
        self.autopilot.regulate(self.t, p)
        self.goal, self.plan = tuple(p), None
        if not self.estop:
            self.mode = "safe" if self.supervision.safe else "hold"
        self.watch.excursion = None
        self.event("hold", f"hold at {pose_text(*p)} from {c.source}")
        return {"goal": list(p)}

    def _cmd_EStop(self, c: EStop) -> Any:
        if not self.estop:
            self.estop = True
            self.mode = "estop"
            self.watch.excursion = None
            try:
                self.plant.zero_now()   # live: the zero goes now, not at the setpoint stream's next period
            except Exception as e:
                self._internal_fault("the e-stop's immediate zero", e)
            self.event("estop", f"E-STOP from {c.source}: all thrust zero until reset", 4)
        return {"estop": True}

    def _cmd_EStopReset(self, c: EStopReset) -> Any:
        if self.estop:
            self.estop = False
            p = self._meas_pose
            self.autopilot.regulate(self.t, p)  # resume by holding where we are, never the old path
            if self.autopilot.estimator is not None:
                self.autopilot.estimator.reset(p)
            self.goal, self.plan, self.mode = tuple(p), None, "safe" if self.supervision.safe else "hold"
            self.event("estop", f"e-stop reset from {c.source}: holding position", 2)
        return {"estop": False}

    def _cmd_AckAlarms(self, c: AckAlarms) -> Any:
        station = str(c.station or "api")
        try:
            res = self.alarm_book.acknowledge(c.ids, station, self.t, time.time())
        except KeyError as e:
            missing = ", ".join(str(i) for i in e.args[0])
            raise Refused(404, f"no alarm {missing} in the active list (GET /api/alarms)") from None
        return res | {"station": station}

    def _cmd_ResetEstimates(self, c: ResetEstimates) -> Any:
        if self.estop:
            raise Refused(409, LATCHED)
        ctl = self.autopilot.controller
        was = list(ctl.th_hat)
        ctl.reset_estimate(self.scenario.controller.drag_initial)
        self.watch.reset_estimates(self.t)
        now = list(ctl.th_hat)
        self.event("estimate", f"drag estimates reset from {c.source}: {estimates_text(was)} -> {estimates_text(now)}")
        return {"drag_estimate": now}

    def _cmd_SetGains(self, c: SetGains) -> Any:
        try:
            self.autopilot.controller.set_gains(kp=c.kp, kr=c.kr, gamma=c.gamma)
        except ValueError as e:
            raise Refused(422, str(e)) from None
        ctl = self.autopilot.controller
        self.event("gains", f"gains kp {ctl.kp:g}, kr {ctl.kr:g}, gamma {list(ctl.gamma)} from {c.source}")
        return self._gains()

    def _gains(self) -> dict:
        ctl = self.autopilot.controller
        return {"kp": ctl.kp, "kr": ctl.kr, "gamma": list(ctl.gamma)}

    def _cmd_ResetSim(self, c: ResetSim) -> Any:
        """Back to the scenario's start: a new timeline (t = 0) in a new recording file, the hold setpoint,
        trajectory, velocity estimator and adaptive estimates re-initialised at the NEW pose (the measurement this
        tick started with is the old pose: it is replaced by a fresh read). The latch and the commander stay."""
        if not isinstance(self.plant, SimPlant):
            raise Refused(409, "reset is only for the simulated plant")
        if self.estop:
            raise Refused(409, LATCHED)
        self.event("reset", f"simulation reset to the scenario's start from {c.source}"
                            + ("; this recording ends here" if self.recorder is not None else ""))
        self.plant.reset()
        self.plant.set_layout(self.scenario.layout)
        self._init_state()
        meas = self.plant.read()
        p = tuple(float(a) for a in meas.pose)
        self._meas_pose = p
        self._reset_meas = meas           # this tick goes on with the new pose, not the one it read before
        ap = self.autopilot
        ap.regulate(self.t, p)            # hold where the barge now is
        if ap.estimator is not None:
            ap.estimator.reset(p)
        self.recording.new_timeline()     # a new file for the new timeline (console/loop/recorder.py)
        self.event("reset", f"simulation reset to the scenario's start from {c.source}: holding at "
                            f"{pose_text(*p)}")
        return {"t": self.t}

    # The tick ------------------------------------------------------------------------------------------
    def step(self) -> Snapshot:
        """One tick (also callable directly, without the thread, e.g. in tests). Never raises: a fault in any
        part is contained (an alarm and an event) and a snapshot is published anyway."""
        t_start = time.perf_counter()
        self._answers = []
        self._wrote = False
        self._cmds_done = False
        k0 = self.k
        try:
            snap = self._tick(t_start)
        except Exception as e:
            self._internal_fault("the tick", e)
            snap = self._fallback(k0)
        finally:
            # Commands see this tick's measurement; their answers are released only once this tick's snapshot is
            # published, so a caller that reads the state after an answer sees the command's effect (e-stop: zero).
            answers, self._answers = self._answers, []
            for fut, value, exc in answers:
                try:
                    if exc is not None:
                        fut.set_exception(exc)
                    else:
                        fut.set_result(value)
                except Exception:  # an already-resolved or cancelled future
                    pass
        return snap

    def _fallback(self, k0: int) -> Snapshot:
        """After a fault in the tick: zero thrust if nothing was written, time advanced, a snapshot published."""
        if not self._cmds_done:  # the e-stop must get through even if the tick cannot
            self._cmds_done = True
            try:
                self.commands.run(self._answers)
            except Exception as e:
                self._internal_fault("the commands", e)
        n = len(self._tugs)
        if not self._wrote:
            self._last_u = np.zeros(n)
            self._write(self._last_u)
        if self.k == k0:
            self.t = (self.k + 1) * self.dt
            self.k += 1
            self.clock.advance(self.dt)
        try:
            snap = self.publisher.make(None, self._last_u, self._last_meas)
        except Exception as e:
            self._internal_fault("the snapshot", e)
            self.publisher.seq += 1
            snap = replace(self._snapshot, t=self.t, seq=self.publisher.seq, wall_time=time.time(), mode=self.mode,
                           estop=self.estop, alarms=tuple(self._alarms_now()), events=tuple(self._events),
                           command=self.commands.as_dict(), stats=self.publisher.stats())
        self._snapshot = snap
        return snap

    def _tick(self, t_start: float) -> Snapshot:
        self._reset_meas = None
        self.stall.check()
        meas = self._read()
        if meas is not None:
            self._meas_pose = meas.pose
            self._last_meas = meas
        live = meas.tug_status if meas is not None else None
        if live is not None and len(live) == len(self._tugs):
            try:
                self.supervision.update(meas)
            except Exception as e:
                self._internal_fault("the live link update", e)
        self._cmds_done = True
        self.commands.run(self._answers)
        try:
            self.placement.tick(live if live is not None and len(live) == len(self._tugs) else None)
        except Exception as e:
            self._internal_fault("the re-grasp", e)
        if self._reset_meas is not None:  # a sim reset this tick: go on with the new pose
            meas, live = self._reset_meas, None
            self._last_meas = meas
        self.recording.check()
        if meas is not None and (live is None and meas.tug_available is not None
                                 and not np.array_equal(meas.tug_available, self._link)):
            self._link_change(np.asarray(meas.tug_available, dtype=bool))
        ap = self.autopilot
        n = len(self._tugs)
        tick = None
        sv = self.supervision
        if meas is None or self.estop or sv.blind or (sv.safe and (sv.safe_zero or not ap.mask.any())):
            u = np.zeros(n)
            if meas is not None and ap.estimator is not None:
                ap.estimator.update(meas.pose)
        else:
            try:
                tick = ap.tick(self.t, meas.pose, meas.velocity)
                u = np.asarray(tick.thrust, dtype=float)
                if u.shape != (n,) or not np.all(np.isfinite(u)):
                    raise ValueError(f"thrust {u.tolist()} is not {n} finite numbers")
            except Exception as e:
                self._internal_fault("the autopilot", e)
                tick, u = None, np.zeros(n)
        self._write(u)
        self._wrote = True
        self._last_u = u
        shown = meas if meas is not None else self._last_meas
        try:
            self._watch(tick, u, shown)
        except Exception as e:
            self._internal_fault("the alarm watch", e)
        snap = self.publisher.make(tick, u, shown)
        had = self.recorder is not None
        if had or self.taps:
            self._record("control", snap.t, snap.pose, snap.pose_desired, snap.velocity, snap.wrench_command,
                         snap.wrench_allocated, u, snap.drag_estimate,
                         available=[bool(a) for a in ap.mask], estop=self.estop, mode=self.mode,
                         goal=None if self.goal is None else list(self.goal), **self.supervision.record_fields())
            self.environment.record(snap)   # /environment at 10 Hz (console/loop/environment.py)
            if had and self.recorder is None:  # it failed just now: this tick's snapshot carries the alarm already
                self.publisher.seq -= 1
                snap = self.publisher.make(tick, u, shown)
        self._snapshot = snap
        if self.history.due(snap.t):
            fb = None if shown is None else shown.thrust_feedback
            self.history.append(Sample(snap.t, snap.wall_time, snap.wrench_command, snap.wrench_allocated,
                                       snap.drag_estimate, tuple(t.id for t in snap.tugs), tuple(u.tolist()),
                                       None if fb is None or len(fb) != n else tuple(float(a) for a in fb),
                                       snap.pose))
        self.t = (self.k + 1) * self.dt
        self.k += 1
        self.clock.advance(self.dt)
        self.schedule.timed(self.k, time.perf_counter() - t_start)
        return snap

    # Alarm watch (issue 13): saturation per tug, estimates at a bound, on / off station ---------------------
    def _watch(self, tick: Any, u: np.ndarray, meas: Measurement | None) -> None:
        """Once a tick, after the thrust is known: the alarm watch (console/loop/watch.py), then the route's."""
        w = self.watch
        w.saturation(self._tugs, u, self.t)
        if tick is not None:   # no adaptation without a control step (e-stop, no pose): the state stays
            w.estimates(self.autopilot.controller, self.t)
        if (self.goal is not None and meas is not None and tick is not None and not self.estop
                and not self.supervision.safe):
            pose = meas.true_pose if meas.true_pose is not None else meas.pose
            vel = meas.true_velocity if meas.true_velocity is not None else tick.velocity
            self.mode = w.station(self.mode, self.goal, pose, vel, tick.pose_desired)
        self.routes.tick()

    def _alarms_now(self) -> list[str]:
        return [text for _, text in self._alarms_items()]

    def _alarms_items(self) -> list[tuple[str, str]]:
        if "fault" in self._alarm and self.clock.now() > self._fault_until:
            del self._alarm["fault"]
        rec = self.recording.alarm
        return ([("recording", rec)] if rec is not None else []) + list(self._alarm.items())

    def _link_change(self, link: np.ndarray) -> None:
        lost = np.flatnonzero(self._link & ~link).tolist()
        back = np.flatnonzero(~self._link & link).tolist()
        self._link = link
        self.autopilot.set_mask(self._mask())
        if lost:
            self.event("fault", f"tug(s) {_ids_text(self._tugs[i] for i in lost)} lost: out of the allocation", 4)
        if back:
            self.event("fault", f"tug(s) {_ids_text(self._tugs[i] for i in back)} back", 2)
