"""The dashboard's Placement panel (web/placement.js) in Debian's headless chromium against a real console: the
heat map around the hull, Suggest placement -> ghost tugs with the capability before and after, Apply by the
station in command, and a second signed-in dashboard refused."""

import pytest
from serverutil import running_console, wait_until
from test_dashboard import _open, _sign_in

pytestmark = pytest.mark.browser


@pytest.fixture
def browser(chromium):
    ctx = chromium.new_context()
    yield ctx
    ctx.close()


def test_suggest_and_apply_from_the_dashboard(tmp_path, browser, chromium, artifacts):
    with running_console(tmp_path, rate_hz=50) as (_svc, c, base):
        page, errors = _open(browser, base)
        station = _sign_in(page)
        # the heat map: one segment per station of GET /api/placement, around the hull
        h = c.get("/api/placement").json()["heat"]
        page.wait_for_function(f"document.querySelectorAll('#pl-map line.heat').length === {len(h['points'])}",
                               timeout=10000)
        assert "one more tug alone adds nothing" in page.inner_text("#pl-heat")   # the paper's symmetric layout
        assert page.eval_on_selector_all("#pl-map circle.tug", "cs => cs.length") == 6
        page.click("#pl-suggest")
        page.wait_for_selector("#pl-apply:not([hidden])", timeout=30000)
        p = c.get("/api/state").json()["proposal"]
        assert p["source"] == station
        assert page.eval_on_selector_all("#pl-map circle.ghost", "cs => cs.length") == 6
        cx = page.eval_on_selector_all("#pl-map circle.ghost", "cs => cs.map(c => +c.getAttribute('cx'))")
        assert cx == pytest.approx([g["x"] for g in p["tugs"]], abs=1e-9)
        txt = page.inner_text("#pl-proposal")
        assert f"Suggested layout {p['id']}" in txt and f"{p['after']['objective_n']:.1f} N" in txt
        page.screenshot(path=str(artifacts / "dashboard-placement.png"), full_page=True)
        # another dashboard (its own station) may look but not apply
        other_ctx = chromium.new_context()
        try:
            other, _ = _open(other_ctx, base)
            _sign_in(other)
            other.wait_for_selector("#pl-apply:not([hidden])", timeout=10000)
            other.click("#pl-apply")
            other.wait_for_selector("#pl-msg.error", timeout=10000)
            assert "in command" in other.inner_text("#pl-msg")
        finally:
            other_ctx.close()
        page.click("#pl-apply")
        page.wait_for_selector("#pl-apply", state="hidden", timeout=10000)
        s = wait_until(lambda: (lambda s: s if s["proposal"] is None else None)(c.get("/api/state").json()))
        for g, t in zip(p["tugs"], s["tugs"]):
            assert (t["x"], t["y"]) == (pytest.approx(g["x"]), pytest.approx(g["y"]))
        page.wait_for_function("document.querySelectorAll('#pl-map circle.ghost').length === 0", timeout=10000)
        # the heat map follows: after the new layout its exact gain is drawn (and said)
        page.wait_for_function("document.getElementById('pl-heat').textContent.includes('adds up to')",
                               timeout=10000)
        assert errors == []
