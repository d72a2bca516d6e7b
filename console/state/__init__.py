"""The mission's state as every reader sees it: one immutable snapshot per tick, published by the loop.

    snapshot.py   Snapshot (the whole state after a tick; `Snapshot.at` for a replayed instant), TugState (one
                  tug), LoopStats (timing); tug_arrays: a tug list as the engine's arrays (B, u_max, available);
                  `doc`: a field declared with its description
    alarm.py      Alarm: one row of the alarm book (console.loop.alarms keeps the book)

The API's response models (console.api.models) are generated from these fields and their descriptions; the
viewer's drawing (console.viewer.scene) reads them; `as_dict()` is the JSON the REST API and the dashboard's
stream serve. Plain dataclasses: importing them loads no numerics (numpy and the engine only in tug_arrays).
"""

from .alarm import Alarm
from .snapshot import IDLE_STATS, LoopStats, Snapshot, TugState, doc, tug_arrays

__all__ = ["IDLE_STATS", "Alarm", "LoopStats", "Snapshot", "TugState", "doc", "tug_arrays"]
