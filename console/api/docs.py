"""Offline API docs: Swagger UI at `/docs` and ReDoc at `/redoc`, their assets served by the console itself.

FastAPI's default pages load Swagger UI and ReDoc from a CDN (and ReDoc's fonts from Google), so on a boat, a
test bench or any machine without the internet `/docs` is a blank page. Here the assets come from the
`fastapi-offline` package (MIT; it ships swagger-ui-dist's `swagger-ui-bundle.js` and `swagger-ui.css` and
ReDoc's `redoc.standalone.js` as package data): they are served at `/docs/assets/` and the pages are FastAPI's own
`get_swagger_ui_html` / `get_redoc_html` pointed at them, with no Google fonts and a local favicon. Only the
package's static folder is used, not its `FastAPIOffline` app factory (the console builds its own app).

The pages and `/openapi.json` follow the API's read rule (`read_dependency`, the API's `read_token`): open on a
loopback bind, the credential beyond it (the bearer token, or the dashboard's session cookie: a browser signed in
to the dashboard opens /docs and its "Try it out" calls carry that cookie). The assets are the libraries' public
code and say nothing about the mission, so they are served to anyone who passes the front door (like web/).

Nothing on these pages may leave the machine: ReDoc's bundle hard-codes one outside image (the logo beside
"API docs by Redocly"), which is served here pointing at the local favicon instead, and both pages carry a
Content-Security-Policy that lets them load only from this console (so a future bundle that reaches out is
stopped by the browser, and shows as a CSP error, rather than leaking the operator's address).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import Depends, FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

__all__ = ["ASSETS", "ASSETS_URL", "add_offline_docs", "assets_dir"]

#: Where the assets are served.
ASSETS_URL = "/docs/assets"
#: The files the pages load (all inside the package's static folder).
ASSETS = ("swagger-ui-bundle.js", "swagger-ui.css", "redoc.standalone.js", "favicon.png")
#: The one outside URL in ReDoc's bundle, and what it is served as (relative to /redoc: the local favicon).
REDOC_LOGO = (b'"https://cdn.redoc.ly/redoc/logo-mini.svg"', b'"' + ASSETS_URL.lstrip("/").encode() + b'/favicon.png"')
#: The docs pages load from this console only. (Swagger UI starts from an inline script; both libraries inject
#: inline styles and use data: images; neither needs eval.)
CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
       "img-src 'self' data:; font-src 'self' data:; connect-src 'self'; worker-src 'self' blob:; "
       "frame-ancestors 'self'; base-uri 'self'; form-action 'self'")
_HEADERS = {"Content-Security-Policy": CSP, "X-Content-Type-Options": "nosniff", "Cache-Control": "no-cache"}


def assets_dir() -> Path:
    """fastapi-offline's static folder, checked to hold every asset the pages load."""
    try:
        import fastapi_offline  # here, to name the package if an install lost it
    except ImportError as e:  # a broken install: say which package brings the assets
        raise RuntimeError("the API docs' assets come from the fastapi-offline package: pip install "
                           f"fastapi-offline ({e})") from None
    d = Path(fastapi_offline.__file__).resolve().parent / "static"
    missing = [a for a in ASSETS if not (d / a).is_file()]
    if missing:
        raise RuntimeError(f"fastapi-offline's static folder {d} lacks {', '.join(missing)}; reinstall it")
    return d


def add_offline_docs(app: FastAPI, read_dependency, *, docs_url: str = "/docs", redoc_url: str = "/redoc",
                     openapi_url: str = "/openapi.json") -> None:
    """Serve the OpenAPI schema, Swagger UI and ReDoc on `app` (made with docs_url, redoc_url and openapi_url
    None, so FastAPI adds none of its own), each behind `read_dependency`. Call before any catch-all mount."""
    if app.docs_url or app.redoc_url or app.openapi_url:
        raise ValueError("create the FastAPI app with docs_url=None, redoc_url=None, openapi_url=None")
    static = assets_dir()
    guard = [Depends(read_dependency)]

    @app.get(openapi_url, include_in_schema=False, dependencies=guard)
    async def openapi_schema() -> JSONResponse:
        return JSONResponse(app.openapi())

    @app.get(docs_url, include_in_schema=False, dependencies=guard)
    async def swagger_ui(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        r = get_swagger_ui_html(openapi_url=root + openapi_url, title=f"{app.title} - Swagger UI",
                                swagger_js_url=f"{root}{ASSETS_URL}/swagger-ui-bundle.js",
                                swagger_css_url=f"{root}{ASSETS_URL}/swagger-ui.css",
                                swagger_favicon_url=f"{root}{ASSETS_URL}/favicon.png",
                                swagger_ui_parameters=app.swagger_ui_parameters)
        r.headers.update(_HEADERS)
        return r

    @app.get(redoc_url, include_in_schema=False, dependencies=guard)
    async def redoc(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        r = get_redoc_html(openapi_url=root + openapi_url, title=f"{app.title} - ReDoc",
                           redoc_js_url=f"{root}{ASSETS_URL}/redoc.standalone.js",
                           redoc_favicon_url=f"{root}{ASSETS_URL}/favicon.png", with_google_fonts=False)
        r.headers.update(_HEADERS)
        return r

    bundle: dict[str, bytes] = {}

    # Before the mount: this route wins for the one file served changed.
    @app.get(f"{ASSETS_URL}/redoc.standalone.js", include_in_schema=False)
    async def redoc_bundle() -> Response:
        if "js" not in bundle:
            bundle["js"] = (static / "redoc.standalone.js").read_bytes().replace(*REDOC_LOGO)
        return Response(bundle["js"], media_type="text/javascript",
                        headers={"Cache-Control": "public, max-age=3600", "X-Content-Type-Options": "nosniff"})

    app.mount(ASSETS_URL, StaticFiles(directory=str(static)), name="docs-assets")
