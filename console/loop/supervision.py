"""The loop's live supervision (`LiveSupervision`, the loop's part `loop.supervision`; loop thread only): how
link states become the allocation, events, alarms, the safe state and the operator's acceptance.

A live plant's measurement carries per-tug link status (`tug_status`), tracker freshness and link events.
A tug leaves the allocation when its link is LOST or it is disarmed; after a loss (LOST, or disarmed while
the operator wants it armed) it rejoins only when the operator accepts it (AcceptTug). A loss that leaves
no force closure engages the safe state: hold at the current pose with what remains (or zero thrust, by
the plant's `safe_action`, and zero when nothing remains), goals refused, an alarm, until closure is back.
With no fresh tracker pose the thrust is zero; when the pose returns the loop holds where the barge is.
A tug not yet heard since start-up is shown LOST but raises no alarm for `startup_grace_s` (the plant's: the
fleet file's `console.startup_grace_s`, default 5 s). Radios and companion computers take seconds to come up,
and a horn per tug at every start-up would teach operators to silence it; still silent after that, the tug
raises "never heard since start-up".
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from concurrent.futures import Future
from typing import TYPE_CHECKING, Any

import numpy as np

from engine.heading import pose_text

from .alarms import Condition
from .commands import AcceptTug, ArmAll, DisarmAll, Refused
from .placement import _tolerant
from .tugs import Tug, ids_text

if TYPE_CHECKING:
    from .control import ControlLoop

__all__ = ["LiveSupervision"]


class LiveSupervision:
    """The loop's live supervision part (`loop.supervision`). Live plants only (a measurement with
    `tug_status`); the simulated plant never reaches these. The loop calls `reset(n)` with every new timeline and
    `update(meas)` on every tick whose measurement has `tug_status`; `safe` and `blind` are read by the loop's
    commands and tick."""

    def __init__(self, loop: ControlLoop) -> None:
        self._loop = loop

    def reset(self, n: int) -> None:
        """Per-tug link status, operator acceptance after a loss, safe state, tracker freshness."""
        lp = self._loop
        self.status: tuple | None = None   # the live plant's per-tug TugStatus, from its last read
        self.accepted = np.ones(n, dtype=bool)
        self.safe = False
        self.safe_zero = False
        self.blind = False
        self._info: dict | None = None
        self._plant_alarms: tuple[str, ...] = ()
        self._t0: float | None = None       # time.monotonic() of the first live status
        self.startup_grace_s = float(lp.plant.startup_grace_s)   # the fleet file's (console.startup_grace_s)

    def conditions(self, tugs: Sequence[Any]) -> list[Condition]:
        """The live alarms, one per tug where they name tugs (so a second lost tug is a new alarm)."""
        lp = self._loop
        out = []
        if self.safe:
            out.append(Condition("safe", "alarm", "allocation", self.alarms(tugs)[0]))
        if self.blind:
            out.append(Condition("tracker", "alarm", "tracker", "no fresh pose from the tracker: thrust zero"))
        want = {s.id: s.want_armed for s in self.status or ()}
        quiet = {lp._tugs[i].id for i in lp.stall.quiet()}
        grouping = lp.stall.grouping()
        for t in tugs:
            who = f"tug {t.id} ({t.name})" if t.name else f"tug {t.id}"
            if t.id in quiet and (t.link != "LOST" or grouping):
                continue                          # the stall alarm tells their story (and waits for acceptance)
            # One alarm per tug for its link (key "link:ID"): STALE (warning), LOST (alarm, re-announced even if
            # the STALE was acknowledged), back and waiting for acceptance (warning) are states of one incident.
            if t.link == "LOST":
                if t.heartbeat_age_s is not None:
                    out.append(Condition(f"link:{t.id}", "alarm", who, "link LOST: out of the allocation"))
                elif self._t0 is not None and time.monotonic() - self._t0 >= self.startup_grace_s:
                    out.append(Condition(f"link:{t.id}", "alarm", who,
                                         f"never heard since start-up ({self.startup_grace_s:g} s): check its "
                                         f"power, radio and system id; out of the allocation"))
                continue
            if t.link == "STALE":
                out.append(Condition(f"link:{t.id}", "warning", who, "link STALE"))
            elif not t.accepted:
                out.append(Condition(f"link:{t.id}", "warning", who,
                                     "back, waiting for acceptance (Accept in the fleet table)"))
            if t.armed is False and want.get(t.id, False):  # disarmed at start-up or by the operator: status, not an alarm
                out.append(Condition(f"disarmed:{t.id}", "warning", who, "disarmed, though armed was asked"))
        out.extend(Condition(f"plant:{a}", "warning", "live link", a) for a in self._plant_alarms)
        return out

    def fixed_tugs(self, what: str) -> None:
        lp = self._loop
        if lp.plant.fixed_tugs:
            raise Refused(409, f"the live fleet's tugs come from its fleet file: {what} them there")

    def update(self, meas: Any) -> None:
        lp = self._loop
        st = meas.tug_status
        prev = self.status
        if self._t0 is None:
            self._t0 = time.monotonic()
        for kind, level, message in meas.events:
            lp.event(kind, message, level)
        had_closure = bool(lp.autopilot.closure)
        before = (lp.mode, lp.goal)           # the mission, should a loss lead to a re-grasp
        had_tolerance = None                      # computed only when a tug is lost
        lost_now: list[Tug] = []
        faults: list[Tug] = []
        grouped: list[int] = []                   # LOST while the console was stalled: one story for all
        stalled = lp.stall.grouping()
        for i, s in enumerate(st):
            p = prev[i] if prev is not None else None
            tug = lp._tugs[i]
            tid = tug.id
            if p is None:
                continue
            if p.link != s.link:
                if s.link == "LOST" and stalled and p.seen:
                    grouped.append(i)
                    if self.accepted[i]:
                        if had_tolerance is None:
                            had_tolerance = _tolerant(lp._layout().B, lp._mask())
                        self.accepted[i] = False
                        faults.append(tug)
                        lost_now.append(tug)
                elif p.link == "LOST" and i in lp.stall.quiet():
                    pass                          # back after the stall: the stall alarm says it waits
                elif s.link == "LOST":
                    age = "never heard" if s.heartbeat_age_s is None else f"no heartbeat for {s.heartbeat_age_s:.2f} s"
                    lp.event("link", f"tug {tid} ({s.name}, system {s.system_id}) LOST: {age}; out of the "
                                       f"allocation, no commands", 4)
                    if self.accepted[i] and p.seen:
                        if had_tolerance is None:
                            had_tolerance = _tolerant(lp._layout().B, lp._mask())
                        self.accepted[i] = False
                        faults.append(tug)
                        lost_now.append(tug)
                elif p.link == "LOST" and not p.seen:
                    lp.event("link", f"tug {tid} ({s.name}, system {s.system_id}) heard: link {s.link}", 2)
                elif p.link == "LOST":
                    lp.event("link", f"tug {tid} ({s.name}) link {s.link} again" + (
                        "" if self.accepted[i] else
                        f": it rejoins when the operator accepts it (POST /api/tugs/{tid}/accept)"), 3)
                elif s.link == "STALE":
                    lp.event("link", f"tug {tid} ({s.name}) STALE: heartbeat {s.heartbeat_age_s:.2f} s old", 3)
                else:
                    lp.event("link", f"tug {tid} ({s.name}) link OK", 2)
            if (p.armed and not s.armed and s.want_armed and s.link != "LOST" and p.link != "LOST"
                    and self.accepted[i]):
                self.accepted[i] = False
                faults.append(tug)
                lp.event("fault", f"tug {tid} ({s.name}) disarmed itself: out of the allocation until accepted", 4)
        if grouped:
            lp.stall.group(grouped)
        self.status = st
        up = np.asarray(meas.tug_available, dtype=bool) & self.accepted
        if not np.array_equal(up, lp._link):
            lp._link = up
            lp.autopilot.set_mask(lp._mask())
        if faults and had_closure and not lp.autopilot.closure and not self.safe:
            self._enter_safe(faults)
        if lost_now:
            lp.placement.regrasp_check(lost_now, bool(had_tolerance), before)
        elif self.safe and lp.autopilot.closure:
            self.safe = False
            if lp.mode == "safe":
                lp.mode = "hold"
            lp.event("safe", "force closure restored: safe state cleared, holding; send a new goal", 2)
        ok = bool(meas.tracker_ok)
        if not ok and not self.blind:
            self.blind = True
            lp.event("tracker", "tracker: no fresh barge pose: all thrust zero until it is back", 4)
        elif ok and self.blind:
            self.blind = False
            p = meas.pose
            lp.autopilot.regulate(lp.t, p)
            if lp.autopilot.estimator is not None:
                lp.autopilot.estimator.reset(p)
            lp.goal, lp.plan = tuple(p), None
            if not lp.estop:
                lp.mode = "safe" if self.safe else "hold"
            lp.event("tracker", f"tracker: pose fresh again; holding at {pose_text(*p)}", 2)
        self._info = meas.live
        self._plant_alarms = tuple(meas.alarms)

    def unavailable_tugs(self) -> str:
        """Why tugs are out of the allocation, by cause: "tugs 3 (tug-3), 4 (tug-4) not armed; tug 5 (tug-5)
        link LOST" (ids as everywhere else, names beside them)."""
        lp = self._loop
        groups: dict[str, list[str]] = {}
        assert self.status is not None   # live plants only
        for i, s in enumerate(self.status):
            if lp._link[i] and lp._tugs[i].enabled:
                continue
            why = ("link LOST" if s.link == "LOST" else "not armed" if not s.armed else
                   "back, waiting for acceptance" if not self.accepted[i] else "disabled")
            groups.setdefault(why, []).append(lp._tugs[i].who)
        parts = [f"tug{'s' if len(v) > 1 else ''} {', '.join(v)} {why}" for why, v in groups.items()]
        return "; ".join(parts) or "no tug is out of the allocation"

    def _enter_safe(self, faults: Any) -> None:
        lp = self._loop
        self.safe = True
        self.safe_zero = lp.plant.safe_action == "zero"
        p = lp._meas_pose
        lp.autopilot.regulate(lp.t, p)
        lp.goal, lp.plan = tuple(p), None
        if not lp.estop:
            lp.mode = "safe"
        what = ("all thrust zero" if self.safe_zero or not lp.autopilot.mask.any() else
                f"holding at {pose_text(*p)} with the remaining tugs")
        lp.event("safe", f"SAFE STATE: tug(s) {ids_text(faults)} lost and the remaining tugs have no force closure: {what}", 4)

    def alarms(self, tugs: Sequence[Any]) -> list[str]:
        lp = self._loop
        out = []
        if self.safe:
            out.append("SAFE STATE: no force closure after a tug loss: " +
                       ("all thrust zero" if self.safe_zero or not lp.autopilot.mask.any() else
                        "holding with the remaining tugs"))
        if self.blind:
            out.append("tracker: no fresh pose, thrust zero")
        def who(ts: Iterable[Any]) -> str:   # "2 (tug-2), 5 (tug-5)": the ids, names beside them
            return ", ".join(f"{t.id} ({t.name})" if t.name else str(t.id) for t in ts)
        lost = [t for t in tugs if t.link == "LOST"]
        if lost:
            out.append("tug(s) LOST: " + who(lost))
        stale = [t for t in tugs if t.link == "STALE"]
        if stale:
            out.append("tug(s) STALE: " + who(stale))
        pend = [t for t in tugs if not t.accepted and t.link != "LOST"]
        if pend:
            out.append("tug(s) back, waiting for acceptance: " + who(pend))
        dis = [t for t in tugs if t.link != "LOST" and t.armed is False]
        if dis:
            out.append("tug(s) disarmed: " + who(dis))
        out.extend(self._plant_alarms)   # the plant's standing alarms (radios, unsigned links)
        return out

    def public(self) -> dict | None:
        if self.status is None:
            return None
        d = dict(self._info or {})
        d["safe"] = self.safe
        d["tracker_ok"] = not self.blind
        return d

    def record_fields(self) -> dict:
        st = self.status
        if st is None:
            return {}
        return {"link": [s.link for s in st], "armed": [bool(s.armed) for s in st], "safe": self.safe}

    def arm_all(self, c: ArmAll) -> Any:
        lp = self._loop
        return self.arm(True, c.source, indices=None if c.id is None else [lp.tugset.index(c.id)])

    def disarm_all(self, c: DisarmAll) -> Any:
        lp = self._loop
        return self.arm(False, c.source, indices=None if c.id is None else [lp.tugset.index(c.id)], force=c.force)

    def arm(self, arm: bool, source: str, indices: list[int] | None = None, force: bool = False) -> Any:
        lp = self._loop
        if not lp.plant.can_arm:
            raise Refused(409, "arming is for live tugs (tugswarm serve --live FLEET.toml)")
        what = "arm" if arm else ("force disarm" if force else "disarm")
        lp.event("command", f"{what} {'all' if indices is None else 'tug(s) ' + ids_text(lp._tugs[i] for i in indices)} "
                              f"from {source}")
        return lp.plant.arm(indices, arm, force=force)  # a Future: the API waits for the tugs' COMMAND_ACKs

    def readmit(self) -> None:
        """After an acceptance: the allocation is the tugs whose link is up, armed and accepted (from the last
        status read)."""
        lp = self._loop
        assert self.status is not None   # live plants only
        up = np.array([x.link != "LOST" and x.armed for x in self.status], dtype=bool) & self.accepted
        if not np.array_equal(up, lp._link):
            lp._link = up
            lp.autopilot.set_mask(lp._mask())

    def accept_tug(self, c: AcceptTug) -> Any:
        lp = self._loop
        i = lp.tugset.index(c.id)
        st = self.status
        if st is None:
            raise Refused(409, "accepting a tug back is for live tugs (tugswarm serve --live FLEET.toml)")
        s = st[i]
        if s.link == "LOST":
            raise Refused(409, f"tug {lp._tugs[i].who} is LOST: it can be accepted once its link is back")
        name = lp._tugs[i].name
        if self.accepted[i]:
            return {"id": c.id, "name": name, "accepted": True, "changed": False}
        self.accepted[i] = True
        lp.event("accept", f"tug {c.id} ({s.name}) accepted back by {c.source}", 2)
        self.readmit()
        res = {"id": c.id, "name": name, "accepted": True, "changed": True, "armed": bool(s.armed)}
        if s.armed or not s.want_armed:
            return res
        inner = self.arm(True, c.source, indices=[i])  # it rebooted disarmed: arm it again
        out: Future = Future()
        inner.add_done_callback(lambda f: out.set_result(res | {"arm": f.result()["tugs"][0]}))
        return out
