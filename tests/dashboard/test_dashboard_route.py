"""Drawing and sending a route in Chromium (issue 21): clicks on the position plot add waypoints (headings along
the legs), the table edits them, the console refuses a route naming its failing leg, a good one runs (the API
shows the waypoints drawn), and Pause / Abort act on it."""

import pytest
from serverutil import TOKEN, running_console, wait_until

pytestmark = pytest.mark.browser


def test_draw_edit_send_pause_and_abort_a_route(tmp_path, page):
    with running_console(tmp_path, rate_hz=50, record=False) as (svc, c, base):
        page.goto(base + "/")
        page.wait_for_selector("#conn.ok", timeout=15000)
        page.fill("#token", TOKEN)
        page.click("#signin-button")
        page.wait_for_selector("#signin-state.yes", timeout=20000)
        page.click("#route-box summary")
        page.click("#route-draw")
        box = page.locator("#map").bounding_box()
        for fx, fy in ((0.75, 0.45), (0.85, 0.3)):
            page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
        rows = page.locator("#route-wps tbody tr")
        wait_until(lambda: rows.count() == 2, timeout=10)
        wps = [[float(page.locator(f'#route-wps input[data-i="{i}"][data-k="{k}"]').input_value()) for k in ("x", "y")]
               for i in range(2)]
        assert wps[0] != wps[1]
        # A waypoint moved far outside the workspace: refused whole, naming the leg; nothing moves.
        far = page.locator('#route-wps input[data-i="1"][data-k="x"]')
        far.fill("100000")
        far.dispatch_event("change")
        page.click("#route-send")
        page.wait_for_function("document.querySelector('#route-msg').textContent.includes('leg 2')", timeout=10000)
        assert "refused" in page.inner_text("#route-msg")
        assert c.get("/api/route").json()["state"] is None
        far.fill(str(wps[1][0]))
        far.dispatch_event("change")
        page.click("#route-send")
        page.wait_for_function("document.querySelector('#route-msg').textContent.includes('under way')", timeout=10000)
        r = c.get("/api/route").json()
        assert r["state"] == "running" and r["name"] == "dashboard" and len(r["legs"]) == 2, r
        assert [[g["to"]["x"], g["to"]["y"]] for g in r["legs"]] == wps
        assert page.locator("#route-wps tbody tr").count() == 0          # sent: the draft is cleared
        page.wait_for_function("document.querySelector('#route-status').textContent.includes('leg 1/2')",
                               timeout=10000)
        page.click("#route-pause")
        wait_until(lambda: c.get("/api/route").json()["state"] == "paused", timeout=10)
        page.click("#route-abort")
        wait_until(lambda: c.get("/api/route").json()["state"] == "aborted", timeout=10)
