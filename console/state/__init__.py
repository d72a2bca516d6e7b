"""The mission's state as every reader sees it: one immutable snapshot per tick, published by the loop.

    snapshot.py   Snapshot (the whole state after a tick), TugState (one tug), LoopStats (timing)

The API's response models (console.api.models) and the viewer's drawing (console.viewer.scene) read these
fields; `as_dict()` is the JSON the REST API and the dashboard's stream serve.
"""

from .snapshot import LoopStats, Snapshot, TugState

__all__ = ["Snapshot", "TugState", "LoopStats"]
