"""The 3D operator scene (viser) and its replay.

    scene.py    LiveScene: one viser server, a ClientView per browser (its own gizmos, replay and authority);
                SceneView draws a snapshot or a recorded instant
    placement.py the placement layer: heat map on the hull, suggestion ghosts, re-grasp plan; the Placement
                buttons (suggest, apply, accept a re-grasp)
    fleet.py    the Live fleet buttons (live plant): arm / disarm the fleet or a tug, accept a tug back, with a
                confirmation for what moves thrust
    replay.py   ReplaySource / Replayer: a recording's instants through the same drawing code
    proxy.py    the viewer's front door at /viewer/ on the API port: page, credential and Origin checked on the
                websocket upgrade, one-time tickets, message pacing
    door.py     the guard on viser's internal port: only connections the front door relays (a one-time door
                ticket checked in the opening handshake), a connection cap, idle handshakes cut

May import the loop's commands and snapshots, console.api.auth, console.api.guard and console.api.models; never
the REST routes.
"""

__all__ = ["LiveScene", "SceneView", "SceneError", "ReplaySource", "Replayer"]


def __getattr__(name: str):
    # Lazy: viser starts nothing on import, but it is heavy, and proxy.py must import without the scene.
    if name in ("LiveScene", "SceneView", "SceneError"):
        from . import scene
        return getattr(scene, name)
    if name in ("ReplaySource", "Replayer"):
        from . import replay
        return getattr(replay, name)
    raise AttributeError(name)
