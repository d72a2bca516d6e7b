"""Issue 22 items 3 and 7: the header's alarm summary is one line that never grows (10 active alarms: header at
most 60 px high), and one screen: at 1920x1080 the position plot, status, alarm list, fleet table and e-stop are
visible without scrolling; at 1280x800 the plot, status, alarm summary and e-stop (by bounding boxes)."""

import pytest
from serverutil import TOKEN, running_console, wait_until

from console.loop.alarms import Condition

pytestmark = pytest.mark.browser


def _open(chromium, base, w, h):
    ctx = chromium.new_context(viewport={"width": w, "height": h})
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base + "/")
    page.wait_for_selector("#conn.ok", timeout=15000)
    page.fill("#token", TOKEN)
    page.click("#signin-button")
    page.wait_for_selector("#signin-state.yes", timeout=20000)
    page.wait_for_selector("#fleet tbody tr", timeout=10000)
    return ctx, page, errors


def _with_extra_alarms(loop, n):
    """The loop's conditions of every tick, plus n warnings of a made-up source (an external condition source,
    as the API's failed sign-ins are: the real alarm book and stream carry them to the page)."""
    extra = tuple(Condition(f"test:{k}", "warning", f"test source {k}",
                            f"a long alarm text number {k} that would wrap over several lines of a header " * 2)
                  for k in range(n))
    loop.condition_sources.append(lambda: extra)


def _visible(page, selector):
    """The element's box lies wholly inside the viewport, the page not scrolled."""
    assert page.evaluate("window.scrollY") == 0
    vw, vh = page.viewport_size["width"], page.viewport_size["height"]
    b = page.locator(selector).first.bounding_box()
    assert b is not None and b["width"] > 0 and b["height"] > 0, (selector, b)
    return b["x"] >= 0 and b["y"] >= 0 and b["x"] + b["width"] <= vw + 0.5 and b["y"] + b["height"] <= vh + 0.5, b


def test_header_is_one_line_with_10_active_alarms(tmp_path, chromium, artifacts):
    with running_console(tmp_path, rate_hz=50, record=False) as (svc, c, base):
        _with_extra_alarms(svc.loop, 10)
        for w, h in ((1280, 800), (1920, 1080)):
            ctx, page, errors = _open(chromium, base, w, h)
            try:
                page.wait_for_function("document.querySelectorAll('#alarm-list tbody tr').length >= 10",
                                       timeout=10000)
                head = page.inner_text("#alarms")
                assert head.startswith("10 WARNING (10 unack.) — newest: test source"), head
                hh = page.locator("header").bounding_box()["height"]
                assert hh <= 60, (w, hh)
                page.screenshot(path=str(artifacts / f"dashboard-10-alarms-{w}x{h}.png"))
                assert not errors, errors
            finally:
                ctx.close()
        assert len([a for a in c.get("/api/alarms").json()["active"] if a["key"].startswith("test:")]) == 10


@pytest.mark.parametrize(("w", "h", "must"), [
    (1920, 1080, ["#map", "section.status", "#alarm-list", "#alarm-panel", "#fleet", "#estop", "#alarms"]),
    (1280, 800, ["#map", "section.status", "#alarms", "#estop"]),
])
def test_one_screen(tmp_path, chromium, artifacts, w, h, must):
    with running_console(tmp_path, rate_hz=50, record=False) as (svc, _c, base):
        _with_extra_alarms(svc.loop, 3)                      # an alarm list with rows in it
        ctx, page, errors = _open(chromium, base, w, h)
        try:
            page.wait_for_function("document.querySelectorAll('#alarm-list tbody tr').length >= 3", timeout=10000)
            wait_until(lambda: page.locator("#map").bounding_box()["height"] > 200, 5, what="the plot laid out")
            page.screenshot(path=str(artifacts / f"dashboard-one-screen-{w}x{h}.png"))
            bad = {sel: r for sel in must if not (r := _visible(page, sel))[0]}
            assert not bad, bad
            assert not errors, errors
        finally:
            ctx.close()
