"""One router per resource; each factory takes the app's `ApiDeps` (console.api.deps).

    state.py       GET /api/state, /api/stream (SSE), /api/plan, /api/scenario, /api/capability
    mission.py     /api/command (+ take), /api/goal, /api/hold, /api/estop (+ reset), /api/gains, /api/sim/reset
    tugs.py        /api/tugs (list, add), /api/tugs/{id} (get, change, remove, accept), /api/arm, /api/disarm
    session.py     /api/session (sign in, who am I, sign out), /api/viewer
    recordings.py  /api/recordings (list, download, delete), /api/replay/{name}
    alarms.py      /api/alarms (list, history), /api/alarms/ack, /api/estimates/reset, /api/history (charts)
    replay.py      /api/replay (what the caller's viewer clients show; DELETE: back to live)
    route.py       /api/route (load, state, pause, resume, skip, abort), /api/route/plan (proposed around zones)
"""
