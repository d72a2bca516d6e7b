"""The REST API and its front door.

    app.py         create_app: the FastAPI application (exception handlers, routers, the dashboard, FrontDoor)
    deps.py        what routes depend on: the caller's station, reads' credential, running a command
    routes/        one router per resource (state, mission, tugs, placement, session, recordings), response_model on each
    docs.py        /docs (Swagger UI), /redoc and /openapi.json, offline: assets from the fastapi-offline package
    models.py      request and response models: the OpenAPI schema and console.client's field names
    auth.py        credentials (Bearer token, station credentials, session cookie + anti-CSRF token), stations
                   as identities, Host and Origin checks
    guard.py       FrontDoor: limits before any work (Host, credential before body, station header, anti-CSRF,
                   authority before rates, per-station command rates, body size, streams, websocket
                   connections, header deadline)
    throttle.py    wrong credentials per client address: back-off after 10 a minute, the alarm list's warning

May import the loop's commands and snapshots and the viewer's front door (console.viewer.proxy); never the
scene itself, the live link or the server wiring (tests/test_imports.py).
"""

__all__ = ["create_app"]


def __getattr__(name: str):
    # Lazy: auth and guard are also the viewer's, and must import without pulling in the whole application.
    if name == "create_app":
        from .app import create_app
        return create_app
    raise AttributeError(name)
