"""One alarm of the alarm book (console.loop.alarms keeps the book): an immutable row, replaced on every change of
its state. Declared here, with the state every reader sees, so the API's model of it is generated from these
fields (console.api.models.Alarm)."""

from __future__ import annotations

from dataclasses import dataclass

from .snapshot import doc

__all__ = ["Alarm"]


@dataclass(frozen=True)
class Alarm:
    id: int = doc("the alarm's number, never reused in a run")
    key: str = doc('what it is about, stable while it lasts: "estop", "saturation:3", ...')
    severity: str = doc('"alarm", "warning" or "info"')
    source: str = doc('what raised it: "tug 3 (tug-3)", "allocation", "recording", ...')
    text: str = doc("what the operator reads (the latest while the condition holds)")
    state: str = doc('"active_unacked", "active_acked", "cleared_unacked" or "cleared"')
    raised_t: float = doc("mission time raised, s (restarts after a sim reset)")
    raised_wall: float = doc("POSIX time raised, s")
    cleared_t: float | None = doc("mission time cleared, s", default=None)
    cleared_wall: float | None = doc("POSIX time cleared, s", default=None)
    acked_t: float | None = doc("mission time acknowledged, s", default=None)
    acked_wall: float | None = doc("POSIX time acknowledged, s", default=None)
    acked_by: str | None = doc("the station that acknowledged it", default=None)
    count: int = doc("times raised while in the active list", default=1)

    @property
    def active(self) -> bool:
        """The condition holds (acknowledged or not)."""
        return self.state in ("active_unacked", "active_acked")

    @property
    def acked(self) -> bool:
        """Somebody acknowledged it."""
        return self.state in ("active_acked", "cleared")

    def as_dict(self) -> dict:
        d = self.__dict__.copy()
        d["active"], d["acked"] = self.active, self.acked
        return d
