"""The environment as the loop publishes it (issue 20): the controller's load estimate b_hat as an operator reads
it (engine.capability.environment_report: world and body load, the equivalent current from the drag estimate);
for the Capability panel, the limiting current per direction at the present heading, intact and after the
worst single loss (engine.capability.current_capability, about 1-2 ms, computed per request); the sim plant's
current and wind (SetEnvironment); the consequence analysis' conditions and the /environment record."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from engine import Vessel
from engine.capability import current_capability, environment_report, math_to_compass

from .alarms import Condition
from .commands import Refused, SetEnvironment
from .consequence import CHECK_HZ, ConsequenceMonitor, check_margin

if TYPE_CHECKING:
    from .control import ControlLoop

__all__ = ["EnvironmentPart", "current_capability_public", "environment_public"]


def environment_public(controller: Any, pose: Sequence[float]) -> dict | None:
    """Snapshot.environment: environment_report of the controller's b_hat at the pose's heading, with the drag
    estimate, plus `estimate_on` (False where controller.gamma_bias is 0: b_hat then stays 0)."""
    psi = float(pose[2])
    d = environment_report(controller.load_estimate, controller.th_hat, psi)
    d["estimate_on"] = bool(controller.bias_on)
    return d


def current_capability_public(snapshot: Any, B: np.ndarray, u_max: np.ndarray, mask: np.ndarray) -> dict:
    """GET /api/capability/current: the current capability table (engine.capability) of a snapshot's tugs at
    its heading, with the snapshot's drag estimate; `worst_tug_id` as the tugs' own ids; `present` the estimated
    environment (Snapshot.environment)."""
    heading = float(math_to_compass(snapshot.pose[2]))
    cap = current_capability(B, u_max, snapshot.drag_estimate, heading, mask)
    out = cap.as_dict()
    ids = [t.id for t in snapshot.tugs]
    out["worst_tug_id"] = [ids[i - 1] if 0 < i <= len(ids) else 0 for i in out["worst_tug_id"]]
    out["present"] = snapshot.environment
    return out


class EnvironmentPart:
    """The loop's environment part (`loop.environment`): the sim plant's current and wind (SetEnvironment), the
    consequence analysis' conditions (console.loop.consequence, checked at CHECK_HZ of loop time) and the
    /environment record. `margin` is the analysis' capability margin (serve --consequence-margin)."""

    def __init__(self, loop: ControlLoop, margin: float = 0.2) -> None:
        self._loop = loop
        self.monitor = ConsequenceMonitor(margin)
        self._checked_t = -math.inf

    @property
    def margin(self) -> float:
        return float(self.monitor.margin)

    @margin.setter
    def margin(self, m: float) -> None:
        self.monitor.margin = check_margin(m)

    def set(self, c: SetEnvironment) -> dict:
        """SetEnvironment: the simulated plant's current and wind (refused on a live barge, 409)."""
        lp = self._loop
        plant: Any = lp.plant
        if getattr(plant, "kind", None) != "sim" or not hasattr(plant, "scenario"):
            raise Refused(409, "the environment is settable on the simulated plant only (a live barge is in the "
                               "real current)")
        try:
            v = plant.scenario.vessel
            new = Vessel(v.mass, v.drag, c.current, c.wind)
        except ValueError as e:
            raise Refused(422, str(e)) from None
        plant.scenario = plant.scenario.with_(vessel=new)
        lp.event("environment", f"simulated current set to ({new.current[0]:g}, {new.current[1]:g}) m/s, "
                                f"wind ({new.wind[0]:g}, {new.wind[1]:g}) N, {new.wind[2]:g} N m from {c.source}")
        return {"current": list(new.current), "wind": list(new.wind)}

    def conditions(self) -> list[Condition]:
        """This tick's consequence conditions (the last check's, re-run every 1 / CHECK_HZ s of loop time, and
        at once after the timeline restarts)."""
        lp = self._loop
        mon = self.monitor
        t = float(lp.t)
        if t - self._checked_t >= 1.0 / CHECK_HZ or t < self._checked_t:
            self._checked_t = t
            ap = lp.autopilot
            ctl = ap.controller
            mon.update(ap.layout.B, ap.layout.u_max, ap.mask, ctl.load_estimate, ctl.th_hat,
                       float(lp._meas_pose[2]), [tg.id for tg in lp._tugs])
        if lp.mode == "track":   # station keeping only (see console.loop.consequence)
            return []
        st = mon.state
        out = []
        if st.alarm:
            out.append(Condition("capability", "alarm", "consequence analysis", st.alarm))
        if st.warning:
            out.append(Condition("consequence", "warning", "consequence analysis", st.warning))
        return out

    def record(self, snap: Any) -> None:
        """/environment in the recording at about 10 Hz of loop ticks (the true load too on the sim plant)."""
        lp = self._loop
        every = max(1, int(round(float(lp.rate_hz) / 10.0)))
        if snap.environment is None or snap.seq % every:
            return
        plant: Any = lp.plant
        true = None
        if getattr(plant, "kind", None) == "sim" and hasattr(plant, "scenario"):
            true = plant.scenario.vessel.load(float(snap.pose[2]))
        if lp.recorder is None or hasattr(lp.recorder, "environment"):
            lp._record("environment", snap.t, snap.environment, true)
        else:  # a recorder without the channel: the live taps only (a missing method must not stop recording)
            for tap in lp.taps:
                try:
                    tap.environment(snap.t, snap.environment, true)
                except Exception:
                    pass
