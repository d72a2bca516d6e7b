"""Issue 22 item 1: the fleet table's buttons can be used while the table updates 10 times a second.

The stream (/api/stream?hz=10) re-renders the fleet table on every state; its rows are keyed by tug id and updated
in place (web/fleet.js), so a button is the same element from one update to the next. The clicks here are a
person's: the pointer pressed on the button, held for 120 ms (a real click's length, during which about one update
lands), released; the effect of each is read back from the console's API before the next."""

import pytest
from live_harness import TANK12, Tugsim, running_live_console, write_fleet
from serverutil import TOKEN, running_console, wait_until

pytestmark = pytest.mark.browser

LIVE_TOKEN = "live-test-token-0123"   # live_harness.running_live_console's


def _open(chromium, base, token):
    ctx = chromium.new_context(viewport={"width": 1600, "height": 1000})
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    dialogs: list[str] = []

    def on_dialog(d):
        dialogs.append(d.message)
        d.accept()
    page.on("dialog", on_dialog)
    page.goto(base + "/")
    page.wait_for_selector("#conn.ok", timeout=15000)
    page.fill("#token", token)
    page.click("#signin-button")
    page.wait_for_selector("#signin-state.yes", timeout=20000)
    # Count what the stream changes in the table (proof it updates while the clicks go on).
    page.evaluate("""() => { window.__fleetMutations = 0;
        new MutationObserver((m) => { window.__fleetMutations += m.length; })
          .observe(document.querySelector('#fleet tbody'), {subtree: true, childList: true, characterData: true,
                                                            attributes: true}); }""")
    return ctx, page, errors, dialogs


def _press(page, selector):
    """A person's click: pointer down on the button's centre, held 120 ms, up (no retry, no re-resolve). Returns
    where the button was (its top, px)."""
    page.locator(selector).scroll_into_view_if_needed()
    box = page.locator(selector).bounding_box()
    assert box is not None, selector
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    hit = page.evaluate("([x, y, s]) => document.elementFromPoint(x, y) === document.querySelector(s)", [x, y, selector])
    assert hit, (selector, box, page.evaluate("([x, y]) => document.elementFromPoint(x, y)?.outerHTML?.slice(0, 200)", [x, y]))
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.wait_for_timeout(120)
    page.mouse.up()
    return box["y"]


def _tug3(page, c, key):
    """Tug 3's `key` from the API, with the page's events pumped first: sync playwright answers a dialog (the
    enabling click's confirm) only while one of its calls runs, and until then the page's script stays blocked
    in confirm(): a wait that only polled the API would wait for a click that never reaches it."""
    page.wait_for_timeout(20)
    return next(t for t in c.get("/api/tugs").json() if t["id"] == 3)[key]


def test_disable_enable_20_clicks_20_effects_at_10hz(tmp_path, chromium):
    with running_console(tmp_path, rate_hz=50) as (_svc, c, base):
        ctx, page, errors, dialogs = _open(chromium, base, TOKEN)
        try:
            c.post("/api/goal", json={"x": 30.0, "y": 0.0})   # the thrust column changes on every update
            sel = "#fleet tr[data-tug='3'] button[data-act='toggle']"
            page.wait_for_selector(sel)
            page.evaluate(f"() => {{ window.__btn = document.querySelector(\"{sel}\"); }}")
            m0 = page.evaluate("window.__fleetMutations")
            # Disabling tug 3 of paper-sim loses closure (refused without force): give it a twin, a 7th tug.
            t3 = next(t for t in c.get("/api/tugs").json() if t["id"] == 3)
            r = c.post("/api/tugs", json={"x": t3["x"], "y": t3["y"], "alpha_deg": t3["alpha_deg"], "u_max": 50.0})
            assert r.status_code == 201, r.text
            wait_until(lambda: page.locator("#fleet tbody tr").count() == 7, 5, what="7 rows")
            page.click("#take-command")          # the API client took command with its goal: the page takes it
            page.wait_for_selector("#command.ok", timeout=5000)
            effects = 0
            tops = []
            for k in range(20):
                want = k % 2 == 0   # disabled after the even clicks
                tops.append(_press(page, sel))
                # (15 s: an enabling click waits on its confirm dialog, answered over CDP, slow on a busy machine)
                wait_until(lambda want=want: _tug3(page, c, "enabled") != want,
                           15, what=f"click {k + 1}: tug 3 {'disabled' if want else 'enabled'} "
                                   f"({page.inner_text('#fleet-msg')!r} {errors})")
                effects += 1
                page.wait_for_selector(f"{sel}[data-enabled='{str(not want).lower()}']", timeout=10000)
            assert effects == 20
            # The button stays where the pointer is while the table, the status and the alarm list update (a value
            # that grows a digit wraps nothing; an alarm that comes or goes moves nothing below the alarm list).
            assert max(tops) - min(tops) <= 4, tops
            assert page.evaluate(f"() => window.__btn === document.querySelector(\"{sel}\")")   # never replaced
            assert page.evaluate("window.__fleetMutations") - m0 > 100                          # it kept updating
            assert sum("Enable tug 3" in d for d in dialogs) == 10     # enabling moves thrust: asked each time
            assert not errors, errors
        finally:
            ctx.close()


def test_live_arm_disarm_accept_clicks_at_10hz(tmp_path, chromium):
    """Live, with tugsim: Arm all, then 20 clicks on one tug's Arm / Disarm (20 state changes), then a tug lost and
    back, accepted with the table's Accept button (twice)."""
    f = write_fleet(tmp_path / "fleet.toml", layout=TANK12)
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (_svc, c, base):
        ctx, page, errors, dialogs = _open(chromium, base, LIVE_TOKEN)
        try:
            wait_until(lambda: all(t["link"] == "OK" for t in c.get("/api/state").json()["tugs"]), 15,
                       what="links up")
            page.wait_for_selector("#arm-all:not([hidden]):not([disabled])", timeout=5000)
            page.click("#arm-all")
            page.wait_for_selector("#fleet-msg.ok", timeout=10000)
            assert any(d.startswith("Arm every tug?") for d in dialogs), dialogs
            wait_until(lambda: all(t["armed"] for t in c.get("/api/state").json()["tugs"]), 5, what="all armed")

            sel = "#fleet tr[data-tug='3'] button[data-act='arm']"
            for k in range(20):
                want = k % 2 == 1   # disarmed after the first click, armed after the second...
                _press(page, sel)
                wait_until(lambda want=want: _tug3(page, c, "armed") == want,
                           10, what=f"click {k + 1}: tug 3 {'armed' if want else 'disarmed'}")
                page.wait_for_selector(f"{sel}[data-armed='{str(want).lower()}']", timeout=15000)
            assert sum(d.startswith("Arm tug 3") for d in dialogs) == 10

            for _ in range(2):
                ts.kill(5)
                wait_until(lambda: next(t for t in c.get("/api/tugs").json() if t["id"] == 5)["link"] == "LOST",
                           5, what="tug 5 LOST")
                ts.restart(5)
                acc = "#fleet tr[data-tug='5'] button[data-act='accept']:not([hidden])"
                page.wait_for_selector(acc, timeout=10000)
                _press(page, acc)
                wait_until(lambda: next(t for t in c.get("/api/tugs").json() if t["id"] == 5)["accepted"], 10,
                           what="tug 5 accepted")
                page.wait_for_selector("#fleet tr[data-tug='5'] button[data-act='accept'][hidden]", state="attached", timeout=10000)
            assert sum(d.startswith("Accept tug 5") for d in dialogs) == 2
            assert page.evaluate("window.__fleetMutations") > 100
            assert not errors, errors
        finally:
            ctx.close()
