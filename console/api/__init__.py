"""The REST API.

    app.py         create_app: the FastAPI application (exception handlers, routers, the dashboard, FrontDoor)
    deps.py        what routes depend on: the caller's station, reads' credential, running a command
    routes/        one router per resource (state, mission, tugs, placement, session, recordings), response_model on each
    docs.py        /docs (Swagger UI), /redoc and /openapi.json, offline: assets from the fastapi-offline package
    models/        request and response models, one module per resource (state, alarms, mission, session,
                   recordings, fleet, placement, requests; table: ROUTE_MODELS): the OpenAPI schema and
                   console.client's field names; the package loads a module when one of its names is asked for

The front door it stands behind (credentials, limits, the viewer's relay) is console/door, shared with the viewer.
May import the loop's commands and snapshots, the front door and the recordings folder; never the scene itself,
the live link or the server wiring (tests/test_imports.py). `create_app` is in app.py.
"""
