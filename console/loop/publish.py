"""Snapshot publishing, a part composed into ControlLoop (`loop.publisher`): once a tick, the loop's state becomes
the immutable `Snapshot` every other thread reads (console/state), with this tick's conditions stated to the
alarm book and the tugs as the API shows them. It only reads the loop (the one writer), on the loop's thread.

The conditions, in the order of /api/state's `alarms` texts: e-stop, closure, saturation per tug, the live
fleet's, the loop's own (recording, plant, contained faults, re-grasp, stall), drag estimates at a bound, gains
far from the scenario's, an excursion off station, the consequence of the worst single loss (issue 20), external
sources (the API's failed sign-ins), and on station as info; a tug loss is grouped into one incident.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from console.state import LoopStats, Snapshot, TugState
from engine.heading import pose_text
from engine.metrics import SATURATION

from .alarms import Condition
from .environment import environment_public
from .gains import gains_warning
from .incident import group_incidents
from .route import area_alarm, track_state

if TYPE_CHECKING:
    from .control import ControlLoop

__all__ = ["SnapshotPublisher"]

# The loop's own alarms (self._alarm keys): severity and source in the alarm list.
_OWN_ALARMS = {"recording": ("warning", "recording"), "plant_read": ("alarm", "plant"),
               "plant_write": ("alarm", "plant"), "fault": ("alarm", "control loop"),
               "regrasp": ("alarm", "re-grasp"), "stall": ("alarm", "console")}


class SnapshotPublisher:
    """`make(tick, u, meas)` -> this tick's Snapshot; `tug(i)` one tug as published; `seq` counts snapshots."""

    def __init__(self, loop: ControlLoop) -> None:
        self.loop = loop
        self.seq = 0
        self.closure_alarm = False   # force closure lost (its event once), reset with each run

    def make(self, tick: Any, u: Any, meas: Any = None) -> Snapshot:
        lp = self.loop
        ap = lp.autopilot
        sc = lp.scenario
        if meas is not None:
            pose = meas.true_pose if meas.true_pose is not None else meas.pose
            vel = meas.true_velocity if meas.true_velocity is not None else (tick.velocity if tick else (0.0,) * 3)
        else:
            pose, vel = tuple(sc.mission.start), (0.0, 0.0, 0.0)
        if tick is not None:
            pd, wc, wa = tick.pose_desired, tick.wrench_command, tick.wrench_allocated
        else:
            pd = ap.trajectory.sample(lp.t)[0] if ap.trajectory is not None else tuple(pose)
            wc = wa = (0.0, 0.0, 0.0)
        closure = ap.closure
        if not closure and not self.closure_alarm:
            self.closure_alarm = True
            lp.event("closure", "force closure lost: some wrench directions cannot be produced", 4)
        elif closure and self.closure_alarm:
            self.closure_alarm = False
            lp.event("closure", "force closure restored", 2)
        n = len(lp._tugs)
        fb = meas.thrust_feedback if meas is not None else None
        if fb is not None and len(fb) != n:
            fb = None
        tugs = tuple(self.tug(i, u, fb) for i in range(n))
        alarms, conds = self.conditions(closure, tugs)
        area_alarm(lp.autopilot, pose, alarms, conds)
        conds = group_incidents(conds)   # a tug loss: one alarm, its consequences listed
        book = lp.alarm_book
        book.update(conds, lp.t, time.time())
        margin = ap.closure_margin
        proposal, regrasp = lp.placement.public()
        self.seq += 1
        return Snapshot(
            t=lp.t, pose=tuple(float(a) for a in pose), velocity=tuple(float(a) for a in vel),
            pose_desired=tuple(float(a) for a in pd), goal=lp.goal, mode=lp.mode, estop=lp.estop,
            wrench_command=tuple(float(a) for a in wc), wrench_allocated=tuple(float(a) for a in wa),
            drag_estimate=tuple(ap.controller.th_hat), tugs=tugs, closure=closure, closure_margin=float(margin),
            alarms=tuple(alarms), plan=lp.plan,
            stats=self.stats(),
            events=tuple(lp._events), hull=tuple(map(tuple, sc.hull.vertices.tolist())), gains=lp._gains(),
            plant=lp.plant.kind, seq=self.seq, live=lp.supervision.public(),
            command=lp.commands.as_dict(), wall_time=time.time(), proposal=proposal, regrasp=regrasp,
            alarm_list=book.active_dicts(), alarms_unacked=book.unacked, alarms_version=book.version,
            plan_path=lp._plan_path[1] if lp._plan_path is not None and lp._plan_path[0] is lp.plan else None,
            environment=environment_public(ap.controller, pose),
            **track_state(lp.mode, lp.plan, pose), route=lp.routes.public(),
        )

    def tug(self, i: int, u: Any = None, fb: Any = None) -> TugState:
        lp = self.loop
        t = lp._tugs[i]
        th = math.degrees(math.atan2(t.point[1], t.point[0]))
        ui = float(lp._last_u[i]) if u is None and i < len(lp._last_u) else (0.0 if u is None else float(u[i]))
        avail = bool(t.enabled and lp._link[i]) and t.id not in lp.placement.moving_ids   # in transit: out
        st = lp.supervision.status
        if st is not None and i < len(st):
            s = st[i]
            return TugState(t.id, t.point[0], t.point[1], th, math.degrees(t.alpha), t.u_max, ui,
                            bool(ui >= t.u_max * SATURATION), t.enabled, s.link, avail, s.system_id, s.armed,
                            s.mode, s.packet_loss, s.last_ack, s.heartbeat_age_s, bool(lp.supervision.accepted[i]),
                            t.name,
                            None if fb is None else float(fb[i]))
        link = "sim" if lp.plant.kind == "sim" else ("OK" if lp._link[i] else "LOST")
        return TugState(t.id, t.point[0], t.point[1], th, math.degrees(t.alpha), t.u_max, ui,
                        bool(ui >= t.u_max * SATURATION), t.enabled, link, avail, name=t.name,
                        thrust_feedback=None if fb is None else float(fb[i]))

    def conditions(self, closure: bool, tugs: Sequence[TugState]) -> tuple[list[str], list[Condition]]:
        """This tick's alarms: the text list of /api/state's `alarms` (as before: estop, closure, saturation,
        live, the loop's own; then estimates and excursions) and the conditions of the alarm book."""
        lp = self.loop
        texts: list[str] = []
        conds: list[Condition] = []
        if lp.estop:
            texts.append("E-STOP latched")
            conds.append(Condition("estop", "alarm", "e-stop", "E-STOP latched: all thrust zero until reset"))
        if not closure:
            texts.append("no force closure")
            conds.append(Condition("closure", "alarm", "allocation",
                                   "no force closure: some wrench directions cannot be produced"))
        sat = lp.watch.saturated(lp._tugs)
        if sat:
            texts.append("thrust saturated: " + ", ".join(str(tg.id) for tg in sat))
            conds.extend(Condition(f"saturation:{tg.id}", "warning", f"tug {tg.who}",
                                   f"thrust saturated at {tg.u_max:g} N") for tg in sat)
        if lp.supervision.status is not None:
            texts.extend(lp.supervision.alarms(tugs))
            conds.extend(lp.supervision.conditions(tugs))
        for key, text in lp._alarms_items():
            texts.append(text)
            sev, src = _OWN_ALARMS.get(key, ("alarm", "console"))
            conds.append(Condition(key, sev, src, text))
        for cd in lp.watch.estimate_conditions(lp.autopilot.controller):
            texts.append(cd.text)
            conds.append(cd)
        if (gw := gains_warning(lp._gains(), lp._gains0)) is not None:
            texts.append(gw)
            conds.append(Condition("gains", "warning", "controller", gw))
        if (ex := lp.watch.excursion) is not None and lp.mode in ("track", "regulate"):
            texts.append(ex)
            conds.append(Condition("excursion", "warning", "position", ex))
        for cd in lp.environment.conditions():   # console.loop.environment / consequence (issue 20)
            texts.append(cd.text)
            conds.append(cd)
        for source in lp.condition_sources:
            try:
                ext = tuple(source())
            except Exception:
                continue
            texts.extend(c.text for c in ext)
            conds.extend(ext)
        if lp.mode == "on_station" and lp.goal is not None:
            g = lp.goal
            conds.append(Condition("station", "info", "position", f"on station at {pose_text(*g)}"))
        return texts, conds

    def stats(self) -> LoopStats:
        lp = self.loop
        sch = lp.schedule
        return LoopStats(lp.rate_hz, lp.k, sch.late, sch.p50_ms, sch.p99_ms, lp.commands.qsize(), sch.missed,
                         lp.clock.kind, lp.clock.speed)
