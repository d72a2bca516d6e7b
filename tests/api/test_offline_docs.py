"""/docs (Swagger UI) and /redoc (ReDoc) render with every request that would leave the machine blocked, from
assets the console serves itself; the pages and the schema keep the API's read rule."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest
from serverutil import TOKEN, running_console, wait_until

LOOPBACK = {"127.0.0.1", "localhost", "::1", "[::1]"}
ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"  # screenshots (git-ignored)


def _operations(spec: dict) -> list[tuple[str, str]]:
    """(METHOD, path) of every operation in an OpenAPI document (computed from the schema, not the page)."""
    verbs = {"get", "put", "post", "delete", "patch", "head", "options", "trace"}
    return sorted((m.upper(), p) for p, item in spec["paths"].items() for m in item if m in verbs)


def _offline_page(chromium):
    """A page whose every request not to loopback is aborted (and listed); CSP refusals are listed too."""
    ctx = chromium.new_context(viewport={"width": 1440, "height": 900})
    page = ctx.new_page()
    page.blocked, page.seen, page.csp, page.errors = [], [], [], []

    def route(r):
        url = r.request.url
        page.seen.append(url)
        if urlsplit(url).hostname in LOOPBACK or url.startswith(("data:", "blob:")):
            r.continue_()
        else:
            page.blocked.append(url)
            r.abort()

    page.route("**/*", route)
    page.on("console", lambda m: page.csp.append(m.text) if "Content Security Policy" in m.text else None)
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    return ctx, page


@pytest.mark.browser
def test_docs_and_redoc_render_offline(tmp_path, chromium):
    with running_console(tmp_path, rate_hz=20, record=False) as (_svc, c, base):
        ops = _operations(c.get("/openapi.json").json())
        assert ("POST", "/api/goal") in ops and len(ops) > 20
        ctx, page = _offline_page(chromium)
        ARTIFACTS.mkdir(exist_ok=True)
        try:
            page.goto(base + "/docs")
            # Swagger UI lists every operation (one .opblock each, expanded by tag by default).
            # Polled from here: the page's CSP forbids eval, which wait_for_function's string predicates need.
            wait_until(lambda: page.locator(".opblock").count() >= len(ops), 60, 0.25)
            methods = [m.strip() for m in page.locator(".opblock .opblock-summary-method").all_inner_texts()]
            paths = [e.get_attribute("data-path") for e in page.locator(".opblock .opblock-summary-path").all()]
            shown = sorted(zip(methods, paths))
            assert shown == ops
            page.screenshot(path=str(ARTIFACTS / "docs-swagger-1440x900.png"))
            page.goto(base + "/redoc")
            wait_until(lambda: page.locator('[data-section-id*="operation/"]').count() >= len(ops), 60, 0.25)
            assert page.get_by_text("/api/goal", exact=True).count() >= 1
            # The Redocly logo is the bundle's one outside image: served from here instead.
            logo = page.get_attribute("img[alt='redocly logo']", "src")
            assert logo is not None and not logo.startswith("http"), logo
            page.screenshot(path=str(ARTIFACTS / "docs-redoc-1440x900.png"))
            assert page.blocked == [], page.blocked
            assert page.csp == [], page.csp
            assert page.errors == [], page.errors
            assert all(urlsplit(u).hostname in LOOPBACK for u in page.seen if u.startswith("http")), page.seen
            assert any(u.endswith("/docs/assets/swagger-ui-bundle.js") for u in page.seen)
            assert any(u.endswith("/docs/assets/redoc.standalone.js") for u in page.seen)
        finally:
            ctx.close()


@pytest.mark.process
def test_docs_pages_carry_a_local_only_csp(tmp_path):
    with running_console(tmp_path, rate_hz=20, record=False) as (_svc, _c, base):
        for path in ("/docs", "/redoc"):
            r = httpx.get(base + path)
            assert r.status_code == 200
            assert "cdn.jsdelivr.net" not in r.text and "fonts.googleapis" not in r.text and "tiangolo" not in r.text
            csp = r.headers["content-security-policy"]
            assert "default-src 'self'" in csp and "connect-src 'self'" in csp and "img-src 'self' data:" in csp
        js = httpx.get(base + "/docs/assets/redoc.standalone.js")
        assert js.status_code == 200 and b"cdn.redoc.ly" not in js.content and len(js.content) > 500_000
        for asset in ("swagger-ui-bundle.js", "swagger-ui.css", "favicon.png"):
            assert httpx.get(f"{base}/docs/assets/{asset}").status_code == 200, asset


@pytest.fixture
def remote_rules_app():
    """The API app as `serve` builds it when bound beyond loopback: reads need the credential."""
    from console.api.app import create_app
    from console.loop import ControlLoop
    from console.server import ApiThread
    from engine import load_scenario

    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=20).start()
    try:
        with ApiThread(create_app(loop, token=TOKEN, require_token_for_reads=True)) as api:
            yield api.base
    finally:
        loop.stop()


@pytest.mark.browser
def test_docs_and_schema_need_the_credential_when_reads_do(remote_rules_app, chromium):
    base = remote_rules_app
    bearer = {"Authorization": f"Bearer {TOKEN}"}
    for path in ("/docs", "/redoc", "/openapi.json"):
        r = httpx.get(base + path)
        assert r.status_code == 401 and "error" in r.json(), (path, r.status_code)
        assert httpx.get(base + path, headers=bearer).status_code == 200, path
    # The libraries' public code is not mission data: served without the credential (like the dashboard's files).
    assert httpx.get(base + "/docs/assets/swagger-ui-bundle.js").status_code == 200
    # A browser signed in to the dashboard (its session cookie) opens the docs, still with nothing leaving.
    ctx, page = _offline_page(chromium)
    try:
        page.goto(base + "/docs")
        assert "missing bearer token" in page.content()
        r = page.request.post(base + "/api/session", headers=bearer)
        assert r.status == 200
        page.goto(base + "/docs")
        page.wait_for_selector(".opblock", timeout=60000)
        assert page.locator(".opblock").count() > 20
        assert page.blocked == [] and page.csp == [] and page.errors == []
    finally:
        ctx.close()
