"""The operator HMI (issue 13 items 2 and 5) in a real headless Chromium against a real console: the position plot
to scale (measured in the canvas's own pixels against the scenario's hull), compass headings, the operations card
(gains, tugs, sim reset), the keyboard map, offline greying, nothing cut or scrolling sideways at 800 x 600.
Screenshots of the main screens go to tests/artifacts/ (git-ignored)."""

import math
import time

import numpy as np
import pytest
from serverutil import TOKEN, running_console, wait_until
from test_dashboard import _open, _sign_in

from console.loop.clock import WallClock
from console.server import ApiThread, build
from engine import load_scenario

pytestmark = pytest.mark.browser


@pytest.fixture
def browser(chromium):
    ctx = chromium.new_context()
    yield ctx
    ctx.close()


# Colours the plot reserves (web/plot.js COLORS): the hull fill, the scale bar (pure white), the background.
HULL, BG = (227, 179, 65), (11, 17, 24)

# In the page: the bounding box (device pixels) of the pixels that are the hull's fill blended at least half with
# the background (anti-aliased edges count when half covered; anything of another colour does not), and of the
# scale bar's pure white pixels.
MEASURE = """(arg) => {
  const c = document.getElementById('map'), g = c.getContext('2d');
  const d = g.getImageData(0, 0, c.width, c.height).data;
  const [h, b] = arg, hb = [h[0] - b[0], h[1] - b[1], h[2] - b[2]], n2 = hb[0] ** 2 + hb[1] ** 2 + hb[2] ** 2;
  const box = () => ({x0: Infinity, x1: -Infinity, y0: Infinity, y1: -Infinity, n: 0});
  const hull = box(), white = box();
  let area = 0;
  const add = (bx, x, y) => { bx.x0 = Math.min(bx.x0, x); bx.x1 = Math.max(bx.x1, x); bx.y0 = Math.min(bx.y0, y); bx.y1 = Math.max(bx.y1, y); bx.n++; };
  for (let y = 0; y < c.height; y++) for (let x = 0; x < c.width; x++) {
    const i = 4 * (y * c.width + x), p = [d[i] - b[0], d[i + 1] - b[1], d[i + 2] - b[2]];
    if (d[i] >= 250 && d[i + 1] >= 250 && d[i + 2] >= 250) add(white, x, y);
    const a = (p[0] * hb[0] + p[1] * hb[1] + p[2] * hb[2]) / n2;
    const res = Math.hypot(p[0] - a * hb[0], p[1] - a * hb[1], p[2] - a * hb[2]);
    if (a >= 0.5 && res < 12) add(hull, x, y);
    if (a > 0.02 && res < 12) area += Math.min(1, a);   // coverage: anti-aliasing blends by the covered share
  }
  const r = c.getBoundingClientRect();
  return {hull, white, area, dpr: c.width / r.width, label: document.getElementById('plot-scale').innerText,
          metres: Number(document.getElementById('plot-scale').dataset.metres)};
}"""


def _measure(page):
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    return page.evaluate(MEASURE, [list(HULL), list(BG)])


def _hull_extent_m():
    v = load_scenario("paper-sim").hull.vertices
    x, y = v[:, 0], v[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))   # shoelace, m^2
    return float(x.max() - x.min()), float(y.max() - y.min()), area


def _check_scale(m, length_m, beam_m, area_m2):
    """The hull's drawn size, in scale-bar units, is the scenario's hull (psi = 0: length along x): its area (the
    anti-aliased coverage summed, exact up to the edge pixels) and its length and beam (the hexagon's pointed ends
    lose up to ~2 px each to anti-aliasing)."""
    w = m["white"]
    assert w["n"] > 0, "no scale bar drawn"
    bar_px = w["x1"] - w["x0"] + 1
    px_per_m = bar_px / m["metres"]
    h = m["hull"]
    assert h["n"] > 100, f"the hull is not drawn to a measurable size: {h}"
    got_len = (h["x1"] - h["x0"] + 1) / px_per_m
    got_beam = (h["y1"] - h["y0"] + 1) / px_per_m
    k_area = math.sqrt(m["area"] / area_m2)
    assert abs(k_area / px_per_m - 1) < 0.02, (k_area, px_per_m, m)
    # The bar's ends (a pixel) and the hull's (2.5 px at a pointed end): the tolerance in metres.
    tol = (1 + 5) / px_per_m
    assert abs(got_len - length_m) <= tol, (got_len, length_m, tol, m)
    assert abs(got_beam - beam_m) <= tol, (got_beam, beam_m, tol, m)
    # The label says the bar's length.
    want = f"{m['metres']:g} m" if m["metres"] >= 1 else f"{m['metres'] * 100:g} cm"
    assert m["label"] == want, (m["label"], want)
    return px_per_m, got_len


def test_position_plot_to_scale_against_the_scale_bar(tmp_path, browser, artifacts):
    length, beam, area = _hull_extent_m()
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        page, errors = _open(browser, base, 1440, 900)
        page.wait_for_function("document.getElementById('plot-scale').dataset.metres")
        # Fit view at rest: the route is the barge itself; the hull is drawn to the bar's scale.
        assert page.get_attribute("#map", "data-mode") == "fit"
        k_fit, _ = _check_scale(_measure(page), length, beam, area)
        # Follow, zoomed in three times: another scale, still the same hull in metres.
        page.click("#plot-follow")
        assert page.get_attribute("#plot-follow", "aria-pressed") == "true"
        for _ in range(3):
            page.click("#plot-in")
        k_zoom, _got = _check_scale(_measure(page), length, beam, area)
        assert abs(k_zoom / k_fit - 1) > 0.2, (k_zoom, k_fit)   # another scale, the same hull in metres
        page.locator(".plot").screenshot(path=str(artifacts / "plot-follow-1440x900.png"))
        # A far goal: fit frames the route; the zoom then holds still while the barge moves (hysteresis).
        page.click("#plot-fit")
        r = c.post("/api/goal", json={"x": 150.0, "y": 80.0, "psi_deg": 0.0})
        assert r.status_code == 200, r.text
        page.wait_for_function("document.getElementById('map').dataset.pxPerM < 8", timeout=5000)
        k0 = page.get_attribute("#map", "data-px-per-m")
        samples = set()
        for _ in range(8):
            time.sleep(0.4)
            samples.add(page.get_attribute("#map", "data-px-per-m"))
        assert samples == {k0}, samples
        # The planned path is the served one (GET /api/plan), the whole route in view; the hull too small for
        # the view is a symbol, and the legend says so.
        page.wait_for_selector("#plot-symbol-note:not([hidden])", timeout=5000)
        m = _measure(page)
        assert m["hull"]["n"] == 0, "the hull must not be enlarged: below scale it is a symbol, not the hull"
        page.locator(".plot").screenshot(path=str(artifacts / "plot-route-1440x900.png"))
        # The workspace limit comes from the scenario (paper-sim: x, y in [-50, 250]): its red dashed line is drawn.
        red = page.evaluate("""() => { const c = document.getElementById('map');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0;
            for (let i = 0; i < d.length; i += 4) if (Math.abs(d[i] - 218) < 6 && Math.abs(d[i + 1] - 54) < 6
                && Math.abs(d[i + 2] - 51) < 6) n++;
            return n; }""")
        assert red > 100, red
        assert not errors, errors


def test_compass_headings(tmp_path, browser):
    # the turn to the goal at 10x real time (the headings shown after it are tested, not its real time)
    with running_console(tmp_path, rate_hz=50, record=False, clock=WallClock(speed=10)) as (_svc, c, base):
        page, errors = _open(browser, base, 1440, 900)
        # The conversion itself: compass = 90 - psi (deg), wrapped to [0, 360).
        got = page.evaluate("""async () => { const m = await import('/plot.js');
            return [0, 90, 100, 180, -90, 30, -179.99].map(d => m.compassText(d * Math.PI / 180)); }""")
        assert got == ["090.0°", "000.0°", "350.0°", "270.0°", "180.0°", "060.0°", "270.0°"], got
        _sign_in(page)
        # A goal typed as compass 060 is psi 30 deg for the API.
        page.fill("#goal-x", "0")
        page.fill("#goal-y", "0")
        page.fill("#goal-hdg", "60")
        assert page.inner_text("#goal-psi-note") == "ψ 30°"
        page.click("#go")
        page.wait_for_selector("#goal-msg.ok", timeout=5000)
        assert math.isclose(c.get("/api/state").json()["goal"][2], math.radians(30), abs_tol=1e-9)
        wait_until(lambda: abs(math.degrees(c.get("/api/state").json()["pose"][2]) - 30) < 0.02
                   and abs(c.get("/api/state").json()["velocity"][2]) < 1e-3, timeout=40, interval=0.2)
        psi = math.degrees(c.get("/api/state").json()["pose"][2])
        want = (90 - psi) % 360

        def readout_settled():
            # the page's stream may be a frame behind the state just read (at 10x, a frame of the turn is 0.2 deg)
            h = page.inner_text("#plot-hdg")
            return h.startswith("HDG ") and abs(float(h[4:].rstrip("°")) - want) <= 0.11
        try:
            wait_until(readout_settled, timeout=10, interval=0.1)
        except AssertionError:
            raise AssertionError((page.inner_text("#plot-hdg"), want)) from None
        # The math angle on hover (the heading readout's tooltip, and the status line's), once the page has drawn
        # the settled pose (its stream may be a frame behind the state just read).
        page.wait_for_function("(document.getElementById('plot-hdg').title || '').includes('ψ = 30.0°')",
                               timeout=10000)
        title = page.get_attribute("#plot-hdg", "title")
        assert "ψ = 30.0°" in title and "060.0°" in title, title
        # Hovering the barge on the plot (Follow centres it) shows both angles.
        page.click("#plot-follow")
        box = page.locator("#map").bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.wait_for_function("document.getElementById('map').title.includes('ψ = 30.0°')", timeout=3000)
        assert "060.0°" in page.get_attribute("#map", "title")
        assert page.inner_text("#plot-cursor").startswith("x ")
        pose_dd = page.locator("#status dd").nth(1)
        assert "heading 060.0°" in pose_dd.inner_text()
        assert "ψ = 30.0°" in pose_dd.get_attribute("title")
        # The tugs' push directions in the world, compass: tug 1 pushes along body -x, psi + 180 = 210 -> 240.
        row = page.locator("#fleet tbody tr[data-tug='1'] td[data-label='push hdg']")
        assert row.inner_text() == "240.0°"
        assert not errors, errors


def _no_sideways(page):
    """Nothing scrolls sideways and nothing sticks out of its card."""
    r = page.evaluate("""() => {
      const se = document.scrollingElement, out = [];
      for (const card of document.querySelectorAll('.card, header, .keymap-box')) {
        const cr = card.getBoundingClientRect();
        if (!cr.width) continue;
        if (card.scrollWidth > card.clientWidth + 1) out.push(`${card.className}: scrollWidth ${card.scrollWidth} > ${card.clientWidth}`);
        for (const el of card.querySelectorAll('*')) {
          const r = el.getBoundingClientRect();
          if (r.width && r.height && (r.right > cr.right + 1 || r.left < cr.left - 1))
            out.push(`${card.className} > ${el.tagName}#${el.id}.${el.className}: ${r.left.toFixed(0)}..${r.right.toFixed(0)} outside ${cr.left.toFixed(0)}..${cr.right.toFixed(0)}`);
        }
      }
      return {sw: se.scrollWidth, cw: se.clientWidth, out: out.slice(0, 12)};
    }""")
    assert r["sw"] <= r["cw"], r
    assert not r["out"], r["out"]


def test_800x600_nothing_cut_keyboard_map_ops(tmp_path, browser, artifacts):
    with running_console(tmp_path, rate_hz=50, record=True) as (_svc, c, base):
        page, errors = _open(browser, base, 800, 600)
        station = _sign_in(page)
        page.wait_for_selector("#recordings tbody tr")
        page.wait_for_function("document.querySelector(\"#fleet tbody tr[data-tug='1']\").innerText.includes('%')")
        page.wait_for_function("document.getElementById('cap-legend').innerText.includes('intact')")
        # The capability polar's legend: intact and each single loss, the figures of GET /api/capability.
        cap = c.get("/api/capability").json()
        lines = page.locator("#cap-legend > span").all_inner_texts()
        assert lines[0].startswith(f"intact: min {cap['intact']['min_force']:.1f} N"), lines
        assert f"moment +{cap['intact']['moment_pos']:.1f} / −{cap['intact']['moment_neg']:.1f} N m" in lines[0]
        assert [x.split(" lost")[0] for x in lines[1:]] == [f"tug {i}" for i in cap["tug_ids"]], lines
        worst = [x for x in lines if "(worst)" in x]
        assert worst == [x for x in lines if x.startswith(f"tug {cap['worst_tug_id']} lost")], lines
        assert all(("no closure" in x) == (not cap["losses_by_id"][x.split()[1]]["closure"]) for x in lines[1:])
        _no_sideways(page)
        page.screenshot(path=str(artifacts / "dashboard-800x600.png"))
        page.screenshot(path=str(artifacts / "dashboard-800x600-full.png"), full_page=True)
        # Simulated tugs that push have no arming: never "no".
        c.post("/api/goal", json={"x": 3.0, "y": 0.0})
        wait_until(lambda: sum(t["thrust"] for t in c.get("/api/state").json()["tugs"]) > 0.5)
        cells = page.locator("#fleet tbody td[data-label='armed']").all_inner_texts()
        assert cells == ["n/a (sim)"] * 6, cells
        assert "lost" in page.get_attribute("#fleet thead th:nth-child(10)", "title")
        # The keyboard map: ? opens and closes it; typed in a field it does nothing.
        assert page.is_hidden("#keymap")
        page.keyboard.press("?")
        page.wait_for_selector("#keymap:not([hidden])", timeout=2000)
        assert "E-STOP" in page.inner_text("#keymap") and "fit the route" in page.inner_text("#keymap")
        _no_sideways(page)
        page.screenshot(path=str(artifacts / "keymap-800x600.png"))
        page.keyboard.press("?")
        page.wait_for_selector("#keymap", state="hidden", timeout=2000)
        page.click("#goal-x")
        page.keyboard.type("?")
        time.sleep(0.2)
        assert page.is_hidden("#keymap")
        page.click("#keys-open")
        page.wait_for_selector("#keymap:not([hidden])", timeout=2000)
        page.click("#keymap-close")
        page.wait_for_selector("#keymap", state="hidden", timeout=2000)
        # The goal above came from the API's station: the dashboard takes command back to operate.
        page.wait_for_selector("#take-command:not([hidden])", timeout=5000)
        page.click("#take-command")
        wait_until(lambda: c.get("/api/command").json()["station"] == station, timeout=5)
        # A refusal on the page, then a success elsewhere: the stale refusal goes.
        page.fill("#goal-x", "100000")
        page.fill("#goal-y", "0")
        page.click("#go")
        page.wait_for_selector("#goal-msg.error", timeout=5000)
        # Gains from the dashboard change the loop's gains.
        for k, v in (("kp", "7"), ("kr", "3"), ("g0", "0.5"), ("g1", "0.25"), ("g2", "2")):
            page.fill(f"#gain-{k}", v)
        page.click("#gains-apply")
        page.wait_for_function("document.getElementById('ops-msg').innerText", timeout=5000)
        assert page.get_attribute("#ops-msg", "class") == "msg ok", page.inner_text("#ops-msg")
        wait_until(lambda: c.get("/api/state").json()["gains"] == {"kp": 7.0, "kr": 3.0, "gamma": [0.5, 0.25, 2.0]},
                   timeout=5)
        assert page.inner_text("#goal-msg") == ""
        # Add a tug (theta 135, straight at the hull), move it, remove it: each in the loop's layout.
        page.select_option("#tug-pick", "")
        page.fill("#tug-theta", "135")
        page.fill("#tug-alpha", "")
        page.fill("#tug-umax", "40")
        page.click("#tug-add")
        page.wait_for_selector("#ops-msg.ok", timeout=5000)
        tugs = wait_until(lambda: (lambda t: t if len(t) == 7 else None)(c.get("/api/tugs").json()), timeout=5)
        new = tugs[-1]
        assert new["id"] == 7 and math.isclose(new["theta_deg"], 135, abs_tol=1e-6) and new["u_max"] == 40
        page.wait_for_selector("#tug-pick option[value='7']", state="attached", timeout=5000)
        page.select_option("#tug-pick", "7")
        page.fill("#tug-theta", "225")
        page.fill("#tug-alpha", "")
        page.click("#tug-move")
        page.wait_for_function("document.getElementById('ops-msg').innerText.includes('moved')", timeout=5000)
        wait_until(lambda: math.isclose(c.get("/api/tugs/7").json()["theta_deg"] % 360, 225, abs_tol=1e-6), timeout=5)
        page.once("dialog", lambda d: d.accept())
        page.click("#tug-remove")
        wait_until(lambda: len(c.get("/api/tugs").json()) == 6, timeout=5)
        # Sim reset from the dashboard: back to the start, time from zero.
        wait_until(lambda: c.get("/api/state").json()["pose"][0] > 0.05, timeout=20)
        t_before = c.get("/api/state").json()["t"]
        page.once("dialog", lambda d: d.accept())
        page.click("#sim-reset")
        page.wait_for_function("document.getElementById('ops-msg').innerText.includes('reset')", timeout=5000)
        s = c.get("/api/state").json()
        assert s["t"] < t_before and s["pose"][:2] == pytest.approx([0.0, 0.0], abs=1e-3)
        assert any(e["kind"] == "reset" for e in s["events"])
        _no_sideways(page)
        assert not errors, errors


def test_offline_greyed_and_main_screens(tmp_path, browser, artifacts):
    sc = load_scenario("paper-sim")
    svc = build(sc, rate_hz=50, host="127.0.0.1", viewer_port=0, recordings_dir=tmp_path / "rec", record=False,
                viewer=False, token=TOKEN)
    api = ApiThread(svc.app)
    try:
        page, errors = _open(browser, api.base, 1440, 900)
        _sign_in(page)
        page.wait_for_function("document.getElementById('cap-legend').innerText.includes('intact')")
        page.screenshot(path=str(artifacts / "dashboard-1440x900.png"))
        page.screenshot(path=str(artifacts / "dashboard-1440x900-full.png"), full_page=True)
        _no_sideways(page)
        assert page.is_hidden("#offline-banner")
        assert page.eval_on_selector("main", "e => getComputedStyle(e).filter") == "none"
        api.stop(10)
        page.wait_for_selector("body.offline #offline-banner:not([hidden])", timeout=5000)
        assert "DISCONNECTED" in page.inner_text("#offline-banner")
        assert "grayscale(1)" in page.eval_on_selector("main", "e => getComputedStyle(e).filter")
        assert float(page.eval_on_selector(".status.card", "e => getComputedStyle(e).opacity")) < 1
        assert page.eval_on_selector("#status dd", "e => getComputedStyle(e).textDecorationLine") == "line-through"
        page.screenshot(path=str(artifacts / "dashboard-offline-1440x900.png"))
        page.set_viewport_size({"width": 800, "height": 600})
        _no_sideways(page)
        page.screenshot(path=str(artifacts / "dashboard-offline-800x600.png"))
        api = ApiThread(svc.app, port=api.port)
        page.wait_for_selector("#conn.ok", timeout=10000)
        page.wait_for_selector("#offline-banner", state="hidden", timeout=5000)
        assert page.eval_on_selector("main", "e => getComputedStyle(e).filter") == "none"
        assert not errors, errors
    finally:
        api.stop(10)
        svc.loop.stop()


def test_replay_indicator_and_back_to_live(tmp_path, browser, artifacts):
    """The embedded 3D view replays a recording while the status stays live: the header says so, and Back to live
    returns the dashboard's own viewer clients (the loop's state is untouched)."""
    with running_console(tmp_path, rate_hz=50, record=True, viewer=True) as (svc, c, base):
        page, errors = _open(browser, base, 1440, 900)
        station = _sign_in(page)
        wait_until(lambda: station in [v.station for v in svc.scene.views()], timeout=30)
        # The main screen with the 3D view embedded, at both sizes (nothing cut or sideways at 800 x 600 either).
        c.post("/api/goal", json={"x": 6.0, "y": 3.0, "psi_deg": 30.0})
        time.sleep(3)
        page.screenshot(path=str(artifacts / "dashboard-viewer-1440x900.png"))
        page.set_viewport_size({"width": 800, "height": 600})
        _no_sideways(page)
        page.screenshot(path=str(artifacts / "dashboard-viewer-800x600.png"))
        page.screenshot(path=str(artifacts / "dashboard-viewer-800x600-full.png"), full_page=True)
        page.set_viewport_size({"width": 1440, "height": 900})
        # A finished recording: a sim reset closes the first file and starts a new one.
        first = svc.loop.recorder.path.name
        assert c.post("/api/sim/reset").status_code == 200
        wait_until(lambda: any(r["name"] == first and not r["recording_now"]
                               for r in c.get("/api/recordings").json()), timeout=15)
        assert page.is_hidden("#replay-state")
        page.click("#rec-refresh")
        row = page.locator(f"#recordings tbody tr[data-rec='{first}']")
        row.wait_for(timeout=5000)
        row.locator("button[data-act=replay]").click()
        page.wait_for_selector("#replay-state:not([hidden])", timeout=5000)
        assert page.inner_text("#replay-name") == first
        assert [v.replaying for v in svc.scene.views(station)] == [first]
        assert c.get("/api/state").json()["plant"] == "sim"          # the loop is live all along
        page.screenshot(path=str(artifacts / "replay-indicator-1440x900.png"))
        page.click("#replay-live")
        page.wait_for_selector("#replay-state", state="hidden", timeout=5000)
        wait_until(lambda: all(v.replaying is None for v in svc.scene.views(station)), timeout=5)
        # A replay ended elsewhere (the viewer's own Back to live) shows within the indicator's poll (2 s).
        # (the page's own anti-CSRF token with it, as every mutating request of the dashboard sends)
        page.evaluate(f"fetch('/api/replay/{first}', {{method: 'POST', credentials: 'same-origin', headers: "
                      f"{{'X-Tugswarm-CSRF': sessionStorage.getItem('tugswarm-csrf')}}}})")
        page.wait_for_selector("#replay-state:not([hidden])", timeout=5000)
        svc.scene.end_replay(station)
        page.wait_for_selector("#replay-state", state="hidden", timeout=5000)
        assert not errors, errors


def test_trail_comes_back_from_the_history_after_a_reload(tmp_path, browser):
    """A page opened (or reloaded) mid-run draws where the barge went before it opened, from GET /api/history."""
    import json

    with running_console(tmp_path, rate_hz=50, record=False, clock=WallClock(speed=10)) as (_svc, c, base):
        c.post("/api/goal", json={"x": 4.0, "y": 2.0, "psi_deg": 0})   # the tow before the page opens: 10x
        wait_until(lambda: c.get("/api/state").json()["pose"][0] > 1.5, timeout=60, interval=0.2)
        start = c.get("/api/history").json()["pose"][0]

        def trail(page):
            return json.loads(page.get_attribute("#map", "data-trail") or "null")

        page, errors = _open(browser, base, 1440, 900)
        for attempt in ("opened", "reloaded"):
            tr = wait_until(lambda: (d := trail(page)) and d["n"] >= 10 and d, timeout=15, what=f"trail, {attempt}")
            assert math.hypot(tr["first"][0] - start[0], tr["first"][1] - start[1]) < 0.05, (attempt, tr, start)
            page.reload()
            page.wait_for_selector("#conn.ok", timeout=10000)
        assert not errors, errors
