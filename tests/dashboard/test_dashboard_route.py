"""The position plot draws the no-go zones and the route under way (issue 21 item 5), in Debian's chromium against
a real console: counted in the canvas's own pixels by the colours the plot reserves for them (web/plot.js). And
drawing and sending a route: clicks on the plot add waypoints (headings along the legs), the table edits them,
the console refuses a route naming its failing leg, a good one runs (the API shows the waypoints drawn), and
Pause / Abort act on it."""

from importlib import resources

import pytest
from serverutil import TOKEN, running_console, wait_until
from test_dashboard import _open

pytestmark = pytest.mark.browser

CHART = """
[area]
polygon = [[-20.0, -20.0], [20.0, -20.0], [20.0, 20.0], [-20.0, 20.0]]

[[nogo]]
name = "quay"
polygon = [[4.0, -10.0], [6.0, -10.0], [6.0, -3.0], [4.0, -3.0]]
margin_m = 0.5
"""

# Pixels of the route's cyan (#00e5ff) and of the zones' magenta (#ff4fd8 outline, its fill blended on the dark
# background).
COUNT = """() => {
  const c = document.getElementById('map'), d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let cyan = 0, magenta = 0;
  for (let i = 0; i < d.length; i += 4) {
    const r = d[i], g = d[i + 1], b = d[i + 2];
    if (r < 40 && g > 200 && b > 230) cyan++;
    if (r > 90 && g < 70 && b > 80 && r > 1.05 * b) magenta++;
  }
  return {cyan, magenta};
}"""


@pytest.fixture()
def browser(chromium):
    ctx = chromium.new_context()
    yield ctx
    ctx.close()


def _count(page):
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    return page.evaluate(COUNT)


def test_zones_and_route_drawn_on_the_position_plot(tmp_path, browser):
    p = tmp_path / "harbour.toml"
    p.write_text((resources.files("engine") / "scenarios" / "paper-sim.toml").read_text() + CHART)
    with running_console(tmp_path, scenario=str(p), rate_hz=50, record=False) as (svc, c, base):
        page, errors = _open(browser, base, 1280, 800)
        page.wait_for_function("document.getElementById('plot-scale').dataset.metres")
        first = _count(page)
        assert first["cyan"] == 0                    # no route yet
        r = c.post("/api/route", json={"waypoints": [{"x": 8.0, "y": -1.0}, {"x": 8.0, "y": -12.0}]})
        assert r.status_code == 200, r.text
        # The fit view frames the route: the quay beside it comes into view, filled, and the legs are drawn.
        wait_until(lambda: _count(page)["cyan"] > 200 and _count(page)["magenta"] > 500, timeout=20,
                   what="route and quay drawn")
        assert c.delete("/api/route").status_code == 200
        wait_until(lambda: _count(page)["cyan"] == 0, timeout=20, what="route gone after abort")
        assert not errors, errors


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
