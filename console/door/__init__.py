"""The console's front door: who is asking and what a request may cost, before any work is done. One package,
below both the REST API (console/api) and the viewer (console/viewer), which both stand on it; it imports neither.

    auth.py        credentials (Bearer token, station credentials, session cookie + anti-CSRF token, viewer
                   passes), stations as identities, Host and Origin checks, loopback and the console's hosts
    guard.py       FrontDoor: limits before any work (Host, credential before body, station header, anti-CSRF,
                   authority before rates, per-station command rates, body size, streams, websocket
                   connections, header deadline); TokenBucket
    throttle.py    wrong credentials per client address: back-off after 10 a minute, the alarm list's warning
    relay.py       the viewer's front door at /viewer/ on the API port: page, credential and Origin checked on the
                   websocket upgrade, one-time tickets, message pacing, the relay to viser's internal port
    tokenstore.py  the API token serve generates, kept in the user's config dir across restarts (0600); the
                   stations' sessions kept beside it

May import the loop's conditions (the throttle's alarm); never the API's routes, the scene or the server wiring
(tests/test_imports.py).
"""
