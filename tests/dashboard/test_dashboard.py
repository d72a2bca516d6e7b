"""The operator dashboard (web/) in a real headless Chromium against a real console."""

import math
import time

import pytest
from serverutil import TOKEN, running_console, wait_until
from stationutil import station_client

from console.loop.clock import WallClock
from console.server import ApiThread, build
from engine import load_scenario


@pytest.fixture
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
    page.console_seen = logs = []
    page.on("console", lambda m: logs.append(m.text))
    # Every request the page makes: the token may travel once, in the sign-in's POST /api/session, never again.
    page.requests_seen = seen = []
    page.on("request", lambda r: seen.append((r.method, r.url, r.headers.get("authorization"))))
    page.goto(base + "/")
    page.wait_for_selector("#conn.ok", timeout=10000)
    return page, errors


def _sign_in(page, token=TOKEN):
    """Sign in through the form: the token becomes an HttpOnly session cookie and is kept nowhere."""
    page.fill("#token", token)
    page.click("#signin button[type=submit]")
    page.wait_for_selector("#signin-state.yes", timeout=20000)
    station = page.inner_text("#signin-state").rsplit(" ", 1)[-1]
    assert station.startswith("dashboard-"), station
    assert page.input_value("#token") == ""                               # the field does not keep it
    assert page.evaluate("JSON.stringify(Object.assign({}, localStorage))").find(token) < 0
    assert token not in page.evaluate("document.cookie")                    # HttpOnly: scripts cannot read it
    cookies = {c["name"]: c for c in page.context.cookies()}
    assert cookies["tugswarm_session"]["httpOnly"] and cookies["tugswarm_session"]["sameSite"] == "Strict"
    return station


def _no_token_sent_but_sign_in(page):
    """The bearer header went with POST /api/session only; every other request relied on the cookie."""
    with_token = [(m, u) for m, u, a in page.requests_seen if a]
    assert all(m == "POST" and u.endswith("/api/session") for m, u in with_token), with_token
    assert not any("token=" in u for _, u, _ in page.requests_seen)


@pytest.mark.browser
def test_goal_form_reaches_goal_and_bad_goal_shows_reason(tmp_path, browser, artifacts):
    # 10x real time: the goal is reached in sim time (t > plan + 3 s) however loaded the machine
    with running_console(tmp_path, rate_hz=50, clock=WallClock(speed=10)) as (_svc, c, base):
        page, errors = _open(browser, base)
        _sign_in(page)
        page.fill("#goal-x", "2")
        page.fill("#goal-y", "1")
        page.fill("#goal-hdg", "75")  # compass 075 = psi 15 deg (math)
        page.click("#go")
        page.wait_for_selector("#goal-msg.ok", timeout=5000)
        assert "planned" in page.inner_text("#goal-msg")
        st = c.get("/api/state").json()
        plan = st["plan"]
        # The goal's own sim time (its event): at 10x, a page slow to send the click costs tens of sim seconds.
        t_goal = max(e["t"] for e in st["events"] if e["kind"] == "goal")
        wait_until(lambda: c.get("/api/state").json()["t"] > t_goal + plan["duration_s"] + 3,
                   timeout=plan["duration_s"] + 20)
        s = c.get("/api/state").json()
        assert math.hypot(s["pose"][0] - 2, s["pose"][1] - 1) < 0.02 and abs(math.degrees(s["pose"][2]) - 15) < 1
        page.screenshot(path=str(artifacts / "dashboard-1280x800.png"), full_page=True)
        # A goal outside the workspace: the page shows the API's reason.
        page.fill("#goal-x", "100000")
        page.click("#go")
        page.wait_for_selector("#goal-msg.error", timeout=5000)
        assert "outside the workspace" in page.inner_text("#goal-msg")
        assert c.get("/api/state").json()["goal"][:2] == [2.0, 1.0]
        _no_token_sent_but_sign_in(page)
        assert not errors, errors


@pytest.mark.browser
def test_estop_button_and_key_zero_thrust(tmp_path, browser):
    with running_console(tmp_path, rate_hz=50) as (_svc, c, base):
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
        # The confirmation is an alarm state, never green; the latch shows until a deliberate reset.
        page.wait_for_selector("#goal-msg.alarm", timeout=3000)
        assert "E-STOP" in page.inner_text("#goal-msg")
        assert not page.eval_on_selector("#goal-msg", "e => e.classList.contains('ok')")
        page.wait_for_selector("#estop-banner:not([hidden])", timeout=3000)
        color = page.eval_on_selector("#goal-msg", "e => getComputedStyle(e).backgroundColor")
        r, g, b = (int(v) for v in color[color.index("(") + 1:color.index(")")].split(",")[:3])
        assert r > g and r > b, color  # red/amber, not green
        _no_token_sent_but_sign_in(page)
        assert not errors, errors


@pytest.mark.browser
def test_tug_disabled_through_api_shows_within_1s(tmp_path, browser, artifacts):
    with running_console(tmp_path, rate_hz=50) as (_svc, c, base):
        page, errors = _open(browser, base)
        page.wait_for_selector("#fleet tbody tr[data-tug='3']")
        assert c.put("/api/tugs/3", json={"enabled": False, "force": True}).status_code == 200
        t0 = time.monotonic()
        page.wait_for_selector("#fleet tbody tr.off[data-tug='3']", timeout=1000)
        assert time.monotonic() - t0 < 1.0
        row = page.inner_text("#fleet tbody tr[data-tug='3']")
        assert "no" in row
        # One identity: the table shows the tug's id (1-based in the scenario's order) with its name beside it.
        assert page.inner_text("#fleet tbody tr[data-tug='3'] td").split() == ["3", "tug-3"]
        assert page.eval_on_selector_all("#fleet tbody tr", "rs => rs.map(r => r.dataset.tug)") == \
            ["1", "2", "3", "4", "5", "6"]
        # The capability column names what a loss costs (every loss of the paper's layout breaks closure).
        page.wait_for_function("document.querySelector(\"#fleet tbody tr[data-tug='1']\").innerText.includes('%')")
        assert "closure LOST" in page.inner_text("#fleet tbody tr[data-tug='1']")
        page.set_viewport_size({"width": 768, "height": 1024})
        page.screenshot(path=str(artifacts / "dashboard-tablet-768.png"), full_page=True)
        # At tablet width nothing spills sideways.
        assert page.evaluate("document.documentElement.scrollWidth") <= 768
        assert not errors, errors


@pytest.mark.browser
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
        # The last numbers are still there but look stale.
        page.wait_for_selector("body.offline.stale #stale-tag:not([hidden])", timeout=5000)
        assert page.eval_on_selector("#status dd", "e => getComputedStyle(e).textDecorationLine") == "line-through"
        api = ApiThread(svc.app, port=api.port)  # the server is back on the same port
        page.wait_for_selector("#conn.ok", timeout=10000)
        page.wait_for_selector("body:not(.stale) #stale-tag[hidden]", state="attached", timeout=5000)
        assert not errors, errors
    finally:
        api.stop(10)
        svc.loop.stop()


@pytest.mark.browser
def test_sign_in_goal_sign_out_then_goal_refused(tmp_path, browser):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        page, errors = _open(browser, base)
        # Before signing in: refused with the API's reason (and the page says to sign in).
        page.fill("#goal-x", "1")
        page.fill("#goal-y", "0")
        page.click("#go")
        page.wait_for_selector("#goal-msg.error", timeout=5000)
        assert "refused" in page.inner_text("#goal-msg")
        page.fill("#token", "not-the-token")
        page.click("#signin button[type=submit]")
        page.wait_for_function("document.querySelector('#signin-state').innerText.includes('wrong token')",
                               timeout=5000)
        assert not [x for x in page.context.cookies() if x["name"] == "tugswarm_session"]
        # A successful sign-in clears the stale "refused" and "wrong token".
        station = _sign_in(page)
        assert page.inner_text("#goal-msg") == "" and "wrong token" not in page.inner_text("#signin-state")
        assert c.get("/api/session", headers={"Authorization": f"Bearer {TOKEN}"}).json()["station"] == "api"
        page.click("#go")
        page.wait_for_selector("#goal-msg.ok", timeout=5000)
        wait_until(lambda: (c.get("/api/state").json()["goal"] or [None])[0] == 1.0, timeout=5)
        # The dashboard is now the station in command; the header says so.
        page.wait_for_function(f"document.querySelector('#command').innerText.includes('{station} (you)')",
                               timeout=5000)
        assert page.is_hidden("#take-command")
        # Sign out: the cookie is gone and a further goal is refused, by the API, not just the page.
        page.click("#signout")
        page.wait_for_selector("#signin-state:not(.yes)", timeout=5000)
        assert "signed out" in page.inner_text("#signin-state")
        assert not [x for x in page.context.cookies() if x["name"] == "tugswarm_session"]
        page.fill("#goal-x", "3")
        page.click("#go")
        page.wait_for_selector("#goal-msg.error", timeout=5000)
        assert "refused" in page.inner_text("#goal-msg")
        time.sleep(0.3)
        assert c.get("/api/state").json()["goal"][0] == 1.0
        # The page's own fetch (same origin, no cookie now) is 401.
        st = page.evaluate("fetch('/api/session').then(r => r.status)")
        assert st == 401
        # The stream still shows the state to a watcher on loopback.
        page.wait_for_selector("#conn.ok", timeout=5000)
        _no_token_sent_but_sign_in(page)
        assert not errors, errors


def _estop_sources(c):
    """Who latched the e-stop, oldest first (the loop's events: "E-STOP from <source>: ...")."""
    return [e["message"].split(" ")[2].rstrip(":") for e in c.get("/api/state").json()["events"]
            if e["kind"] == "estop" and e["message"].startswith("E-STOP from ")]


def _click_into_viewer(page):
    page.locator("#viewer").scroll_into_view_if_needed()   # below the position plot: scrolled to first
    box = page.locator("#viewer").bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] * 0.6)
    wait_until(lambda: page.evaluate("document.activeElement && document.activeElement.id") == "viewer", timeout=5)


@pytest.mark.browser
def test_escape_inside_embedded_viewer_latches_estop(tmp_path, browser):
    with running_console(tmp_path, rate_hz=50, record=False, viewer=True) as (svc, c, base):
        page, errors = _open(browser, base)
        station = _sign_in(page)
        v = c.get("/api/viewer").json()
        assert v["url"].endswith("/viewer/") and v["url"].startswith(base.replace("127.0.0.1", "")[:0] + "http://")
        assert page.get_attribute("#viewer", "src") == v["url"]
        # viser's client is up inside the iframe (after the sign-in's reload: it is this dashboard's station).
        f = page.wait_for_selector("#viewer").content_frame()
        wait_until(lambda: page.wait_for_selector("#viewer").content_frame().evaluate(
            "() => window.__viserMutable != null && !document.body.innerText.includes('Connecting...')"),
            timeout=30)
        try:
            wait_until(lambda: station in [x.station for x in svc.scene.views()], timeout=20)
        except AssertionError:
            raise AssertionError(f"the embedded viewer is not {station}'s: {[x.station for x in svc.scene.views()]}, "
                                 f"iframe at {page.wait_for_selector('#viewer').content_frame().url}; page console: "
                                 f"{[m for m in page.console_seen if 'GL Driver' not in m]}; scene notices: "
                                 f"{list(getattr(svc.scene, 'notices', []))}") from None
        c.post("/api/goal", json={"x": 30.0, "y": 0.0})
        wait_until(lambda: sum(t["thrust"] for t in c.get("/api/state").json()["tugs"]) > 0.5)
        # Focus inside the 3D view: a click in the middle of its scene.
        f = page.wait_for_selector("#viewer").content_frame()
        _click_into_viewer(page)
        assert page.evaluate("document.activeElement && document.activeElement.id") == "viewer"
        assert f.evaluate("document.hasFocus()")
        page.keyboard.press("Escape")
        wait_until(lambda: c.get("/api/state").json()["estop"], timeout=3)
        assert all(t["thrust"] == 0.0 for t in c.get("/api/state").json()["tugs"])
        # The banner: a deadline for the page to draw (software WebGL beside it can hold the page's frames for
        # seconds on a loaded machine), not the e-stop's latency (just asserted through REST).
        page.wait_for_selector("#estop-banner:not([hidden])", timeout=15_000)
        # It was the dashboard's listener in the iframe (the REST e-stop of this station), not only the viewer's
        # own Escape hotkey (source "viewer"), which skips text inputs:
        assert _estop_sources(c)[-1] == station, _estop_sources(c)
        assert c.post("/api/estop/reset").status_code == 200
        # Focus in a text field of the viewer's GUI (where viser's hotkeys do not fire): the first Escape cancels
        # the edit (issue 22 item 4: the field loses focus, nothing latches), the next one stops.
        n = len(_estop_sources(c))
        # Embedded, the viewer's panel starts minimized to a bar: one click on it opens the panel.
        bar = f.locator('[data-dock-bar="true"]')
        wait_until(lambda: bar.count() > 0, timeout=10)
        bar.first.click()
        field = f.locator("input[type=text]:visible").first

        def focused():
            field.click()
            return f.evaluate("document.activeElement.tagName") == "INPUT"
        wait_until(focused, timeout=10, interval=0.2)  # the GUI re-renders as the state changes: retry
        page.keyboard.press("Escape")
        wait_until(lambda: f.evaluate("document.activeElement.tagName") != "INPUT", timeout=3)
        assert not c.get("/api/state").json()["estop"] and len(_estop_sources(c)) == n
        page.keyboard.press("Escape")
        wait_until(lambda: c.get("/api/state").json()["estop"], timeout=3)
        assert _estop_sources(c)[n:] == [station], _estop_sources(c)
        # After the viewer reloads (sign-out and in again) the key still reaches the e-stop.
        assert c.post("/api/estop/reset").status_code == 200
        page.click("#signout")
        _sign_in(page)
        wait_until(lambda: page.wait_for_selector("#viewer").content_frame().evaluate(
            "() => window.__viserMutable != null && window.__tugswarmEstop === true"), timeout=30)
        _click_into_viewer(page)
        page.keyboard.press("Escape")
        wait_until(lambda: c.get("/api/state").json()["estop"], timeout=3)
        _no_token_sent_but_sign_in(page)
        assert not errors, errors


@pytest.mark.browser
def test_other_station_takes_command_alarm_and_take_back(tmp_path, browser):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        page, errors = _open(browser, base)
        station = _sign_in(page)
        page.fill("#goal-x", "1")
        page.fill("#goal-y", "0")
        page.click("#go")
        page.wait_for_selector("#goal-msg.ok", timeout=5000)
        wait_until(lambda: c.get("/api/command").json()["station"] == station, timeout=5)
        page.wait_for_function(f"document.querySelector('#command').innerText.includes('{station} (you)')",
                               timeout=5000)
        assert page.is_hidden("#command-alarm")
        with station_client(base, "other") as other:
            r = other.post("/api/command/take")
            assert r.status_code == 200 and r.json()["station"] == "other", r.text
            # The dashboard raises the alarm and shows who is in command, with a Take command button.
            page.wait_for_selector("#command-alarm:not([hidden])", timeout=5000)
            assert "COMMAND TAKEN BY other" in page.inner_text("#command-alarm")
            assert "in command: other" in page.inner_text("#command")
            assert "(you)" not in page.inner_text("#command")
            page.wait_for_selector("#take-command:not([hidden])", timeout=3000)
            # A goal from the dashboard now: 409 with the API's reason.
            page.fill("#goal-x", "2")
            page.click("#go")
            page.wait_for_selector("#goal-msg.error", timeout=5000)
            assert "station other is in command" in page.inner_text("#goal-msg")
            assert c.get("/api/state").json()["goal"][0] == 1.0
            # The e-stop still works from the station not in command.
            page.click("#estop")
            wait_until(lambda: c.get("/api/state").json()["estop"], timeout=3)
            assert other.post("/api/estop/reset").status_code == 200
            # Take command back.
            page.click("#take-command")
            wait_until(lambda: c.get("/api/command").json()["station"] == station, timeout=5)
            page.wait_for_function(f"document.querySelector('#command').innerText.includes('{station} (you)')",
                                   timeout=5000)
            page.wait_for_selector("#command-alarm", state="hidden", timeout=5000)
            assert page.is_hidden("#take-command")
            page.fill("#goal-x", "2")
            page.click("#go")
            page.wait_for_selector("#goal-msg.ok", timeout=5000)
            wait_until(lambda: c.get("/api/state").json()["goal"][0] == 2.0, timeout=5)
            r = other.post("/api/goal", json={"x": 5.0, "y": 0.0})
            assert r.status_code == 409 and station in r.json()["error"], r.text
            # Taken again, then acknowledged: the alarm goes, the Take command button stays.
            assert other.post("/api/command/take").status_code == 200
            page.wait_for_selector("#command-alarm:not([hidden])", timeout=5000)
            page.click("#command-alarm-ack")
            page.wait_for_selector("#command-alarm", state="hidden", timeout=3000)
            time.sleep(0.5)
            assert page.is_hidden("#command-alarm") and page.is_visible("#take-command")
        _no_token_sent_but_sign_in(page)
        assert not errors, errors


@pytest.mark.browser
def test_stalled_loop_shows_red_banner(tmp_path, browser, artifacts):
    with running_console(tmp_path, rate_hz=50, record=False) as (svc, c, base):
        page, errors = _open(browser, base)
        page.wait_for_selector("#status dd")
        assert page.is_hidden("#stall-banner")
        svc.loop.stop()  # the loop thread ends; the watchdog (outside it) notices
        wait_until(lambda: c.get("/api/state").status_code == 503, timeout=5)
        body = c.get("/api/state").json()
        assert body["stalled"] and "watchdog" in body["state"]
        page.wait_for_selector("#stall-banner:not([hidden])", timeout=5000)
        text = page.inner_text("#stall-banner")
        assert text.startswith("CONTROL LOOP STALLED: ") and " s)" in text, text
        color = page.eval_on_selector("#stall-banner", "e => getComputedStyle(e).backgroundColor")
        r, g, b = (int(v) for v in color[color.index("(") + 1:color.index(")")].split(",")[:3])
        assert r > 150 and g < 100 and b < 100, color  # red
        # The stream keeps coming (1 Hz) with the age growing; the numbers are marked stale.
        page.wait_for_selector("#conn.warn", timeout=3000)
        assert "loop stalled" in page.inner_text("#conn") and not page.query_selector("body.offline")
        page.wait_for_selector("body.stale #stale-tag:not([hidden])", timeout=3000)
        assert "loop stalled" in page.inner_text("#stale-tag")
        age0 = float(text.rsplit("(", 1)[1].split(" ")[0])
        page.wait_for_function(f"parseFloat(document.querySelector('#stall-banner').innerText.split('(').pop()) "
                               f">= {age0 + 1.5}", timeout=8000)
        # Still connected: stale because stalled, not because offline.
        assert page.is_visible("#conn.warn") and not page.query_selector("body.offline")
        page.screenshot(path=str(artifacts / "dashboard-stalled.png"))
        assert not errors, errors


@pytest.mark.browser
def test_latched_alarms_shown(tmp_path, browser):
    """Every alarm of the snapshot is on the page, the loop's latched ones too (a recording that failed)."""
    with running_console(tmp_path, rate_hz=50, record=True) as (svc, c, base):
        page, errors = _open(browser, base)
        rec = svc.loop.recorder
        assert rec is not None

        def full(*a, **kw):
            raise OSError(28, "No space left on device")
        rec.control = full  # the next write of the tick fails as on a full disk
        page.wait_for_function("document.querySelector('#alarms').innerText"
                               ".includes('recording stopped: No space left on device')", timeout=10000)
        c.post("/api/estop")
        page.wait_for_function("document.querySelector('#alarms').innerText.includes('E-STOP latched')",
                               timeout=5000)
        # The header's one line (issue 22): counts by severity and the newest alarm; the full list is the panel.
        head = page.inner_text("#alarms")
        assert head.startswith("1 ALARM · 1 WARNING") and "newest: e-stop: E-STOP latched" in head, head
        # The page shows what the snapshot says (all of it, however many alarms there are): in the alarm panel.
        wait_until(lambda: all(a in page.inner_text("#alarm-list") for a in c.get("/api/state").json()["alarms"]),
                   timeout=5)
        assert not errors, errors


@pytest.mark.process
def test_no_external_assets(tmp_path):
    from console.server import WEB_DIR
    for f in WEB_DIR.rglob("*"):
        if f.suffix in (".html", ".js", ".css"):
            text = f.read_text()
            assert "http://" not in text.replace("http://${", "") or f.name == "app.js"
            assert "https://" not in text and "//cdn" not in text, f


@pytest.mark.browser
def test_recordings_list_on_page(tmp_path, browser):
    with running_console(tmp_path, rate_hz=50) as (svc, _c, base):
        page, errors = _open(browser, base)
        page.wait_for_selector("#recordings tbody tr")
        assert svc.recorder.path.name in page.inner_text("#recordings")
        assert "recording" in page.inner_text("#recordings")
        assert not errors, errors


@pytest.mark.process
def test_stream_benchmark_smoke():
    """The /api/stream benchmark runs end to end (its figures are reported, not asserted: not a timed test)."""
    from benchmarks.stream import run_stream_bench
    r = run_stream_bench(dashboards=3, duration_s=2.0, rate_hz=50.0)
    assert r["dashboards"] == 3 and r["ticks"] > 0 and r["msgs_per_s_min"] > 0
    assert {"late_pct", "tick_ms_p99", "msgs_per_s_median"} <= set(r)
