"""The loop's own record of a tug (its one id, contact, push direction, limit), and how texts name tugs."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Tug", "ids_text"]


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


def ids_text(tugs) -> str:
    """ "2 (tug-2), 5 (tug-5)": ids with names, for events, alarms and refusals."""
    return ", ".join(t.who for t in tugs)
