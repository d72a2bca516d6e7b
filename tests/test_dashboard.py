"""The operator dashboard (web/) in a real headless Chromium against a real console."""

import math
import time

import pytest

from console.server import ApiThread, build
from engine import load_scenario
from serverutil import TOKEN, running_console, wait_until


@pytest.fixture()
def browser(chromium):
    """A fresh context of the session browser (conftest.py: Debian's chromium), closed after the test."""
    ctx = chromium.new_context()
    yield ctx
    ctx.close()


def _open(browser, base, width=1280, height=800):
    page = browser.new_page()
    page.set_viewport_size({"width": width, "height": height})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base + "/")
    page.wait_for_selector("#conn.ok", timeout=10000)
    return page, errors


def _sign_in(page):
    page.fill("#token", TOKEN)
    page.click("#signin button[type=submit]")
    page.wait_for_selector("#signin-state.yes", timeout=5000)


def test_goal_form_reaches_goal_and_bad_goal_shows_reason(tmp_path, browser, artifacts):
    with running_console(tmp_path, rate_hz=50) as (svc, c, base):
        page, errors = _open(browser, base)
        _sign_in(page)
        page.fill("#goal-x", "2")
        page.fill("#goal-y", "1")
        page.fill("#goal-psi", "15")
        page.click("#go")
        page.wait_for_selector("#goal-msg.ok", timeout=5000)
        assert "planned" in page.inner_text("#goal-msg")
        plan = c.get("/api/state").json()["plan"]
        wait_until(lambda: c.get("/api/state").json()["t"] > plan["duration_s"] + 3, timeout=plan["duration_s"] + 20)
        s = c.get("/api/state").json()
        assert math.hypot(s["pose"][0] - 2, s["pose"][1] - 1) < 0.02 and abs(math.degrees(s["pose"][2]) - 15) < 1
        page.screenshot(path=str(artifacts / "dashboard-1280x800.png"), full_page=True)
        # A goal outside the workspace: the page shows the API's reason.
        page.fill("#goal-x", "100000")
        page.click("#go")
        page.wait_for_selector("#goal-msg.error", timeout=5000)
        assert "outside the workspace" in page.inner_text("#goal-msg")
        assert c.get("/api/state").json()["goal"][:2] == [2.0, 1.0]
        assert not errors, errors


def test_estop_button_and_key_zero_thrust(tmp_path, browser):
    with running_console(tmp_path, rate_hz=50) as (svc, c, base):
        page, errors = _open(browser, base)
        _sign_in(page)
        c.post("/api/goal", json={"x": 30.0, "y": 0.0})
        wait_until(lambda: sum(t["thrust"] for t in c.get("/api/state").json()["tugs"]) > 0.5)
        page.click("#estop")
        wait_until(lambda: c.get("/api/state").json()["estop"], timeout=2)
        s = c.get("/api/state").json()
        assert all(t["thrust"] == 0.0 for t in s["tugs"])
        page.wait_for_selector("#mode.bad", timeout=3000)
        c.post("/api/estop/reset")
        c.post("/api/goal", json={"x": 30.0, "y": 0.0})
        wait_until(lambda: sum(t["thrust"] for t in c.get("/api/state").json()["tugs"]) > 0.5)
        page.keyboard.press("Escape")
        wait_until(lambda: c.get("/api/state").json()["estop"], timeout=2)
        assert all(t["thrust"] == 0.0 for t in c.get("/api/state").json()["tugs"])
        assert not errors, errors


def test_tug_disabled_through_api_shows_within_1s(tmp_path, browser, artifacts):
    with running_console(tmp_path, rate_hz=50) as (svc, c, base):
        page, errors = _open(browser, base)
        page.wait_for_selector("#fleet tbody tr[data-tug='3']")
        assert c.put("/api/tugs/3", json={"enabled": False, "force": True}).status_code == 200
        t0 = time.monotonic()
        page.wait_for_selector("#fleet tbody tr.off[data-tug='3']", timeout=1000)
        assert time.monotonic() - t0 < 1.0
        row = page.inner_text("#fleet tbody tr[data-tug='3']")
        assert "no" in row
        # The capability column names what a loss costs (every loss of the paper's layout breaks closure).
        page.wait_for_function("document.querySelector(\"#fleet tbody tr[data-tug='0']\").innerText.includes('%')")
        assert "closure LOST" in page.inner_text("#fleet tbody tr[data-tug='0']")
        page.set_viewport_size({"width": 768, "height": 1024})
        page.screenshot(path=str(artifacts / "dashboard-tablet-768.png"), full_page=True)
        # At tablet width nothing spills sideways.
        assert page.evaluate("document.documentElement.scrollWidth") <= 768
        assert not errors, errors


def test_reconnects_after_server_restart(tmp_path, browser):
    sc = load_scenario("paper-sim")
    svc = build(sc, rate_hz=50, host="127.0.0.1", viewer_port=0, recordings_dir=tmp_path / "rec", record=False,
                viewer=False, token=TOKEN)
    api = ApiThread(svc.app)
    try:
        page, errors = _open(browser, api.base)
        api.stop(10)
        page.wait_for_selector("#conn.bad", timeout=5000)
        assert "disconnected" in page.inner_text("#conn")
        api = ApiThread(svc.app, port=api.port)  # the server is back on the same port
        page.wait_for_selector("#conn.ok", timeout=10000)
        assert not errors, errors
    finally:
        api.stop(10)
        svc.loop.stop()


def test_no_external_assets(tmp_path):
    from console.server import WEB_DIR
    for f in WEB_DIR.rglob("*"):
        if f.suffix in (".html", ".js", ".css"):
            text = f.read_text()
            assert "http://" not in text.replace("http://${", "") or f.name == "app.js"
            assert "https://" not in text and "//cdn" not in text, f


def test_recordings_list_on_page(tmp_path, browser):
    with running_console(tmp_path, rate_hz=50) as (svc, c, base):
        page, errors = _open(browser, base)
        page.wait_for_selector("#recordings tbody tr")
        assert svc.recorder.path.name in page.inner_text("#recordings")
        assert "recording" in page.inner_text("#recordings")
        assert not errors, errors


def test_stream_benchmark_smoke():
    """The /api/stream benchmark runs end to end (its figures are reported, not asserted: not a timed test)."""
    from console.bench_stream import run_stream_bench
    r = run_stream_bench(dashboards=3, duration_s=2.0, rate_hz=50.0)
    assert r["dashboards"] == 3 and r["ticks"] > 0 and r["msgs_per_s_min"] > 0
    assert {"late_pct", "tick_ms_p99", "msgs_per_s_median"} <= set(r)
