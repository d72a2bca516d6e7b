"""The operator's 3-D view (Viser): the barge, its tugs, the goal, the plan, capability and live charts.

This module is its public face (the parts: console/viewer/__init__.py); `serve_replay` lives here.

Two layers, so that the drawing does not care where the state comes from:

  * `SceneView` draws a `console.state.Snapshot` (the loop's, or a replayed instant made by `Snapshot.at`, the
    one declaration of what is drawn) onto a viser target: a `viser.ViserServer` (every client: the
    standalone `tugswarm replay`, tests) or one `viser.ClientHandle` (that client only: its scene and GUI
    are client-scoped). It keeps the last drawn value of every handle and touches a handle only when its
    value changed (about 45 us per handle update), and it computes capability curves only when the layout or
    the availability mask changes (through a `SceneCache` shared by the views of one scene, keyed by layout).
    Recording replay feeds it recorded states through the same `draw`.
  * `LiveScene` wires a `ControlLoop` to one `ClientView` per connected viewer client, built on connect and
    dropped on disconnect. The server scope holds no interactive element at all (any websocket client could
    write to it); each client's view lives in its own scope, whose handlers only receive that client's
    messages. A client that presented a valid one-time ticket (`issue_ticket(station)`, handed out by the
    authenticating front door in `console.door.relay`) is *authorized*: gizmos, the Mission / Gains /
    Selected tug / Recordings panels and the E-STOP (button and the Escape hotkey), every command carrying its
    station. Any other client (straight to the internal port, no or a spent ticket) is a *watcher*: the same
    scene without gizmos or command controls. An update thread (25 Hz by default) reads `loop.snapshot` and
    draws it into every live view inside that client's `atomic()`; every callback only *enqueues* a command
    (through the command gateway, console/loop/gateway.py, the REST API's policy: a stalled loop refuses all
    but the E-STOP; never a blocking wait): futures resolve on the loop thread, whose done-callback only puts
    the result on a queue; the update thread then notifies that client of a refusal and snaps its gizmo back
    to the loop's state. Gizmo callbacks are `async def`, so viser runs them in order on its event loop.
    Replay is per client (`replay(path, station)`): those clients' views draw the recording, the others stay
    live, and a replaying client's E-STOP still latches the live loop's e-stop.

The scene's frames (/barge, /barge/tug<id>, /goal, ...) are listed in console/viewer/drawing.py.
"""

from __future__ import annotations

import numpy as np

from .capability import CapInfo, SceneCache
from .controls import RELEASE_SETTLE_S, REPLAY_REFUSAL, UNDO_DEPTH, ClientView
from .drawing import SceneView, _pace
from .replay import Replayer, ReplaySource
from .sessions import LiveScene, SceneError, start_viser
from .shapes import planned_path, quat_yaw, yaw_quat
from .style import *  # noqa: F403  (the sizes and colours, for callers and tests)

__all__ = [
    "RELEASE_SETTLE_S",
    "REPLAY_REFUSAL",
    "UNDO_DEPTH",
    "CapInfo",
    "ClientView",
    "LiveScene",
    "SceneCache",
    "SceneError",
    "SceneView",
    "_pace",
    "planned_path",
    "quat_yaw",
    "serve_replay",
    "start_viser",
    "yaw_quat",
]


def serve_replay(path: str, host: str = "127.0.0.1", port: int = 8080):
    """A standalone viewer replaying `path`: returns (server, view, replayer); the caller blocks and stops."""
    src = ReplaySource(path)
    server = start_viser(host, port, "Tugswarm replay", src.state_at(src.start_s).pose)
    a = src.rec.control_arrays() if (src.end_s - src.start_s) < 1200 else None
    if a is not None and a["t"].size:
        lo, hi = a["pose"][:, :2].min(axis=0) - 5, a["pose"][:, :2].max(axis=0) + 5
        extent = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    else:
        p = np.array(src.state_at(src.start_s).pose[:2])
        extent = (p[0] - 50, p[0] + 50, p[1] - 50, p[1] + 50)
    ws = src.config.get("workspace")
    view = SceneView(server, hull_vertices=src.config.get("hull", {}).get("polygon"), extent=extent,
                     workspace=tuple(ws) if ws else None, interactive=False)
    rp = Replayer(src, view).start()
    return server, view, rp
