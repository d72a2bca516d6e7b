"""The position plot draws the no-go zones and the route under way (issue 21 item 5), in Debian's chromium against
a real console: counted in the canvas's own pixels by the colours the plot reserves for them (web/plot.js). And
drawing and sending a route: clicks on the plot add waypoints (headings along the legs), the table edits them,
the console refuses a route naming its failing leg, a good one runs (the API shows the waypoints drawn), and
Pause / Abort act on it. A drag moves a drawn waypoint; a route is saved to a file and loaded back."""

import re
from importlib import resources

import numpy as np
import pytest
from serverutil import HARBOUR, TOKEN, running_console, wait_until
from test_dashboard import _open

pytestmark = pytest.mark.browser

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


@pytest.fixture
def browser(chromium):
    ctx = chromium.new_context()
    yield ctx
    ctx.close()


def _count(page):
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    return page.evaluate(COUNT)


def test_zones_and_route_drawn_on_the_position_plot(tmp_path, browser):
    p = tmp_path / "harbour.toml"
    p.write_text((resources.files("engine") / "scenarios" / "paper-sim.toml").read_text() + HARBOUR)
    with running_console(tmp_path, scenario=str(p), rate_hz=50, record=False) as (_svc, c, base):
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


def _signed_in_drawing(page, base):
    """The dashboard signed in with the token, its Route section open and drawing on the plot."""
    page.goto(base + "/")
    page.wait_for_selector("#conn.ok", timeout=15000)
    page.fill("#token", TOKEN)
    page.click("#signin-button")
    page.wait_for_selector("#signin-state.yes", timeout=20000)
    page.click("#route-box summary")
    page.click("#route-draw")


def test_draw_edit_send_pause_and_abort_a_route(tmp_path, page):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        _signed_in_drawing(page, base)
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
        # While tracking, the Status card shows the cross- and along-track of the state (issue 21 item 1).
        page.wait_for_function("[...document.querySelectorAll('#status dt')].some(e => e.textContent === 'track line'"
                               " && e.nextElementSibling.textContent.startsWith('cross-track'))", timeout=10000)
        row = page.locator("#status dt", has_text="track line").locator("xpath=following-sibling::dd[1]")
        text = row.inner_text()
        assert re.fullmatch(r"cross-track \d+\.\d{3} m (left|right|on the line), along-track -?\d+\.\d{2} m", text), text
        assert float(text.split()[1]) < 0.05                  # the barge on its straight track line
        st = c.get("/api/state").json()
        assert st["cross_track_m"] is not None and abs(st["cross_track_m"]) < 0.05
        page.click("#route-pause")
        wait_until(lambda: c.get("/api/route").json()["state"] == "paused", timeout=10)
        page.click("#route-abort")
        wait_until(lambda: c.get("/api/route").json()["state"] == "aborted", timeout=10)


def test_drag_a_waypoint_save_the_route_to_a_file_and_load_it_back(tmp_path, page):
    """A drag on a drawn waypoint moves it (the plot pans otherwise); Save downloads the body of POST /api/route;
    Load takes that file back (and `ctl route load` takes it too); a bad file is refused naming the field, the
    draft kept."""
    import json

    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        _signed_in_drawing(page, base)
        box = page.locator("#map").bounding_box()
        pts = [(box["x"] + fx * box["width"], box["y"] + fy * box["height"]) for fx, fy in ((0.7, 0.5), (0.8, 0.35))]
        for x, y in pts:
            page.mouse.click(x, y)
        rows = page.locator("#route-wps tbody tr")
        wait_until(lambda: rows.count() == 2, timeout=10)

        def table():
            return [[float(page.locator(f'#route-wps input[data-i="{i}"][data-k="{k}"]').input_value())
                     for k in ("x", "y", "hdg")] for i in range(rows.count())]

        before = table()

        def pixel(x, y):
            """Where the plot draws world point (x, y) now (its box, scale and centre, as it publishes them: the
            canvas grows with the route table)."""
            b = page.locator("#map").bounding_box()
            k = float(page.get_attribute("#map", "data-px-per-m"))
            cx, cy = (float(v) for v in page.get_attribute("#map", "data-centre").split(","))
            return b["x"] + b["width"] / 2 + (x - cx) * k, b["y"] + b["height"] / 2 - (y - cy) * k

        # Drag waypoint 1 by 40 px right and 20 px down: it moves 40 px east and 20 px south, in metres.
        page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        x0, y0 = pixel(*before[0][:2])
        page.mouse.move(x0, y0)
        page.mouse.down()
        page.mouse.move(x0 + 20, y0 + 10, steps=4)
        page.mouse.move(x0 + 40, y0 + 20, steps=4)
        page.mouse.up()
        after = table()
        # It is where the pointer let go: the plot's own cursor readout there (world metres, shown to the cm or
        # dm at this scale), and 40 px east, 20 px south of where it was at the plot's scale (px per m).
        cur = page.inner_text("#plot-cursor")          # "x 12.34 m E, y -5.67 m N"
        cx, cy = float(cur.split()[1]), float(cur.split(",")[1].split()[1])
        k = float(page.get_attribute("#map", "data-px-per-m"))
        tol = max(1.5 / k, 0.011)
        assert after[0][0] == pytest.approx(cx, abs=tol) and after[0][1] == pytest.approx(cy, abs=tol), (after, cur)
        assert after[0][0] - before[0][0] == pytest.approx(40 / k, abs=2 / k + 0.011)
        assert after[0][1] - before[0][1] == pytest.approx(-20 / k, abs=2 / k + 0.011)
        assert after[1] == before[1] and rows.count() == 2            # the other waypoint stays; nothing added
        # Save: the body of POST /api/route.
        with page.expect_download() as dl:
            page.click("#route-save")
        saved = tmp_path / "route.json"
        dl.value.save_as(saved)
        body = json.loads(saved.read_text())
        assert body["name"] == "dashboard" and len(body["waypoints"]) == 2
        assert [[w["x"], w["y"]] for w in body["waypoints"]] == [r[:2] for r in after]
        # A bad file: refused naming the field, the draft kept.
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps({"waypoints": [{"x": 1.0}]}))
        page.set_input_files("#route-file", str(bad))
        page.wait_for_function("document.querySelector('#route-msg').textContent.includes('waypoints[0].y')",
                               timeout=5000)
        assert table() == after
        # Cleared, then loaded back from the saved file: the same waypoints and headings.
        page.click("#route-clear")
        assert rows.count() == 0
        page.set_input_files("#route-file", str(saved))
        wait_until(lambda: rows.count() == 2, timeout=10)
        np.testing.assert_allclose(table(), after, atol=0.06)    # headings through psi_deg and back
        # The same file is what the API (and `ctl route load`) takes.
        r = c.post("/api/route", json=body)
        assert r.status_code == 200 and len(r.json()["legs"]) == 2, r.text
