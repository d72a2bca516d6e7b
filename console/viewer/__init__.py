"""The 3D operator scene (viser) and its replay.

    scene.py    the viewer's public face: LiveScene, SceneView, serve_replay (the standalone replay) and the names
                below, re-exported
    sessions.py LiveScene: one viser server, a ClientView per browser (authorized by a one-time ticket, or a
                watcher), the update thread; sessions_conn.py the one place that reads viser's internals
    controls.py ClientView: one client's own SceneView and, when authorized, its Mission / Gains / Selected tug
                controls, E-STOP, replay and camera; panels.py its Recordings folder and "Undo layout"
    drawing.py  SceneView: draws a snapshot (live or a recorded instant) onto a viser target, a handle touched
                only when its value changed; composed of capability.py (curves, force arrows, environment,
                the Capability folder; SceneCache), overlays.py (planned path, route, trail; the Charts)
                and placement.py's layer
    style.py, shapes.py  sizes and colours; the yaw quaternion, segments, the hull prism, a plan's path
    placement.py the placement layer: heat map on the hull, suggestion ghosts, re-grasp plan; the Placement
                buttons (suggest, apply, accept a re-grasp)
    fleet.py    the Live fleet buttons (live plant): arm / disarm the fleet or a tug, accept a tug back, with a
                confirmation for what moves thrust
    replay.py   ReplaySource / Replayer: a recording's instants through the same drawing code
    door.py     the guard on viser's internal port: only connections the front door (console/door/relay.py)
                relays (a one-time door ticket checked in the opening handshake), a connection cap, idle
                handshakes cut

May import the loop's commands and snapshots, the front door (console.door), the recordings and
console.api.models; never the REST routes.
"""

__all__ = ["LiveScene", "ReplaySource", "Replayer", "SceneError", "SceneView"]


def __getattr__(name: str):
    # Lazy: viser starts nothing on import, but it is heavy: the package map imports without the scene.
    if name in ("LiveScene", "SceneView", "SceneError"):
        from . import scene
        return getattr(scene, name)
    if name in ("ReplaySource", "Replayer"):
        from . import replay
        return getattr(replay, name)
    raise AttributeError(name)
