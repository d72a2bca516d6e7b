"""Alarm management (issue 13): the loop's alarm list with acknowledgement, as a DP operator station keeps it.

The loop says, once per tick, which conditions hold now (`Condition`: a stable key, a severity, a source and a
text); `AlarmBook.update` turns their comings and goings into alarms with these states (ISA-18.2's, simplified):

    active_unacked   the condition holds and nobody acknowledged it          (the horn sounds)
    active_acked     the condition holds, an operator acknowledged it
    cleared_unacked  the condition went away before anybody acknowledged it  (stays until acknowledged)
    cleared          went away and acknowledged: out of the active list, kept in the history

An `info` alarm (an arrival "on station") needs no acknowledgement: it never sounds, is not counted as
unacknowledged, and leaves the list for the history as soon as it clears.

A condition that comes back while its alarm is still in the active list re-arms that alarm (active_unacked again,
`count` + 1) rather than adding a second row; once the alarm is `cleared`, it comes back as a new alarm (new id).
Every alarm carries its mission time (`*_t`, the loop's sim time, which restarts at 0 after a sim reset) and wall
clock (`*_wall`, POSIX s) of raising, clearing and acknowledgement, and the station that acknowledged it.

Every change is told to `on_change(kind, level, message)` (the loop records it on /events), in this format:

    ALARM 7 raised [warning] tug 3 (tug-3): tug 3 (tug-3) thrust saturated at 50 N     kind "alarm"
    alarm 7 cleared [warning] tug 3 (tug-3): ...                                        kind "alarm"
    alarm 7 acknowledged by dashboard-1a2b3c4d [warning] tug 3 (tug-3): ...             kind "alarm_ack"

`parse_alarm_event` reads those lines back (a recording's alarm history).

Only the loop thread calls `update` and `acknowledge`; `active()` and `history()` return immutable copies made
at the last change, safe to hand to any thread.
"""

from __future__ import annotations

import re
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

from console.state.alarm import Alarm

__all__ = [
    "HISTORY_MAX",
    "LEVEL_OF",
    "SEVERITIES",
    "STATES",
    "Alarm",
    "AlarmBook",
    "Condition",
    "Debounce",
    "parse_alarm_event",
]

SEVERITIES = ("alarm", "warning", "info")
#: foxglove.Log level of each severity in the recording (/events): ERROR, WARNING, INFO
LEVEL_OF = {"alarm": 4, "warning": 3, "info": 2}
STATES = ("active_unacked", "active_acked", "cleared_unacked", "cleared")
HISTORY_MAX = 500   # alarms kept in the history (newest); the active list is never cut


@dataclass(frozen=True)
class Condition:
    """A condition that holds this tick. `key` identifies it across ticks ("saturation:3"); `text` may change
    while it holds (the alarm shows the latest)."""
    key: str
    severity: str
    source: str
    text: str


class AlarmBook:
    def __init__(self, on_change: Callable[[str, int, str], None] | None = None,
                 history_max: int = HISTORY_MAX) -> None:
        self._on_change = on_change
        self._next_id = 1
        self._list: dict[int, Alarm] = {}        # the active list (every state but "cleared"), by id
        self._by_key: dict[str, int] = {}        # condition key -> id in the active list
        self._history: deque[Alarm] = deque(maxlen=history_max)   # every alarm, oldest first, latest version
        self._hist_index: dict[int, int] = {}    # id -> position offset (for in-place updates)
        self._last: tuple[Condition, ...] | None = None   # the conditions of the last update
        self.version = 0                         # + 1 on every change (clients refetch the history on a change)
        self._active_cache: tuple[Alarm, ...] = ()
        self._active_dicts: tuple[dict, ...] = ()
        self._history_cache: tuple[Alarm, ...] = ()

    # Reads (any thread) ------------------------------------------------------------------------------
    def active(self) -> tuple[Alarm, ...]:
        """The active list, newest first."""
        return self._active_cache

    def history(self) -> tuple[Alarm, ...]:
        """Every alarm (up to `history_max`, newest first) in its latest state, cleared ones included."""
        return self._history_cache

    def active_dicts(self) -> tuple[dict, ...]:
        """`active()` as JSON-ready dicts (made once per change, shared by every snapshot until the next)."""
        return self._active_dicts

    @property
    def unacked(self) -> int:
        """Alarms and warnings in the list nobody acknowledged (info needs no acknowledgement)."""
        return sum(1 for a in self._active_cache if not a.acked and a.severity != "info")

    # Loop thread -------------------------------------------------------------------------------------
    def update(self, conditions: Iterable[Condition], t: float, wall: float) -> None:
        """The conditions that hold now: raise the new ones, re-arm returning ones, clear those gone."""
        conditions = tuple(conditions)
        if conditions == self._last:     # the usual tick: the same conditions as the last one, nothing to do
            return
        self._last = conditions
        now: dict[str, Condition] = {}
        for c in conditions:
            if c.severity not in SEVERITIES:
                raise ValueError(f"alarm {c.key}: severity must be one of {SEVERITIES}, got {c.severity!r}")
            now.setdefault(c.key, c)
        changed = False
        for key, c in now.items():
            i = self._by_key.get(key)
            a = self._list.get(i) if i is not None else None
            if a is None:
                a = Alarm(self._next_id, key, c.severity, c.source, c.text, "active_unacked", t, wall)
                self._next_id += 1
                self._put(a, new=True)
                self._tell("alarm", LEVEL_OF[c.severity], f"ALARM {a.id} raised {self._what(a)}")
                changed = True
            elif not a.active:   # cleared_unacked, back before anybody acknowledged it: re-armed
                a = replace(a, state="active_unacked", text=c.text, severity=c.severity, source=c.source,
                            cleared_t=None, cleared_wall=None, count=a.count + 1, raised_t=t, raised_wall=wall)
                self._put(a)
                self._tell("alarm", LEVEL_OF[c.severity], f"ALARM {a.id} raised again {self._what(a)}")
                changed = True
            elif a.acked and LEVEL_OF[c.severity] > LEVEL_OF[a.severity]:
                # Escalated (a STALE link now LOST): announced again, whoever acknowledged the milder state.
                a = replace(a, state="active_unacked", text=c.text, severity=c.severity, source=c.source,
                            acked_by=None, acked_t=None, acked_wall=None, count=a.count + 1, raised_t=t,
                            raised_wall=wall)
                self._put(a)
                self._tell("alarm", LEVEL_OF[c.severity], f"ALARM {a.id} raised again {self._what(a)}")
                changed = True
            elif (a.text, a.severity, a.source) != (c.text, c.severity, c.source):
                self._put(replace(a, text=c.text, severity=c.severity, source=c.source))
                changed = True
        for key, i in list(self._by_key.items()):
            if key in now:
                continue
            a = self._list[i]
            if not a.active:
                continue
            if a.state == "active_acked" or a.severity == "info":
                a = replace(a, state="cleared", cleared_t=t, cleared_wall=wall)
            else:
                a = replace(a, state="cleared_unacked", cleared_t=t, cleared_wall=wall)
            self._put(a)
            self._tell("alarm", 2, f"alarm {a.id} cleared {self._what(a)}")
            changed = True
        if changed:
            self._publish()

    def acknowledge(self, ids: Iterable[int] | None, station: str, t: float, wall: float) -> dict:
        """Acknowledge the given alarms of the active list (None: all of them) for `station`.
        Returns {"acknowledged": [ids], "already": [ids]}; raises KeyError naming ids not in the active list
        (nothing is acknowledged then)."""
        if ids is None:
            targets = sorted(self._list)
        else:
            targets = list(dict.fromkeys(int(i) for i in ids))
            missing = [i for i in targets if i not in self._list]
            if missing:
                raise KeyError(missing)
        done, already = [], []
        for i in targets:
            a = self._list[i]
            if a.acked:
                already.append(i)
                continue
            state = "active_acked" if a.active else "cleared"
            a = replace(a, state=state, acked_t=t, acked_wall=wall, acked_by=station)
            self._put(a)
            done.append(i)
            self._tell("alarm_ack", 2, f"alarm {a.id} acknowledged by {station} {self._what(a)}")
        if done:
            self._publish()
        return {"acknowledged": done, "already": already}

    # Internals ---------------------------------------------------------------------------------------
    @staticmethod
    def _what(a: Alarm) -> str:
        return f"[{a.severity}] {a.source}: {a.text}"

    def _tell(self, kind: str, level: int, message: str) -> None:
        if self._on_change is not None:
            self._on_change(kind, level, message)

    def _put(self, a: Alarm, new: bool = False) -> None:
        if a.state == "cleared":
            self._list.pop(a.id, None)
            if self._by_key.get(a.key) == a.id:
                del self._by_key[a.key]
        else:
            self._list[a.id] = a
            self._by_key[a.key] = a.id
        if new:
            self._history.append(a)
        else:   # the history holds the latest version of each alarm (searched from the newest end: short)
            for k in range(len(self._history) - 1, -1, -1):
                if self._history[k].id == a.id:
                    self._history[k] = a
                    break

    def _publish(self) -> None:
        self.version += 1
        self._active_cache = tuple(sorted(self._list.values(), key=lambda a: -a.id))
        self._active_dicts = tuple(a.as_dict() for a in self._active_cache)
        self._history_cache = tuple(reversed(self._history))


_EVENT = re.compile(r"^(?:ALARM|alarm) (?P<id>\d+) (?P<what>raised again|raised|cleared|acknowledged by (?P<by>\S+)) "
                    r"\[(?P<severity>alarm|warning|info)\] (?P<source>.*?): (?P<text>.*)$", re.S)


def parse_alarm_event(message: str) -> dict | None:
    """One /events message written by `AlarmBook` -> {id, action ("raised", "cleared", "acknowledged"), by,
    severity, source, text}; None for any other message."""
    m = _EVENT.match(message)
    if m is None:
        return None
    what = m["what"]
    action = "acknowledged" if what.startswith("acknowledged") else "raised" if what.startswith("raised") else "cleared"
    return {"id": int(m["id"]), "action": action, "by": m["by"], "severity": m["severity"],
            "source": m["source"], "text": m["text"]}


class Debounce:
    """A boolean with hysteresis in time and level: `on` after the input was true for `on_s`, off again after it
    was false for `off_s` (so a saturation at the edge does not chatter). An input of None is "in the band
    between the levels": it neither starts nor stops a change under way. Feed it once per tick with the mission
    time; feeding the same time twice changes nothing."""

    __slots__ = ("_since", "off_s", "on", "on_s")

    def __init__(self, on_s: float, off_s: float) -> None:
        self.on_s, self.off_s = on_s, off_s
        self.on = False
        self._since: float | None = None   # when the input last turned against `on` (None: it agrees)

    def feed(self, value: bool | None, t: float) -> bool:
        if value is None:
            if self._since is None:
                return self.on
            value = not self.on            # in the band while a change is under way: it goes on
        if value == self.on:
            self._since = None
        else:
            if self._since is None or t < self._since:   # t < since: a sim reset restarted the clock
                self._since = t
            if t - self._since >= (self.on_s if value else self.off_s):
                self.on, self._since = value, None
        return self.on
