"""The loop's own record of a tug (its one id, contact, push direction, limit), how texts name tugs, and the tug
set's commands (`TugSet`, a part composed into ControlLoop as `loop.tugset`): SetTug, AddTug, RemoveTug and the
commit every layout change goes through (force closure kept, or forced with the alarm)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from engine import Hull, force_closure

from .commands import AddTug, Refused, RemoveTug, SetTug

if TYPE_CHECKING:
    from .control import ControlLoop

__all__ = ["CONTACT_TOLERANCE_M", "Tug", "TugSet", "ids_text"]

CONTACT_TOLERANCE_M = 0.01   # a tug contact given as x, y must lie this close to the hull's boundary


@dataclass
class Tug:
    id: int                      # the tug's one identity (see ControlLoop._init_state); never its index
    point: tuple[float, float]
    alpha: float
    u_max: float
    enabled: bool = True
    name: str = ""

    @property
    def who(self) -> str:
        """The id with the name beside it, as events and refusals show a tug: "2 (tug-2)"."""
        return f"{self.id} ({self.name})" if self.name else str(self.id)


def ids_text(tugs: Iterable[Tug]) -> str:
    """ "2 (tug-2), 5 (tug-5)": ids with names, for events, alarms and refusals."""
    return ", ".join(t.who for t in tugs)


def resolve_contact(hull: Hull, theta: float | None, x: float | None, y: float | None,
                    old: Sequence[float] = (0.0, 0.0)) -> tuple[tuple[float, float], float]:
    """(point, theta) on the hull: at `theta` from the centroid, else at x, y (a partial move keeps the other
    coordinate of `old`; it must lie on the boundary within CONTACT_TOLERANCE_M), else `old`."""
    if theta is not None:
        return hull.contact(theta=theta)
    if x is not None or y is not None:
        px, py = (x if x is not None else old[0]), (y if y is not None else old[1])
        off = hull.boundary_distance((px, py)) if math.isfinite(px) and math.isfinite(py) else math.inf
        if not off <= CONTACT_TOLERANCE_M:
            raise Refused(422, f"x, y: the contact ({px:g} m, {py:g} m) is {off:.3f} m off the hull (a tug's "
                               f"contact must lie on it within {CONTACT_TOLERANCE_M * 100:g} cm; or give theta_deg)")
        return hull.contact(x=px, y=py)
    return hull.contact(x=old[0], y=old[1])


class TugSet:
    """The tug set's changes, on the loop thread. `next_id`: the id the next added tug gets (ids are never
    reused within a run; the loop sets it at each run's start)."""

    def __init__(self, loop: ControlLoop) -> None:
        self.loop = loop
        self.next_id = 1

    def index(self, tug_id: int) -> int:
        for i, t in enumerate(self.loop._tugs):
            if t.id == tug_id:
                return i
        raise Refused(404, f"no tug with id {tug_id} (the tugs: {ids_text(self.loop._tugs) or 'none'})")

    def commit(self, tugs: list[Tug], link: np.ndarray, force: bool, what: str) -> list[Any]:
        """Install a new tug list if it keeps force closure (or if forced, raising the alarm); the tugs as
        published."""
        lp = self.loop
        if len(tugs) < 1:
            raise Refused(409, "at least one tug is needed")
        layout = lp._layout(tugs)
        mask = lp._mask(tugs, link)
        ok = bool(mask.sum() >= 1 and force_closure(layout.B[:, mask]))
        if not ok and not force:
            lp.event("refusal", f"{what} refused: it would break force closure", 3)
            raise Refused(409, f"{what} would leave the swarm without force closure (send force=true to override)")
        lp._tugs, lp._link = tugs, link
        lp.autopilot.set_layout(layout, force=True)
        lp.autopilot.set_mask(mask)
        lp.plant.set_layout(layout)
        lp._record_scene()
        lp.event("layout", f"{what}: " + ("force closure kept" if ok else "FORCED without force closure"),
                 2 if ok else 4)
        return [lp.publisher.tug(i) for i in range(len(lp._tugs))]

    def set_tug(self, c: SetTug) -> Any:
        lp = self.loop
        i = self.index(c.id)
        old = lp._tugs[i]
        point, th = resolve_contact(lp.scenario.hull, c.theta, c.x, c.y, old.point)
        alpha = c.alpha
        if alpha is None and c.theta is not None and c.snap_normal:
            alpha = lp.scenario.hull.inward_normal(th)
        new = replace(old, point=point, alpha=old.alpha if alpha is None else alpha,
                      u_max=old.u_max if c.u_max is None else c.u_max,
                      enabled=old.enabled if c.enabled is None else c.enabled)
        tugs = list(lp._tugs)
        tugs[i] = new
        return self.commit(tugs, lp._link.copy(), c.force, f"tug {old.who} change ({c.source})")[i]

    def add_tug(self, c: AddTug) -> Any:
        lp = self.loop
        lp.supervision.fixed_tugs("add")
        hull = lp.scenario.hull
        point, th = resolve_contact(hull, c.theta, c.x, c.y, (0.0, 0.0))
        alpha = c.alpha if c.alpha is not None else hull.inward_normal(th)
        t = Tug(self.next_id, point, alpha, c.u_max, True, f"tug-{self.next_id}")
        res = self.commit([*lp._tugs, t], np.append(lp._link, True), c.force, f"tug {t.who} added ({c.source})")
        self.next_id += 1
        return res[-1]

    def remove_tug(self, c: RemoveTug) -> dict:
        lp = self.loop
        lp.supervision.fixed_tugs("remove")
        i = self.index(c.id)
        tugs = lp._tugs[:i] + lp._tugs[i + 1:]
        self.commit(tugs, np.delete(lp._link, i), c.force, f"tug {lp._tugs[i].who} removed ({c.source})")
        return {"removed": c.id}
