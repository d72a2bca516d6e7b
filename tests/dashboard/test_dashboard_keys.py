"""Issue 22 item 4: deliberate overrides. Escape first closes the open `?` dialog or cancels a field's edit, and only
otherwise latches the e-stop (the red button always does); *force* unticks after one use; a removal that breaks
force closure says so in its confirmation."""

import pytest
from serverutil import TOKEN, running_console, wait_until

pytestmark = pytest.mark.browser

# Every fetch the page starts, recorded synchronously (the e-stop's POST starts inside the keydown handler, so once
# keyboard.press has returned the list says whether Escape latched).
FETCH_SPY = """() => { window.__posts = []; const f = window.fetch;
  window.fetch = (u, o) => { if (o && o.method === 'POST') window.__posts.push(String(u)); return f(u, o); }; }"""


def _open(page, base):
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base + "/")
    page.wait_for_selector("#conn.ok", timeout=15000)
    page.fill("#token", TOKEN)
    page.click("#signin-button")
    page.wait_for_selector("#signin-state.yes", timeout=20000)
    page.evaluate(FETCH_SPY)
    return errors


def _estop_posts(page):
    return page.evaluate("window.__posts.filter((u) => u.endsWith('/api/estop')).length")


def test_escape_closes_dialog_and_cancels_edit_before_latching(tmp_path, page):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        errors = _open(page, base)
        # The `?` dialog open: Escape closes it, nothing latches.
        page.click("#keys-open")
        page.wait_for_selector("#keymap:not([hidden])")
        page.keyboard.press("Escape")
        assert page.is_hidden("#keymap")
        assert _estop_posts(page) == 0 and not c.get("/api/state").json()["estop"]
        # Typing in a field: Escape puts the value back and leaves the field, nothing latches.
        before = page.input_value("#goal-x")
        page.click("#goal-x")
        page.keyboard.type("123")
        assert page.input_value("#goal-x") != before
        page.keyboard.press("Escape")
        assert page.input_value("#goal-x") == before
        assert page.evaluate("document.activeElement.id") != "goal-x"
        assert _estop_posts(page) == 0
        page.click("#gain-kp")                       # a field with no edit: Escape only leaves it
        page.keyboard.press("Escape")
        assert _estop_posts(page) == 0 and not c.get("/api/state").json()["estop"]
        # Elsewhere (nothing open, no field): Escape latches.
        page.keyboard.press("Escape")
        assert _estop_posts(page) == 1
        wait_until(lambda: c.get("/api/state").json()["estop"], 3, what="e-stop latched by Escape")
        assert c.post("/api/estop/reset").status_code == 200
        # The red button always latches, also with a field focused.
        page.click("#goal-y")
        page.click("#estop")
        wait_until(lambda: c.get("/api/state").json()["estop"], 3, what="e-stop latched by the button")
        assert not errors, errors


def test_force_unticks_and_removal_that_breaks_closure_says_so(tmp_path, page):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        errors = _open(page, base)
        dialogs: list[str] = []
        answer = {"ok": False}

        def on_dialog(d):
            dialogs.append(d.message)
            d.accept() if answer["ok"] else d.dismiss()
        page.on("dialog", on_dialog)
        # paper-sim's six tugs have no redundancy: removing tug 2 loses closure (NOTES.md), the question says so.
        page.wait_for_function("document.querySelector('#fleet tr[data-tug=\"2\"] td[data-label=\"if lost\"]')"
                               ".textContent.includes('closure LOST')", timeout=15000)
        page.select_option("#tug-pick", "2")
        page.click("#tug-remove")
        wait_until(lambda: dialogs, 3, what="the removal's question")
        assert "NO FORCE CLOSURE" in dialogs[-1] and "refused unless force is ticked" in dialogs[-1], dialogs
        assert len(c.get("/api/tugs").json()) == 6            # dismissed: nothing sent
        page.check("#tug-force")
        answer["ok"] = True
        page.click("#tug-remove")
        wait_until(lambda: len(dialogs) == 2, 3, what="the second question")
        assert "NO FORCE CLOSURE" in dialogs[-1] and "force is ticked: it will be removed anyway" in dialogs[-1]
        wait_until(lambda: len(c.get("/api/tugs").json()) == 5, 5, what="tug 2 removed with force")
        assert not page.is_checked("#tug-force")               # one use
        assert not errors, errors


def test_gains_far_from_those_in_effect_ask_first_and_raise_a_warning(tmp_path, page):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        errors = _open(page, base)
        kp0 = c.get("/api/state").json()["gains"]["kp"]
        dialogs: list[str] = []
        answer = {"ok": False}

        def on_dialog(d):
            dialogs.append(d.message)
            d.accept() if answer["ok"] else d.dismiss()
        page.on("dialog", on_dialog)
        page.fill("#gain-kp", str(kp0 * 20))
        page.click("#gains-apply")
        wait_until(lambda: dialogs, 3, what="the gains question")
        assert dialogs[0].startswith(f"kp {kp0 * 20:g} is 20 times the kp in effect ({kp0:g})"), dialogs
        assert c.get("/api/state").json()["gains"]["kp"] == kp0            # dismissed: nothing sent
        answer["ok"] = True
        page.click("#gains-apply")
        wait_until(lambda: c.get("/api/state").json()["gains"]["kp"] == kp0 * 20, 5, what="kp applied")
        page.wait_for_function("document.querySelector('#alarm-list').innerText"
                               ".includes('gains outside a sane range: kp')", timeout=5000)
        assert not errors, errors
