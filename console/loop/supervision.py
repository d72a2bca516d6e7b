"""The loop's live supervision (a mixin of ControlLoop; loop thread only): how link states become the
allocation, events, alarms, the safe state and the operator's acceptance.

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

__all__ = ["LiveSupervision"]


class LiveSupervision:
    """Live plants only (a measurement with `tug_status`); the simulated plant never reaches these. ControlLoop
    calls `_supervision_init` from `_init_state` and `_live_update` on every tick whose measurement has
    `tug_status`."""

    if TYPE_CHECKING:  # the host's (ControlLoop's) state and helpers this part uses
        from engine import Autopilot, Layout

        from .plant import Plant
        from .tugs import TugSet
        plant: Plant
        autopilot: Autopilot
        t: float
        estop: bool
        mode: str
        goal: tuple | None
        plan: dict | None
        _meas_pose: tuple
        _tugs: list[Tug]
        _link: np.ndarray

        def event(self, kind: str, message: str, level: int = 2) -> None: ...
        def _mask(self, tugs: Any = None, link: Any = None) -> np.ndarray: ...
        def _layout(self, tugs: Any = None) -> Layout: ...
        tugset: TugSet
        from .placement import Placement
        from .stall import StallAlarm
        stall: StallAlarm
        placement: Placement

    def _supervision_init(self, n: int) -> None:
        """Per-tug link status, operator acceptance after a loss, safe state, tracker freshness."""
        self._live_status: tuple | None = None   # the live plant's per-tug TugStatus, from its last read
        self._accepted = np.ones(n, dtype=bool)
        self.safe = False
        self._safe_zero = False
        self._blind = False
        self._live_info: dict | None = None
        self._live_plant_alarms: tuple[str, ...] = ()
        self._live_t0: float | None = None       # time.monotonic() of the first live status
        self.startup_grace_s = float(self.plant.startup_grace_s)   # the fleet file's (console.startup_grace_s)

    def _live_conditions(self, tugs: Sequence[Any]) -> list[Condition]:
        """The live alarms, one per tug where they name tugs (so a second lost tug is a new alarm)."""
        out = []
        if self.safe:
            out.append(Condition("safe", "alarm", "allocation", self._live_alarms(tugs)[0]))
        if self._blind:
            out.append(Condition("tracker", "alarm", "tracker", "no fresh pose from the tracker: thrust zero"))
        want = {s.id: s.want_armed for s in self._live_status or ()}
        quiet = {self._tugs[i].id for i in self.stall.quiet()}
        grouping = self.stall.grouping()
        for t in tugs:
            who = f"tug {t.id} ({t.name})" if t.name else f"tug {t.id}"
            if t.id in quiet and (t.link != "LOST" or grouping):
                continue                          # the stall alarm tells their story (and waits for acceptance)
            # One alarm per tug for its link (key "link:ID"): STALE (warning), LOST (alarm, re-announced even if
            # the STALE was acknowledged), back and waiting for acceptance (warning) are states of one incident.
            if t.link == "LOST":
                if t.heartbeat_age_s is not None:
                    out.append(Condition(f"link:{t.id}", "alarm", who, "link LOST: out of the allocation"))
                elif self._live_t0 is not None and time.monotonic() - self._live_t0 >= self.startup_grace_s:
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
        out.extend(Condition(f"plant:{a}", "warning", "live link", a) for a in self._live_plant_alarms)
        return out

    def _fixed_tugs(self, what: str) -> None:
        if self.plant.fixed_tugs:
            raise Refused(409, f"the live fleet's tugs come from its fleet file: {what} them there")

    def _live_update(self, meas: Any) -> None:
        st = meas.tug_status
        prev = self._live_status
        if self._live_t0 is None:
            self._live_t0 = time.monotonic()
        for kind, level, message in meas.events:
            self.event(kind, message, level)
        had_closure = bool(self.autopilot.closure)
        before = (self.mode, self.goal)           # the mission, should a loss lead to a re-grasp
        had_tolerance = None                      # computed only when a tug is lost
        lost_now: list[Tug] = []
        faults: list[Tug] = []
        grouped: list[int] = []                   # LOST while the console was stalled: one story for all
        stalled = self.stall.grouping()
        for i, s in enumerate(st):
            p = prev[i] if prev is not None else None
            tug = self._tugs[i]
            tid = tug.id
            if p is None:
                continue
            if p.link != s.link:
                if s.link == "LOST" and stalled and p.seen:
                    grouped.append(i)
                    if self._accepted[i]:
                        if had_tolerance is None:
                            had_tolerance = _tolerant(self._layout().B, self._mask())
                        self._accepted[i] = False
                        faults.append(tug)
                        lost_now.append(tug)
                elif p.link == "LOST" and i in self.stall.quiet():
                    pass                          # back after the stall: the stall alarm says it waits
                elif s.link == "LOST":
                    age = "never heard" if s.heartbeat_age_s is None else f"no heartbeat for {s.heartbeat_age_s:.2f} s"
                    self.event("link", f"tug {tid} ({s.name}, system {s.system_id}) LOST: {age}; out of the "
                                       f"allocation, no commands", 4)
                    if self._accepted[i] and p.seen:
                        if had_tolerance is None:
                            had_tolerance = _tolerant(self._layout().B, self._mask())
                        self._accepted[i] = False
                        faults.append(tug)
                        lost_now.append(tug)
                elif p.link == "LOST" and not p.seen:
                    self.event("link", f"tug {tid} ({s.name}, system {s.system_id}) heard: link {s.link}", 2)
                elif p.link == "LOST":
                    self.event("link", f"tug {tid} ({s.name}) link {s.link} again" + (
                        "" if self._accepted[i] else
                        f": it rejoins when the operator accepts it (POST /api/tugs/{tid}/accept)"), 3)
                elif s.link == "STALE":
                    self.event("link", f"tug {tid} ({s.name}) STALE: heartbeat {s.heartbeat_age_s:.2f} s old", 3)
                else:
                    self.event("link", f"tug {tid} ({s.name}) link OK", 2)
            if (p.armed and not s.armed and s.want_armed and s.link != "LOST" and p.link != "LOST"
                    and self._accepted[i]):
                self._accepted[i] = False
                faults.append(tug)
                self.event("fault", f"tug {tid} ({s.name}) disarmed itself: out of the allocation until accepted", 4)
        if grouped:
            self.stall.group(grouped)
        self._live_status = st
        up = np.asarray(meas.tug_available, dtype=bool) & self._accepted
        if not np.array_equal(up, self._link):
            self._link = up
            self.autopilot.set_mask(self._mask())
        if faults and had_closure and not self.autopilot.closure and not self.safe:
            self._enter_safe(faults)
        if lost_now:
            self.placement.regrasp_check(lost_now, bool(had_tolerance), before)
        elif self.safe and self.autopilot.closure:
            self.safe = False
            if self.mode == "safe":
                self.mode = "hold"
            self.event("safe", "force closure restored: safe state cleared, holding; send a new goal", 2)
        ok = bool(meas.tracker_ok)
        if not ok and not self._blind:
            self._blind = True
            self.event("tracker", "tracker: no fresh barge pose: all thrust zero until it is back", 4)
        elif ok and self._blind:
            self._blind = False
            p = meas.pose
            self.autopilot.regulate(self.t, p)
            if self.autopilot.estimator is not None:
                self.autopilot.estimator.reset(p)
            self.goal, self.plan = tuple(p), None
            if not self.estop:
                self.mode = "safe" if self.safe else "hold"
            self.event("tracker", f"tracker: pose fresh again; holding at {pose_text(*p)}", 2)
        self._live_info = meas.live
        self._live_plant_alarms = tuple(meas.alarms)

    def _unavailable_tugs(self) -> str:
        """Why tugs are out of the allocation, by cause: "tugs 3 (tug-3), 4 (tug-4) not armed; tug 5 (tug-5)
        link LOST" (ids as everywhere else, names beside them)."""
        groups: dict[str, list[str]] = {}
        assert self._live_status is not None   # live plants only
        for i, s in enumerate(self._live_status):
            if self._link[i] and self._tugs[i].enabled:
                continue
            why = ("link LOST" if s.link == "LOST" else "not armed" if not s.armed else
                   "back, waiting for acceptance" if not self._accepted[i] else "disabled")
            groups.setdefault(why, []).append(self._tugs[i].who)
        parts = [f"tug{'s' if len(v) > 1 else ''} {', '.join(v)} {why}" for why, v in groups.items()]
        return "; ".join(parts) or "no tug is out of the allocation"

    def _enter_safe(self, faults: Any) -> None:
        self.safe = True
        self._safe_zero = self.plant.safe_action == "zero"
        p = self._meas_pose
        self.autopilot.regulate(self.t, p)
        self.goal, self.plan = tuple(p), None
        if not self.estop:
            self.mode = "safe"
        what = ("all thrust zero" if self._safe_zero or not self.autopilot.mask.any() else
                f"holding at {pose_text(*p)} with the remaining tugs")
        self.event("safe", f"SAFE STATE: tug(s) {ids_text(faults)} lost and the remaining tugs have no force closure: {what}", 4)

    def _live_alarms(self, tugs: Sequence[Any]) -> list[str]:
        out = []
        if self.safe:
            out.append("SAFE STATE: no force closure after a tug loss: " +
                       ("all thrust zero" if self._safe_zero or not self.autopilot.mask.any() else
                        "holding with the remaining tugs"))
        if self._blind:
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
        out.extend(self._live_plant_alarms)   # the plant's standing alarms (radios, unsigned links)
        return out

    def _live_snapshot(self) -> dict | None:
        if self._live_status is None:
            return None
        d = dict(self._live_info or {})
        d["safe"] = self.safe
        d["tracker_ok"] = not self._blind
        return d

    def _live_record(self) -> dict:
        st = self._live_status
        if st is None:
            return {}
        return {"link": [s.link for s in st], "armed": [bool(s.armed) for s in st], "safe": self.safe}

    def _cmd_ArmAll(self, c: ArmAll) -> Any:
        return self._arm(True, c.source, indices=None if c.id is None else [self.tugset.index(c.id)])

    def _cmd_DisarmAll(self, c: DisarmAll) -> Any:
        return self._arm(False, c.source, indices=None if c.id is None else [self.tugset.index(c.id)], force=c.force)

    def _arm(self, arm: bool, source: str, indices: list[int] | None = None, force: bool = False) -> Any:
        if not self.plant.can_arm:
            raise Refused(409, "arming is for live tugs (tugswarm serve --live FLEET.toml)")
        what = "arm" if arm else ("force disarm" if force else "disarm")
        self.event("command", f"{what} {'all' if indices is None else 'tug(s) ' + ids_text(self._tugs[i] for i in indices)} "
                              f"from {source}")
        return self.plant.arm(indices, arm, force=force)  # a Future: the API waits for the tugs' COMMAND_ACKs

    def _cmd_AcceptTug(self, c: AcceptTug) -> Any:
        i = self.tugset.index(c.id)
        st = self._live_status
        if st is None:
            raise Refused(409, "accepting a tug back is for live tugs (tugswarm serve --live FLEET.toml)")
        s = st[i]
        if s.link == "LOST":
            raise Refused(409, f"tug {self._tugs[i].who} is LOST: it can be accepted once its link is back")
        name = self._tugs[i].name
        if self._accepted[i]:
            return {"id": c.id, "name": name, "accepted": True, "changed": False}
        self._accepted[i] = True
        self.event("accept", f"tug {c.id} ({s.name}) accepted back by {c.source}", 2)
        up = np.array([x.link != "LOST" and x.armed for x in st], dtype=bool) & self._accepted
        if not np.array_equal(up, self._link):
            self._link = up
            self.autopilot.set_mask(self._mask())
        res = {"id": c.id, "name": name, "accepted": True, "changed": True, "armed": bool(s.armed)}
        if s.armed or not s.want_armed:
            return res
        inner = self._arm(True, c.source, indices=[i])  # it rebooted disarmed: arm it again
        out: Future = Future()
        inner.add_done_callback(lambda f: out.set_result(res | {"arm": f.result()["tugs"][0]}))
        return out
