"""The mission's state as every reader sees it: one immutable snapshot per tick, published by the loop.

    snapshot.py   Snapshot (the whole state after a tick; `Snapshot.at` for a replayed instant), TugState (one
                  tug), LoopStats (timing); tug_arrays: a tug list as the engine's arrays (B, u_max, available)

The API's response models (console.api.models) and the viewer's drawing (console.viewer.scene) read these
fields; `as_dict()` is the JSON the REST API and the dashboard's stream serve.
"""

from .snapshot import IDLE_STATS, LoopStats, Snapshot, TugState, tug_arrays

__all__ = ["IDLE_STATS", "LoopStats", "Snapshot", "TugState", "tug_arrays"]
