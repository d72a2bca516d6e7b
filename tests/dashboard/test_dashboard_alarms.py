"""The dashboard's alarm list, horn and charts (issue 13 items 1 and 4) in Debian's chromium against a real console:
an alarm raised is listed and heard (the page's AudioContext is instrumented: every oscillator started is
counted), acknowledged from the page (the console records the station), cleared into the history; the horn's mute
is per browser and survives a reload; a chart at rest prints no exponent ticks; the charts open with the
console's history. Screenshots with the alarm list at 1440x900 and 800x600 go to tests/artifacts/."""

import json
import re
from pathlib import Path

import pytest
from serverutil import TOKEN, running_console, wait_until
from stationutil import station_headers

from console.loop.clock import WallClock
from console.loop.watch import estimates_text
from engine import load_scenario

pytestmark = pytest.mark.browser

ARTIFACTS = Path(__file__).resolve().parent.parent / "artifacts"

# Count every oscillator the page starts (the horn is WebAudio only: no audio file, no <audio>).
HORN_PROBE = """
(() => {
  window.__horn = [];
  const Orig = window.AudioContext || window.webkitAudioContext;
  if (!Orig) return;
  class Probe extends Orig {
    createOscillator() {
      const o = super.createOscillator();
      const start = o.start.bind(o);
      o.start = (...a) => { window.__horn.push({ f: o.frequency.value, type: o.type, t: performance.now() }); return start(...a); };
      return o;
    }
  }
  window.AudioContext = Probe;
})();
"""


@pytest.fixture
def browser(chromium):
    ctx = chromium.new_context()
    ctx.add_init_script(HORN_PROBE)
    yield ctx
    ctx.close()


@pytest.fixture(scope="module")
def artifacts():
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


def _open(ctx, base, width=1440, height=900):
    page = ctx.new_page()
    page.set_viewport_size({"width": width, "height": height})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base + "/")
    page.wait_for_selector("#conn.ok", timeout=10000)
    return page, errors


def _sign_in(page):
    page.fill("#token", TOKEN)
    page.click("#signin button[type=submit]")
    page.wait_for_selector("#signin-state.yes", timeout=20000)
    return page.inner_text("#signin-state").rsplit(" ", 1)[-1]


def _beeps(page) -> int:
    return page.evaluate("window.__horn.length")


def _row(page, key_text):
    return page.query_selector(f"#alarm-list tbody tr:has-text('{key_text}')")


def test_alarm_raised_heard_acknowledged_cleared(tmp_path, browser, artifacts):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        page, errors = _open(browser, base)
        station = _sign_in(page)
        page.wait_for_selector("#alarm-empty:not([hidden])")
        assert _beeps(page) == 0 and page.get_attribute("#alarm-panel", "data-horn") == "off"
        # Raised (an e-stop from another client): listed with its times, severity, source, text, state.
        assert c.post("/api/estop").status_code == 200
        a = wait_until(lambda: next((x for x in c.get("/api/alarms").json()["active"] if x["key"] == "estop"), None))
        sel = f"#alarm-list tr[data-alarm='{a['id']}']"
        page.wait_for_selector(f"{sel}[data-state='active_unacked']", timeout=5000)
        text = page.inner_text(sel)
        assert "E-STOP latched" in text and "e-stop" in text and "alarm" in text.lower()
        assert f"t {a['raised_t']:.1f} s" in text
        assert re.search(r"\b\d\d:\d\d:\d\d\b", text), text                  # the wall clock
        # Heard: the horn started oscillators, two-tone square for an alarm, and keeps sounding.
        page.wait_for_function("window.__horn.length > 0", timeout=5000)
        assert page.get_attribute("#alarm-panel", "data-horn") == "on"
        first = page.evaluate("window.__horn[0]")
        assert first["type"] == "square" and first["f"] in (880, 660)
        n0 = _beeps(page)
        page.wait_for_function(f"window.__horn.length > {n0}", timeout=5000)
        page.screenshot(path=str(artifacts / "dashboard-alarms-1440x900.png"), full_page=False)
        page.set_viewport_size({"width": 800, "height": 600})
        page.wait_for_timeout(300)
        page.screenshot(path=str(artifacts / "dashboard-alarms-800x600.png"), full_page=False)
        # The list fits at 800 px: no sideways scrolling inside it or of the panel.
        assert page.evaluate("[...document.querySelectorAll('#alarm-panel, #alarm-panel .alarm-scroll')]"
                             ".every(e => e.scrollWidth <= e.clientWidth + 1)")
        page.set_viewport_size({"width": 1440, "height": 900})
        # Acknowledged from the page: the console records this dashboard's station; the horn stops.
        page.click(f"{sel} button[data-ack]")
        page.wait_for_selector(f"{sel}[data-state='active_acked']", timeout=5000)
        b = next(x for x in c.get("/api/alarms").json()["active"] if x["id"] == a["id"])
        assert b["state"] == "active_acked" and b["acked_by"] == station
        assert station in page.inner_text(sel)
        page.wait_for_selector("#alarm-panel[data-horn='off']", timeout=3000)
        n1 = _beeps(page)
        page.wait_for_timeout(2500)
        assert _beeps(page) == n1                                            # silent once acknowledged
        # Cleared: the condition goes away; acknowledged and cleared, it leaves the list for the history.
        assert c.post("/api/estop/reset").status_code == 200
        page.wait_for_selector(sel, state="detached", timeout=5000)
        page.click("#alarm-history summary")
        hist = f"#alarm-history tr[data-alarm='{a['id']}']"
        page.wait_for_selector(f"{hist}[data-state='cleared']", timeout=5000)
        assert "cleared" in page.inner_text(hist)
        # Cleared before anybody acknowledged it: stays (cleared, unack.) until "Acknowledge all".
        c.post("/api/estop")
        a2 = wait_until(lambda: next((x for x in c.get("/api/alarms").json()["active"] if x["key"] == "estop"), None))
        c.post("/api/estop/reset")
        sel2 = f"#alarm-list tr[data-alarm='{a2['id']}']"
        page.wait_for_selector(f"{sel2}[data-state='cleared_unacked']", timeout=5000)
        page.click("#alarm-ack-all")
        page.wait_for_selector(sel2, state="detached", timeout=5000)
        assert "acknowledged" in page.inner_text("#alarm-msg")
        evs = [e["message"] for e in c.get("/api/state").json()["events"] if e["kind"] == "alarm_ack"]
        assert any(m.startswith(f"alarm {a2['id']} acknowledged by {station}") for m in evs), evs
        assert not errors, errors


def test_ack_is_refused_without_sign_in_and_mute_is_per_browser(tmp_path, browser):
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, c, base):
        page, errors = _open(browser, base)
        page.check("#horn-mute")
        assert page.evaluate("localStorage.getItem('tugswarm-horn-muted')") == "1"
        c.post("/api/estop")
        page.wait_for_selector("#alarm-list tr[data-state='active_unacked']", timeout=5000)
        page.wait_for_selector("#alarm-panel[data-horn='muted']", timeout=3000)
        page.wait_for_timeout(1500)
        assert _beeps(page) == 0                                             # muted: nothing sounded
        # Not signed in: the console says 401 and the page says why; nothing is acknowledged.
        page.click("#alarm-list tr button[data-ack]")
        page.wait_for_selector("#alarm-msg.error", timeout=3000)
        assert "sign in" in page.inner_text("#alarm-msg")
        assert c.get("/api/alarms").json()["unacked"] == 1
        # The mute survives a reload (this browser), and unmuting sounds the horn for the alarm still there.
        page.reload()
        page.wait_for_selector("#conn.ok", timeout=10000)
        assert page.is_checked("#horn-mute")
        page.wait_for_selector("#alarm-panel[data-horn='muted']", timeout=5000)
        page.uncheck("#horn-mute")
        page.wait_for_function("window.__horn.length > 0", timeout=5000)
        # Silence horn: quiet for the alarms present, without acknowledging them.
        page.click("#horn-silence")
        page.wait_for_selector("#alarm-panel[data-horn='off']", timeout=3000)
        assert c.get("/api/alarms").json()["unacked"] == 1
        assert not errors, errors


def _ticks(page):
    return page.eval_on_selector_all("canvas.chart", "cs => cs.map(c => [c.id, c.dataset.ticks, c.dataset.legend])")


def test_charts_at_rest_plain_ticks_and_history_on_open(tmp_path, browser, artifacts):
    # 12 s of mission at rest before the page opens: at 10x real time
    with running_console(tmp_path, rate_hz=50, record=False, clock=WallClock(speed=10)) as (_svc, c, base):
        # At rest (holding: wrenches of order 1e-9 N): every tick label is a plain decimal.
        wait_until(lambda: c.get("/api/state").json()["t"] > 12.0, timeout=40)
        page, errors = _open(browser, base)
        page.wait_for_function("[...document.querySelectorAll('canvas.chart')].every(c => c.dataset.ticks)",
                               timeout=5000)
        page.wait_for_timeout(500)
        for cid, ticks, _ in _ticks(page):
            for axis in json.loads(ticks):
                assert len(axis) >= 2, (cid, axis)
                for label in axis:
                    assert re.fullmatch(r"-?\d+(\.\d+)?", label), (cid, label)   # never 3.53e-9 or -0.00000686
        legends = {cid: json.loads(lg) for cid, _, lg in _ticks(page)}
        assert legends["chart-force"] == ["Fx commanded", "Fx allocated", "Fy commanded", "Fy allocated"]
        assert legends["chart-moment"] == ["Mz commanded", "Mz allocated"]
        assert legends["chart-thrust"][:2] == ["setpoint", "feedback (applied)"]
        # Opened 12 s into the run: the charts hold that past (the console's history), not only since opening.
        t_now = c.get("/api/state").json()["t"]
        span = float(page.get_attribute("#chart-force", "data-span"))
        assert span >= t_now - 1.0 - 0.5, (span, t_now)
        assert "loaded from the console" in page.inner_text("#charts-history")
        # Moving: the force axis in N, the moment axis in N m, each its own scale; the thrust chart follows tug 2.
        c.post("/api/goal", json={"x": 4.0, "y": 2.0, "psi_deg": 20})
        page.select_option("#thrust-tug", "2")
        page.wait_for_timeout(3000)
        page.screenshot(path=str(artifacts / "dashboard-charts-1440x900.png"), full_page=True)
        for cid, ticks, _ in _ticks(page):
            for axis in json.loads(ticks):
                assert all(re.fullmatch(r"-?\d+(\.\d+)?", x) for x in axis), (cid, axis)
        assert not errors, errors


def test_estimate_at_its_bound_is_reset_from_the_alarm_row(tmp_path, browser):
    """Tugs weakened mid-tow: the drag estimate Xu winds up to its bound (a warning, a softer horn); the alarm
    row's "Reset estimates" is refused to a dashboard not in command and, once it is, puts the estimates back."""
    # 10x real time: the estimate winds up to its bound in about a second instead of ten.
    with running_console(tmp_path, rate_hz=50, record=False, clock=WallClock(speed=10)) as (_svc, c, base):
        page, errors = _open(browser, base)
        _sign_in(page)
        page.click("#take-command")
        wait_until(lambda: c.get("/api/command").json()["station"] not in (None, "api"), timeout=5)
        station = c.get("/api/command").json()["station"]
        hdr = station_headers(base, "ops")
        # The goal and the weaker tugs from the dashboard's station would need its cookie: take command back
        # for them, then hand it to the dashboard again (the reset is refused from a station not in command).
        c.post("/api/command/take", headers=hdr)
        c.post("/api/goal", json={"x": 10.0, "y": 0.0}, headers=hdr)
        wait_until(lambda: c.get("/api/state").json()["t"] > 3.0, timeout=10)
        for t in c.get("/api/tugs").json():
            assert c.put(f"/api/tugs/{t['id']}", json={"u_max": 4.0, "force": True}, headers=hdr).status_code == 200
        row = "#alarm-list tr:has(button[data-reset-estimates])"
        page.wait_for_selector(row, timeout=30000)
        assert "drag estimate Xu held at its upper bound" in page.inner_text(row)
        page.wait_for_function("window.__horn.some(b => b.type === 'sine')", timeout=5000)   # a warning's tone
        # From the dashboard while ops is in command: refused, and the page says why.
        page.click(f"{row} button[data-reset-estimates]")
        page.wait_for_selector("#alarm-msg.error", timeout=3000)
        assert "in command" in page.inner_text("#alarm-msg")
        page.click("#take-command")
        wait_until(lambda: c.get("/api/command").json()["station"] == station, timeout=5)
        page.click(f"{row} button[data-reset-estimates]")
        page.wait_for_selector("#alarm-msg.ok", timeout=3000)
        # Back to drag_initial, as the reset's own event records it (the state read after it races the adaptive
        # law, which winds Xu up again at once on a busy machine: 4.65 seen beside two CPU burners).
        initial = estimates_text(load_scenario("paper-sim").controller.drag_initial)
        resets = [e["message"] for e in c.get("/api/state").json()["events"]
                  if e["kind"] == "estimate" and f"reset from {station}" in e["message"]]
        assert resets and resets[-1].endswith(f"-> {initial}"), (resets, initial)
        assert not errors, errors


# A one-tick spike in 10 minutes of 50 Hz data (30,000 samples on a few hundred pixel columns).
SPIKE = """async () => {
  const m = await import('/chart.js');
  const n = 30000, t = [], y = [];
  for (let k = 0; k < n; k++) { t.push(k * 0.02); y.push(k === 12345 ? 40 : k === 20001 ? -7 : 0); }
  y[25000] = NaN;                                   // a gap
  const stride = 97;
  const [pt, py] = m.envelope(t, y, 0, stride);
  const plain = [];                                 // what a plain stride would have drawn
  for (let k = 0; k < n; k += stride) plain.push(y[k]);
  // Drawn: a chart of that series in a 400 x 160 px canvas; count the line's pixels in rows 20-100, below the
  // legend (rows < 20, which has a red sample line of its own) and well above the zero line (row ~122).
  const c = document.createElement('canvas');
  c.style.width = '400px'; c.style.height = '160px'; c.height = 160;
  document.body.appendChild(c);
  const ch = new m.StripChart(c, [{ label: 'x', color: '#ff0000', axis: 0 }], { window: 600, axes: [{ unit: 'N' }] });
  ch.load(t, y.map((v) => [v]));
  ch.draw();
  const k = c.height / 160, g = c.getContext('2d'), d = g.getImageData(0, 20 * k, c.width, 80 * k).data;
  let red = 0;
  for (let i = 0; i < d.length; i += 4) if (d[i] > 200 && d[i + 1] < 80 && d[i + 2] < 80) red++;
  c.remove();
  return { n: pt.length, buckets: Math.ceil(n / stride), max: Math.max(...py.filter(Number.isFinite)),
           min: Math.min(...py.filter(Number.isFinite)), nan: py.filter((v) => Number.isNaN(v)).length,
           ordered: pt.every((v, i) => i === 0 || v > pt[i - 1]), plainMax: Math.max(...plain.filter(Number.isFinite)),
           same: JSON.stringify(m.envelope(t.slice(0, 50), y.slice(0, 50), 10, 1)[1]) === JSON.stringify(y.slice(10, 50)),
           gapBucket: JSON.stringify(m.envelope([0, 1, 2, 3], [NaN, NaN, 1, 2], 0, 2)), red };
}"""


def test_chart_decimation_keeps_a_one_tick_spike(tmp_path, browser):
    """Long windows are drawn as each pixel column's min and max: a one-tick peak stays visible (a plain stride
    steps over it), the line keeps its time order, a bucket with no finite value breaks the line."""
    with running_console(tmp_path, rate_hz=50, record=False) as (_svc, _c, base):
        page, errors = _open(browser, base)
        r = page.evaluate(SPIKE)
        assert r["max"] == 40 and r["min"] == -7, r       # both peaks kept
        assert r["plainMax"] == 0, r                     # a stride of 97 steps over both (so the test means it)
        assert r["n"] <= 2 * r["buckets"] and r["ordered"] and r["same"], r
        assert r["nan"] == 0, r                          # a gap inside a bucket with finite values: min/max of those
        assert r["gapBucket"] == "[[0,2,3],[null,1,2]]", r   # a bucket of only gaps: a break (NaN) in the line
        assert r["red"] > 0, r                           # the spike is drawn up there
        assert not errors, errors
