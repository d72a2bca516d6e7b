"""The estimated environment on the dashboard's position plot (issue 20 item 4) in Debian's headless chromium
against a real console whose simulated barge sits in a current and a wind (tank-current): an arrow at the barge
along the load b_hat (its direction checked against GET /api/state, its pixels read back from the canvas) and a
readout of the equivalent current."""

from __future__ import annotations

import json
import math

import pytest
from serverutil import running_console, wait_until
from test_dashboard import _open, _sign_in

pytestmark = pytest.mark.browser

ENV = (0xF0, 0x88, 0x3E)  # web/environment.js ENV_COLOR


@pytest.fixture
def browser(chromium):
    ctx = chromium.new_context()
    yield ctx
    ctx.close()


def test_environment_arrow_and_readout(tmp_path, browser):
    with running_console(tmp_path, scenario="tank-current", rate_hz=50, record=False) as (_, c, base):
        page, errors = _open(browser, base, 1440, 900)
        _sign_in(page)
        # Wait until the estimate has grown (the arrow scales with it) and the canvas shows it.
        wait_until(lambda: math.hypot(*c.get("/api/state").json()["environment"]["force_n"]) > 0.2, timeout=120,
                   interval=0.2, what="b_hat above 0.2 N")

        def drawn():
            d = page.evaluate("document.getElementById('map').dataset.env || 'null'")
            d = json.loads(d)
            return d if d and d.get("arrow") else None

        d = wait_until(drawn, timeout=20, what="the environment arrow drawn")
        env = c.get("/api/state").json()["environment"]
        a = d["arrow"]
        ang_px = math.atan2(-(a["y1"] - a["y0"]), a["x1"] - a["x0"])   # screen y points down
        drawn_f = d["force_n"]                                          # the state the page drew
        assert abs(math.remainder(ang_px - math.atan2(drawn_f[1], drawn_f[0]), 2 * math.pi)) < math.radians(1)
        ang = math.atan2(env["force_n"][1], env["force_n"][0])          # and the API's, a moment later
        assert abs(math.remainder(ang_px - ang, 2 * math.pi)) < math.radians(20)
        assert 30 <= math.hypot(a["x1"] - a["x0"], a["y1"] - a["y0"]) <= 80
        assert d["text"].startswith("ENV ") and "m/s →" in d["text"] and " N" in d["text"]
        # The arrow's pixels: its colour at 3/4 of its length (device pixels).
        got = page.evaluate("""(a) => { const c = document.getElementById('map'), g = c.getContext('2d');
            const dpr = c.width / c.getBoundingClientRect().width;
            const x = Math.round((a.x0 + 0.75 * (a.x1 - a.x0)) * dpr), y = Math.round((a.y0 + 0.75 * (a.y1 - a.y0)) * dpr);
            let best = 1e9;
            for (let dy = -2; dy <= 2; dy++) for (let dx = -2; dx <= 2; dx++) {
              const p = g.getImageData(x + dx, y + dy, 1, 1).data;
              best = Math.min(best, Math.abs(p[0] - 0xf0) + Math.abs(p[1] - 0x88) + Math.abs(p[2] - 0x3e)); }
            return best; }""", a)
        assert got < 40
        assert not errors, errors


def test_capability_panel_current_polar(tmp_path, browser):
    """The Capability panel's limiting-current polar: curves from GET /api/capability/current (checked against
    engine.capability for the same layout and heading) and the present current as a dot where the state's
    environment puts it."""
    from engine import load_scenario
    from engine.capability import current_capability

    with running_console(tmp_path, scenario="tank-current", rate_hz=50, record=False) as (_, c, base):
        page, errors = _open(browser, base, 1440, 900)
        _sign_in(page)
        wait_until(lambda: math.hypot(*c.get("/api/state").json()["environment"]["force_n"]) > 0.2, timeout=120,
                   interval=0.2, what="b_hat above 0.2 N")
        r = c.get("/api/capability/current")
        assert r.status_code == 200, r.text
        d = r.json()
        sc = load_scenario("tank-current")
        ref = current_capability(sc.layout.B, sc.layout.u_max, c.get("/api/state").json()["drag_estimate"],
                                 d["heading_deg"])
        assert d["direction_deg"] == ref.direction_deg.tolist()
        # drag estimate moves between the two reads: the same table to a few per cent
        assert max(abs(a - b) / b for a, b in zip(d["limit_mps"], ref.limit_mps)) < 0.05
        assert d["limit_worst_loss_mps"] == [0.0] * 36 and d["present"]["current_mps"] > 0

        def drawn():
            v = page.evaluate("(document.getElementById('cap-current') || {dataset: {}}).dataset.drawn || 'null'")
            v = json.loads(v)
            return v if v and v.get("dot") else None

        v = wait_until(drawn, timeout=20, what="the capability polar with the present current")
        p = d["present"]
        a = math.radians(p["current_dir_deg"])
        ex = v["ox"] + math.sin(a) * v["R"] * p["current_mps"] / v["smax"]
        ey = v["oy"] - math.cos(a) * v["R"] * p["current_mps"] / v["smax"]
        assert math.hypot(v["dot"]["x"] - ex, v["dot"]["y"] - ey) < 0.15 * v["R"]  # the estimate moves a little
        legend = page.inner_text("#cap-current-legend")
        assert "worst single loss" in legend and "present" in legend
        assert not errors, errors
