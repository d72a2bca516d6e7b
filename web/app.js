// Tugswarm operator dashboard: live state over /api/stream (server-sent events), commands over the REST API.
import { drawCharts, initCharts, pushCharts } from "./charts.js";
import { onFrame } from "./frame.js";
import { initAlarms, renderAlarms } from "./alarms.js";
import { PositionPlot, compassText, mathDeg, psiDegFromCompass } from "./plot.js";
import "./capcurrent.js"; // the Capability panel's limiting-current polar (issue 20)
import { initFleet, renderFleet } from "./fleet.js";
import { initRoute, renderRoute } from "./route.js";
import { renderHeaderAlarms } from "./header.js";

const $ = (id) => document.getElementById(id);
const deg = (r) => (r * 180) / Math.PI;
const fmt = (v, d = 2) => (Number.isFinite(v) ? v.toFixed(d) : "—");
const esc = (s) => String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);

let last = null; // latest state
let capability = null; // {byId: {id: percent kept}}
let layoutKey = "";
let me = null; // this dashboard's station ("dashboard-xxxxxxxx") while signed in, else null
let viewerUrl = null;

// The token is typed once and exchanged for the console's HttpOnly session cookie (POST /api/session): it is
// never stored (an older dashboard kept it in localStorage: that copy is removed) nor sent again.
try { localStorage.removeItem("tugswarm-token"); } catch (_) { /* storage disabled */ }
// The sign-in also answers the session's anti-CSRF token: every mutating request sends it (X-Tugswarm-CSRF),
// which a cross-site form or another port's page cannot. It is kept in this tab's sessionStorage (per origin:
// scheme, host AND port), so a reload keeps it; a new tab signs in again.
const CSRF_KEY = "tugswarm-csrf";
function csrf() { try { return sessionStorage.getItem(CSRF_KEY) || ""; } catch (_) { return ""; } }
function setCsrf(v) { try { if (v) sessionStorage.setItem(CSRF_KEY, v); else sessionStorage.removeItem(CSRF_KEY); } catch (_) { /* storage disabled */ } }

// Sign-in -----------------------------------------------------------------------------------------------
function setSignedIn(station, text) {
  if (station !== me) lastInCommand = undefined; // a new station: judge its command from the next snapshot
  me = station;
  $("signin-state").textContent = text;
  $("signin-state").className = station ? "yes" : "muted";
  $("signout").hidden = !station;
  $("token-label").hidden = !!station;
  $("station-label").hidden = !!station;
  $("signin-button").hidden = !!station;
  renderCommand(last && last.command);
}
function clearStaleMessages() {
  // A "refused: ..." or "wrong token" left over from before the sign-in no longer says anything true.
  for (const el of document.querySelectorAll(".msg.error")) { el.textContent = ""; el.className = "msg"; }
}
$("signin").addEventListener("submit", async (e) => {
  e.preventDefault();
  const tok = $("token").value.trim();
  if (!tok) { setSignedIn(null, "type the API token"); return; }
  let r;
  try {
    const name = $("station-name").value.trim();
    r = await fetch("/api/session", { method: "POST", credentials: "same-origin",
                                       headers: { Authorization: `Bearer ${tok}`, "Content-Type": "application/json" },
                                       body: JSON.stringify(name ? { station: name } : {}) });
  } catch (_) { setSignedIn(null, "the console is not reachable"); return; }
  let data = null;
  try { data = await r.json(); } catch (_) { data = null; }
  if (!r.ok) {
    setSignedIn(null, r.status === 401 ? "wrong token" : `sign-in failed: ${(data && data.error) || `HTTP ${r.status}`}`);
    return;
  }
  setCsrf(data.csrf);
  $("token").value = "";
  clearStaleMessages();
  setSignedIn(data.station, `signed in as ${data.station}`);
  signedInChanged();
});
$("signout").addEventListener("click", async () => {
  await api("DELETE", "/api/session", undefined, { quiet: true });
  setCsrf(null);
  setSignedIn(null, "signed out");
  hideCommandAlarm();
  signedInChanged();
});
function signedInChanged() {
  // The stream, the viewer's websocket and the recordings list all go with the cookie: start them afresh.
  connect();
  reloadViewer();
  refreshRecordings();
}

async function checkSession() {
  const r = await api("GET", "/api/session", undefined, { quiet: true });
  if (r.ok && csrf()) setSignedIn(r.data.station, `signed in as ${r.data.station}`);
  else setSignedIn(null, r.ok ? "sign in again in this tab" : "signed out");
  return r.ok && !!csrf();
}
// While signed in, a request a minute keeps the station alive (it ends after 15 min without one).
setInterval(() => { if (me) api("GET", "/api/session", undefined, { quiet: true }); }, 60000);

async function api(method, path, body, { quiet = false } = {}) {
  // Same-origin requests: the session cookie is the credential (no token header), with the anti-CSRF token.
  const headers = {};
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (method !== "GET" && csrf()) headers["X-Tugswarm-CSRF"] = csrf();
  let r;
  try {
    r = await fetch(path, { method, headers, credentials: "same-origin",
                            body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (err) {
    return { ok: false, status: 0, error: "the console is not reachable" };
  }
  let data = null;
  try { data = await r.json(); } catch (_) { data = null; }
  const error = !r.ok ? (data && data.error) || `HTTP ${r.status}` : null;
  if (r.status === 401 && !quiet) setSignedIn(null, "sign in with the token to command");
  return { ok: r.ok, status: r.status, data, error };
}

function say(el, text, kind) {
  // kind: true / "ok" (green), false / "error" (red text), "alarm" (an alarm state: red/amber, never green).
  // A success clears the refusals left on the page (they described an earlier state) and fades after 10 s.
  if (kind === true || kind === "ok") clearStaleMessages();
  el.textContent = text;
  el.className = "msg " + (kind === true || kind === "ok" ? "ok" : kind === "alarm" ? "alarm" : "error");
  clearTimeout(el._fade);
  if (el.className === "msg ok") el._fade = setTimeout(() => { if (el.className === "msg ok") { el.textContent = ""; el.className = "msg"; } }, 10000);
}

// Commands ------------------------------------------------------------------------------------------------
$("goal-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const hdg = Number($("goal-hdg").value || 0);
  const body = { x: Number($("goal-x").value), y: Number($("goal-y").value),
                 psi_deg: psiDegFromCompass(hdg), regulate: $("goal-regulate").checked };
  const r = await api("POST", "/api/goal", body);
  if (r.ok) {
    const p = r.data;
    say($("goal-msg"), p.regulate ? `regulating at (${body.x} m, ${body.y} m, heading ${compassText(body.psi_deg * Math.PI / 180)})`
      : `planned: ${fmt(p.duration_s, 1)} s at V = ${fmt(p.velocity[0], 2)} m/s` + (p.slowed ? " (slowed for capability)" : ""), true);
  } else say($("goal-msg"), `refused: ${r.error}`, false);
});
// The form's heading is a compass heading; the API takes the math angle psi_deg (counter-clockwise from east).
function goalPsiNote() { $("goal-psi-note").textContent = `ψ ${+psiDegFromCompass(Number($("goal-hdg").value || 0)).toFixed(2)}°`; }
$("goal-hdg").addEventListener("input", goalPsiNote);
goalPsiNote();
$("hold").addEventListener("click", async () => {
  const r = await api("POST", "/api/hold");
  say($("goal-msg"), r.ok ? "holding the current pose" : `refused: ${r.error}`, r.ok);
});

// E-stop: the button, and Escape anywhere on the page or inside the embedded 3D view (a same-origin iframe:
// its window gets the same capture-phase listener after every load). It always wins; its confirmation is an
// alarm (red), never green. Releasing it is a separate, deliberate action (the Reset e-stop button, no key).
let estopInFlight = null;
async function estop() {
  if (estopInFlight) return estopInFlight; // one request at a time (a held key repeats)
  estopInFlight = (async () => {
    const r = await api("POST", "/api/estop");
    say($("goal-msg"), r.ok ? "E-STOP latched: all thrust zero until reset"
      : `E-STOP FAILED: ${r.error}` + (r.status === 401 ? " (sign in first)" : ""), "alarm");
    $("estop").classList.toggle("latched", r.ok);
    return r;
  })();
  try { return await estopInFlight; } finally { estopInFlight = null; }
}
// Escape first closes an open dialog (the keyboard map) or cancels the edit of a field (its value back to what it
// was when the field got focus; the focus leaves it); only otherwise does it latch the e-stop. The red button
// always latches it. (A station not in command that latched it by mistake cannot release it.)
const isField = (t) => !!t && (t.isContentEditable || /^(INPUT|TEXTAREA|SELECT)$/.test(t.tagName || ""));
function escapeConsumed(e) {
  if (!$("keymap").hidden) { keymap(false); return "dialog"; }
  const t = e.target;
  if (isField(t) && !(t.tagName === "INPUT" && /^(checkbox|radio|button|submit|reset)$/.test(t.type))) {
    if ("_valueAtFocus" in t && t.value !== t._valueAtFocus) {
      t.value = t._valueAtFocus;
      t.dispatchEvent(new Event("input", { bubbles: true }));
    }
    t.blur();
    return "field";
  }
  return null;
}
function rememberFieldValue(e) { if (isField(e.target) && "value" in e.target) e.target._valueAtFocus = e.target.value; }
window.addEventListener("focusin", rememberFieldValue, { capture: true });
function onKey(e) {
  if (e.key === "Escape" || e.key === "Esc") {
    e.preventDefault();
    e.stopPropagation();
    if (escapeConsumed(e)) return;
    estop();
  }
}
$("estop").addEventListener("click", estop);
window.addEventListener("keydown", onKey, { capture: true });
$("estop-reset").addEventListener("click", async () => {
  const r = await api("POST", "/api/estop/reset");
  say($("goal-msg"), r.ok ? "e-stop released: holding position" : `refused: ${r.error}`, r.ok);
  if (r.ok) $("estop").classList.remove("latched");
});

// Command authority -------------------------------------------------------------------------------------------
let lastInCommand; // the station in command in the previous snapshot (undefined before the first)
let lostAcked = null; // the loss the operator acknowledged ("station@since_t")
function renderCommand(c) {
  const b = $("command");
  const st = c ? c.station : null;
  const mine = !!me && st === me;
  b.textContent = "in command: " + (st ? st + (mine ? " (you)" : "") : "nobody");
  b.className = "badge " + (mine ? "ok" : st ? "warn" : "");
  // Take command is offered when signed in and not in command (nobody in command: the first command takes it).
  $("take-command").hidden = !me || mine;
  if (!c) return;
  const key = `${st}@${c.since_t}`;
  if (me && st !== me && (lastInCommand === me || (lastInCommand === undefined && c.previous === me))
      && lostAcked !== key) {
    showCommandAlarm(st, key);
  } else if (mine) {
    hideCommandAlarm();
  }
  lastInCommand = st;
}
let alarmKey = null;
function showCommandAlarm(st, key) {
  alarmKey = key;
  $("command-alarm-text").textContent = `COMMAND TAKEN BY ${st || "nobody"}: this dashboard (${me}) is no longer in command`;
  $("command-alarm").hidden = false;
  document.body.classList.add("lost-command");
}
function hideCommandAlarm() {
  $("command-alarm").hidden = true;
  document.body.classList.remove("lost-command");
}
$("command-alarm-ack").addEventListener("click", () => { lostAcked = alarmKey; hideCommandAlarm(); });
$("take-command").addEventListener("click", async () => {
  const r = await api("POST", "/api/command/take");
  if (r.ok) {
    hideCommandAlarm();
    clearStaleMessages();
    say($("goal-msg"), `in command: ${r.data.station}` + (r.data.previous && r.data.previous !== r.data.station ? ` (taken from ${r.data.previous})` : ""), true);
    lastInCommand = r.data.station;
    renderCommand({ station: r.data.station, previous: r.data.previous, since_t: last && last.command ? last.command.since_t : null });
  } else say($("goal-msg"), `take command refused: ${r.error}`, false);
});

// Live state ------------------------------------------------------------------------------------------------
let es = null;
let lastMessage = 0;
let connected = false;
function connect() {
  if (es) es.close();
  // Same-origin EventSource: the session cookie goes with it (no token in the URL).
  es = new EventSource("/api/stream?hz=10");
  es.onmessage = (ev) => {
    lastMessage = performance.now();
    const s = JSON.parse(ev.data);
    last = s;
    setConn(true);
    render(s);
    window.dispatchEvent(new CustomEvent("tugswarm-state", { detail: s })); // other panels (placement.js)
  };
  es.onerror = () => setConn(false); // EventSource reconnects by itself (retry: 1000)
}
function setConn(ok) {
  connected = ok;
  const b = $("conn");
  const stalled = ok && !!(last && last.watchdog && last.watchdog.ok === false);
  b.textContent = !ok ? "disconnected: reconnecting…" : stalled ? "connected: loop stalled" : "live";
  b.className = "badge " + (!ok ? "bad" : stalled ? "warn" : "ok");
  document.body.classList.toggle("offline", !ok);
  offlineChanged(ok);
  markStale();
}
// A stalled loop still streams (1 Hz, watchdog.ok false); a silent stream for 2.5 s is a lost connection.
setInterval(() => { if (performance.now() - lastMessage > 2500) setConn(false); }, 1000);

function markStale() {
  const stalled = !!(last && last.watchdog && last.watchdog.ok === false);
  const stale = stalled || !connected;
  document.body.classList.toggle("stale", stale);
  $("stale-tag").hidden = !stale;
  $("stale-tag").textContent = stalled ? "STALE: loop stalled" : "STALE: no live data";
}

function renderWatchdog(s) {
  const w = s.watchdog;
  const banner = $("stall-banner");
  if (w && w.ok === false) {
    banner.textContent = `CONTROL LOOP STALLED: ${w.reason || "no tick"} (${fmt(w.age_s, 1)} s)`;
    banner.hidden = false;
  } else {
    banner.hidden = true;
  }
  markStale();
}

function render(s) {
  last = s;
  renderWatchdog(s);
  renderCommand(s.command);
  $("estop-banner").hidden = !s.estop;
  $("estop").classList.toggle("latched", !!s.estop);
  $("mode").textContent = `mode ${s.mode.replace("_", " ")}`;
  $("mode").className = "badge " + (s.estop ? "bad" : s.mode === "track" || s.mode === "on_station" ? "ok" : "");
  renderHeaderAlarms(s);
  const st = [
    ["time", `${fmt(s.t, 1)} s${speedText(s.loop)}`],
    ["pose", poseText(s.pose), psiTitle(s.pose[2])],
    ["desired", poseText(s.pose_desired), psiTitle(s.pose_desired[2])],
    ["goal", s.goal ? poseText(s.goal) : "—", s.goal ? psiTitle(s.goal[2]) : ""],
    // Always a row ("—" unless tracking): the card keeps its height, so nothing below it moves when a goal starts.
    ["track line", s.cross_track_m === null || s.cross_track_m === undefined ? "—" : trackText(s),
      "the barge off the straight track line start -> goal (cross-track, left of the direction of travel " +
      "positive) and the distance made good along it (along-track), while tracking"],
    ["velocity", `u ${fmt(s.velocity[0], 3)} m/s, v ${fmt(s.velocity[1], 3)} m/s, r ${fmt(deg(s.velocity[2]), 2)} deg/s`],
    ["force closure", s.closure.ok ? `yes (margin ${fmt(s.closure.margin, 3)})` : "NO"],
    ["drag estimate", `Xu ${fmt(s.drag_estimate[0], 3)} N s/m, Yv ${fmt(s.drag_estimate[1], 3)} N s/m, Nr ${fmt(s.drag_estimate[2], 3)} N m s`],
    ["loop", `${fmt(s.loop.rate_hz, 0)} Hz, tick p50 ${fmt(s.loop.tick_ms_p50, 2)} ms, p99 ${fmt(s.loop.tick_ms_p99, 2)} ms, late ${s.loop.late_ticks}`],
    ["plant", s.plant],
  ];
  renderStatus(st);
  renderFleet(s);
  renderRoute(s);
  renderEvents(s.events || []);
  renderAlarms(s);
  pushCharts(s);
  plotUpdate(s);
  opsRender(s);
  const key = s.tugs.map((t) => `${t.id}:${t.x.toFixed(4)}:${t.y.toFixed(4)}:${t.alpha_deg.toFixed(2)}:${t.u_max}:${t.available}`).join("|");
  if (key !== layoutKey) { layoutKey = key; refreshCapability(); }
}

// The status list: its rows made once, then only what changed is written (rebuilding the list every message was
// new nodes, their style and a layout, ten times a second).
function renderStatus(rows) {
  const dl = $("status");
  if (dl.children.length !== 2 * rows.length) dl.replaceChildren(...rows.flatMap(() => [document.createElement("dt"), document.createElement("dd")]));
  rows.forEach(([k, v, title], i) => {
    const dt = dl.children[2 * i], dd = dl.children[2 * i + 1], tip = title ? `${v}: ${title}` : v;
    if (dt.textContent !== k) dt.textContent = k;
    if (dd.textContent !== v) dd.textContent = v;
    if (dd.title !== tip) dd.title = tip;
  });
}

async function refreshCapability() {
  const r = await api("GET", "/api/capability", undefined, { quiet: true });
  if (!r.ok) return;
  const d = r.data, intact = d.intact, byId = {};
  // Per direction (force headings, then moment each way) the share of the intact capability a loss keeps.
  const dirs = (c) => [...c.force, c.moment_pos, c.moment_neg];
  const ref = dirs(intact);
  d.tug_ids.forEach((id, i) => {
    const loss = d.losses_by_id ? d.losses_by_id[String(id)] : d.losses[String(i)];
    if (!loss) return;
    const kept = dirs(loss).map((v, k) => (ref[k] > 0 ? v / ref[k] : 1));
    byId[id] = { mean: (100 * kept.reduce((a, b) => a + b, 0)) / kept.length, worst: 100 * Math.min(...kept),
                 closure: loss.closure };
  });
  capability = { byId, worst: d.worst_tug_id, raw: d };
  if (last) renderFleet(last);
  drawCapability();
}

let eventsKey = "";
function renderEvents(events) {
  const key = events.length + ":" + (events.length ? events[events.length - 1].t + events[events.length - 1].message : "");
  if (key === eventsKey) return;
  eventsKey = key;
  $("events").innerHTML = events.slice().reverse().map((e) =>
    `<li class="l${e.level}"><b>${fmt(e.t, 1)} s</b> [${esc(e.kind)}] ${esc(e.message)}</li>`).join("");
}

// Position plot (issue 13 item 2) ---------------------------------------------------------------------------
// The loop's pace (serve --speed): "" at real time, else " (x10 real time)" or " (lockstep)".
function speedText(loop) {
  if (!loop || loop.clock === undefined || (loop.clock === "wall" && loop.speed === 1)) return "";
  return loop.speed === null ? " (lockstep)" : ` (\u00d7${loop.speed} real time)`;
}

// Compass headings (x east, y north; clockwise from north), the math angle psi in the tooltip.
function trackText(s) {
  const x = s.cross_track_m;
  const side = Math.abs(x) < 0.0005 ? "on the line" : x > 0 ? "left" : "right";
  return `cross-track ${fmt(Math.abs(x), 3)} m ${side}, along-track ${fmt(s.along_track_m, 2)} m`;
}
function poseText(p) { return `x ${fmt(p[0])} m, y ${fmt(p[1])} m, heading ${compassText(p[2])}`; }
function psiTitle(psi) { return `ψ = ${fmt(mathDeg(psi), 1)}° (math angle: counter-clockwise from +x, east)`; }
const plot = new PositionPlot($("map"), {
  scaleLabel: $("plot-scale"), heading: $("plot-hdg"), cursor: $("plot-cursor"),
  modeButtons: { fit: $("plot-fit"), follow: $("plot-follow") },
});
$("plot-fit").addEventListener("click", () => plot.setMode("fit"));
$("plot-follow").addEventListener("click", () => plot.setMode(plot.mode === "follow" ? "free" : "follow"));
$("plot-centre").addEventListener("click", () => plot.centre());
$("plot-in").addEventListener("click", () => plot.zoom(1.5));
$("plot-out").addEventListener("click", () => plot.zoom(1 / 1.5));
$("plot-clear").addEventListener("click", () => plot.clearTrail());
let planKey = null;
function plotUpdate(s) {
  plot.update(s);
  // The planned path: fetched once per plan (GET /api/plan samples it; the stream carries only its ends).
  const key = s.plan ? JSON.stringify([s.plan.start, s.plan.goal, s.plan.duration_s]) : "";
  if (key !== planKey) { planKey = key; plot.setPath(null); if (key) loadPlanPath(key); }
  $("plot-symbol-note").hidden = !(plot.drawn && plot.drawn.symbol);
  if (!scenarioLoaded && performance.now() - scenarioTried > 5000) loadScenario();
}
async function loadPlanPath(key) {
  const r = await api("GET", "/api/plan", undefined, { quiet: true });
  if (key === planKey && r.ok && r.data && r.data.path) plot.setPath(r.data.path.map((q) => [q[1], q[2]]));
}
let scenarioTried = -Infinity, scenarioLoaded = false;
async function loadScenario() {
  // The workspace limits (where goals may be set) come with the scenario; retried (at most every 5 s) until read,
  // e.g. after signing in to a console bound beyond loopback, where reads need the credential.
  scenarioTried = performance.now();
  const r = await api("GET", "/api/scenario", undefined, { quiet: true });
  if (r.ok && r.data) {
    plot.setWorkspace(r.data.workspace || null); plot.setChart(r.data.area || null, r.data.nogo || []);
    scenarioLoaded = true;
  }
}
function plotKey(e) {
  // View keys of the plot (never in a text field; never a command: only Escape commands, the e-stop).
  const t = e.target;
  if (e.ctrlKey || e.metaKey || e.altKey || (t && (t.isContentEditable || /^(INPUT|TEXTAREA|SELECT)$/.test(t.tagName)))) return false;
  const acts = { r: () => plot.setMode("fit"), f: () => $("plot-follow").click(), c: () => plot.centre(),
                 "+": () => plot.zoom(1.5), "=": () => plot.zoom(1.5), "-": () => plot.zoom(1 / 1.5) };
  const a = acts[e.key];
  if (!a) return false;
  a();
  return true;
}
window.addEventListener("keydown", (e) => { if (plotKey(e)) e.preventDefault(); });

// Viewer and recordings ----------------------------------------------------------------------------------
// The viewer is same-origin (the API serves it at /viewer/), so Escape inside it reaches the e-stop: after every
// load, the iframe's window gets the page's capture-phase key listener.
function hookViewerKeys() {
  const f = $("viewer");
  if (!f || f.tagName !== "IFRAME") return;
  try {
    const w = f.contentWindow;
    if (!w || w.__tugswarmEstop) return;
    w.addEventListener("keydown", onKey, { capture: true });
    w.document.addEventListener("keydown", onKey, { capture: true });
    w.__tugswarmEstop = true;
  } catch (err) {
    // Another origin (an old console with viser on its own port): Escape works only outside the 3D view.
    console.warn("3D view is not same-origin: Escape inside it cannot reach the e-stop", err);
  }
}
// A cookie alone does not open the viewer as this station: each load first asks for a one-time viewer pass
// (a cookie scoped to /viewer, good for 60 s) with the tab's anti-CSRF token; without a session it only watches.
async function viewerPass() {
  if (!me || !csrf()) return;
  await api("POST", "/api/viewer/pass", undefined, { quiet: true });
}
async function setupViewer() {
  const f = $("viewer");
  f.addEventListener("load", hookViewerKeys);
  const r = await api("GET", "/api/viewer", undefined, { quiet: true });
  if (r.ok && r.data.url) {
    viewerUrl = r.data.url;
    await viewerPass();
    f.src = viewerUrl;
    const link = $("viewer-link");
    link.href = viewerUrl;
    link.addEventListener("click", async (e) => {
      e.preventDefault();
      await viewerPass();
      window.open(viewerUrl, "_blank", "noopener");
    });
  } else {
    f.replaceWith(Object.assign(document.createElement("p"), { className: "muted", textContent: "no 3D viewer running (serve --no-viewer)" }));
  }
}
async function reloadViewer() {
  // The viewer's websocket carries the cookies of its load: after a sign-in or sign-out it connects again.
  const f = $("viewer");
  if (!viewerUrl || !f || f.tagName !== "IFRAME") return;
  await viewerPass();
  try { f.contentWindow.location.replace(viewerUrl); } catch (_) { f.src = viewerUrl; }
}

async function refreshRecordings() {
  const r = await api("GET", "/api/recordings", undefined, { quiet: true });
  if (!r.ok) { say($("rec-msg"), `recordings: ${r.error}`, false); return; }
  $("recordings").tBodies[0].innerHTML = r.data.map((x) => `<tr data-rec="${esc(x.name)}">
    <td data-label="name" class="recname">${esc(x.name)}</td><td data-label="scenario">${esc(x.scenario || "—")}</td><td data-label="duration (s)">${fmt(x.duration_s, 1)}</td><td data-label="size (MB)">${fmt(x.size_bytes / 1e6, 2)}</td>
    <td data-label="state">${x.recording_now ? "recording" : x.damaged ? "damaged" : "ok"}</td>
    <td class="actions"><button type="button" data-act="download">Download</button> <button type="button" data-act="replay">Replay</button>
        <button type="button" data-act="delete" ${x.recording_now ? "disabled" : ""}>Delete</button></td></tr>`).join("");
}
$("rec-refresh").addEventListener("click", refreshRecordings);
$("recordings").addEventListener("click", async (e) => {
  const b = e.target.closest("button[data-act]");
  if (!b) return;
  const name = b.closest("tr").dataset.rec, path = `/api/recordings/${encodeURIComponent(name)}`;
  if (b.dataset.act === "download") {
    const r = await fetch(path, { credentials: "same-origin" });
    if (!r.ok) { say($("rec-msg"), `download failed: HTTP ${r.status}`, false); return; }
    const a = Object.assign(document.createElement("a"), { href: URL.createObjectURL(await r.blob()), download: name });
    a.click();
    URL.revokeObjectURL(a.href);
  } else if (b.dataset.act === "replay") {
    const r = await api("POST", `/api/replay/${encodeURIComponent(name)}`);
    say($("rec-msg"), r.ok ? `${name} loaded in the 3D view` : `replay refused: ${r.error}`, r.ok);
    refreshReplay();
  } else if (b.dataset.act === "delete") {
    if (!confirm(`Delete ${name}?`)) return;
    const r = await api("DELETE", path);
    say($("rec-msg"), r.ok ? `${name} deleted` : `delete refused: ${r.error}`, r.ok);
    refreshRecordings();
  }
});

// Dashboard completeness (issue 13 item 5) ------------------------------------------------------------------
// Gains: the fields show the loop's gains until the operator edits one; Apply sends them (POST /api/gains).
let gainsDirty = false;
const gainIds = ["gain-kp", "gain-kr", "gain-g0", "gain-g1", "gain-g2"];
for (const id of gainIds) $(id).addEventListener("input", () => { gainsDirty = true; });
function opsRender(s) {
  const g = s.gains;
  if (g && !gainsDirty && !gainIds.includes(document.activeElement && document.activeElement.id)) {
    const v = [g.kp, g.kr, ...(g.gamma || [])];
    gainIds.forEach((id, i) => { if (v[i] !== undefined) $(id).value = String(+v[i].toPrecision(6)); });
  }
  $("sim-reset").disabled = s.plant !== "sim";
  $("sim-reset").title = s.plant === "sim" ? "Back to the scenario's start (t = 0, a new recording file); refused while the e-stop is latched"
    : "reset is only for the simulated plant";
  const ids = s.tugs.map((t) => `${t.id}:${t.name || ""}`).join(",");
  const sel = $("tug-pick");
  if (sel.dataset.ids !== ids) {
    const keep = sel.value;
    sel.innerHTML = `<option value="">new</option>` + s.tugs.map((t) => `<option value="${t.id}">${t.id}${t.name ? ` ${esc(t.name)}` : ""}</option>`).join("");
    sel.value = s.tugs.some((t) => String(t.id) === keep) ? keep : "";
    sel.dataset.ids = ids;
    tugPicked();
  }
}
$("gains-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const num = (id) => Number($(id).value);
  const body = { kp: num("gain-kp"), kr: num("gain-kr"), gamma: [num("gain-g0"), num("gain-g1"), num("gain-g2")] };
  const big = gainJumps(body, last && last.gains);
  if (big.length && !confirm(`${big.join("; ")}. A gain far from the one in effect can make the thrust chatter `
                             + "at the limits or the barge respond sluggishly. Apply these gains?")) return;
  const r = await api("POST", "/api/gains", body);
  if (r.ok) { gainsDirty = false; say($("ops-msg"), `gains set: kp ${r.data.kp}, kr ${r.data.kr}, γ [${r.data.gamma.join(", ")}]`, true); }
  else say($("ops-msg"), `gains refused: ${r.error}`, false);
});

// Gains more than 10 times (or under a tenth of) the ones in effect ask for confirmation first (issue 22 item 3;
// the console also keeps a warning while a gain is that far from the scenario's).
function gainJumps(b, g) {
  if (!g) return [];
  const pairs = [["kp", b.kp, g.kp], ["kr", b.kr, g.kr], ...b.gamma.map((v, i) => [`γ${"xyψ"[i]}`, v, (g.gamma || [])[i]])];
  return pairs.filter(([, v, v0]) => v0 > 0 && Number.isFinite(v) && (v > 10 * v0 || v < v0 / 10))
    .map(([n, v, v0]) => `${n} ${v} is ${v > v0 ? `${+(v / v0).toFixed(1)} times` : `1/${+(v0 / v).toFixed(1)} of`} the ${n} in effect (${+v0.toPrecision(4)})`);
}

// Tugs: pick one to move (fields filled with its contact) or remove; "new" adds one.
function tugPicked() {
  const id = $("tug-pick").value, t = last && last.tugs.find((x) => String(x.id) === id);
  $("tug-move").disabled = $("tug-remove").disabled = !t;
  if (t) { $("tug-theta").value = fmt(t.theta_deg, 1); $("tug-alpha").value = fmt(t.alpha_deg, 1); $("tug-umax").value = String(t.u_max); }
}
$("tug-pick").addEventListener("change", tugPicked);
function tugBody() {
  const b = { theta_deg: Number($("tug-theta").value), u_max: Number($("tug-umax").value), force: $("tug-force").checked };
  if ($("tug-alpha").value.trim() !== "") b.alpha_deg = Number($("tug-alpha").value);
  return b;
}
// *force* is for one change: it unticks once a change has been sent with it (issue 22 item 4).
function forceUsed() { $("tug-force").checked = false; }
$("tug-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  if ($("tug-theta").value.trim() === "") { say($("ops-msg"), "add tug: give the contact angle θ", false); return; }
  const body = tugBody();
  if (body.force) forceUsed();
  const r = await api("POST", "/api/tugs", body);
  say($("ops-msg"), r.ok ? `tug ${r.data.id} added at θ ${fmt(r.data.theta_deg, 1)}°` : `add tug refused: ${r.error}`, r.ok);
});
$("tug-move").addEventListener("click", async () => {
  const id = $("tug-pick").value, body = tugBody();
  if (body.force) forceUsed();
  const r = await api("PUT", `/api/tugs/${id}`, body);
  say($("ops-msg"), r.ok ? `tug ${id} moved to θ ${fmt(r.data.theta_deg, 1)}°` : `move tug ${id} refused: ${r.error}`, r.ok);
});
function removeQuestion(id, force) {
  // The capability data says what the others keep without this tug: a removal that breaks closure says so.
  const cap = capability && capability.byId[id];
  if (!cap) return `Remove tug ${id} from the layout?`;
  if (cap.closure) return `Remove tug ${id} from the layout? The others keep force closure (${fmt(cap.worst, 0)} % in the weakest direction).`;
  return `Remove tug ${id} from the layout? WITHOUT IT THE OTHERS HAVE NO FORCE CLOSURE: they cannot hold the barge `
    + "against every disturbance. " + (force ? "force is ticked: it will be removed anyway." : "It will be refused unless force is ticked.");
}
$("tug-remove").addEventListener("click", async () => {
  const id = $("tug-pick").value, force = $("tug-force").checked;
  if (!confirm(removeQuestion(id, force))) return;
  if (force) forceUsed();
  const r = await api("DELETE", `/api/tugs/${id}${force ? "?force=true" : ""}`);
  say($("ops-msg"), r.ok ? `tug ${id} removed` : `remove tug ${id} refused: ${r.error}`, r.ok);
});
$("sim-reset").addEventListener("click", async () => {
  if (!confirm("Reset the simulation to the scenario's start? The present recording ends; a new one starts.")) return;
  const r = await api("POST", "/api/sim/reset");
  say($("ops-msg"), r.ok ? "simulation reset to the scenario's start" : `reset refused: ${r.error}`, r.ok);
  if (r.ok) plot.clearTrail();
});

// Capability polar: per body-frame direction the largest force at zero moment, intact and with each tug lost.
const LOSS_COLORS = ["#58a6ff", "#f778ba", "#d29922", "#a371f7", "#56d4dd", "#ff7b72", "#e3b341", "#8b949e"];
function drawCapability() {
  const c = $("cap-polar"), d = capability && capability.raw;
  const dpr = window.devicePixelRatio || 1, w = c.clientWidth, h = c.clientHeight || 260;
  if (!w) return;
  if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) { c.width = Math.round(w * dpr); c.height = Math.round(h * dpr); }
  const g = c.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  if (!d) return;
  const curves = [{ label: "intact", color: "#3fb950", curve: d.intact, width: 2.5, dash: [] }];
  (d.tug_ids || []).forEach((id, i) => {
    const loss = d.losses_by_id ? d.losses_by_id[String(id)] : d.losses[String(i)];
    if (loss) curves.push({ label: `tug ${id} lost`, color: LOSS_COLORS[i % LOSS_COLORS.length], curve: loss,
                            width: id === d.worst_tug_id ? 2 : 1.2, dash: [5, 3], worst: id === d.worst_tug_id });
  });
  const fmax = Math.max(1e-9, ...curves.flatMap((x) => x.curve.force));
  const R = Math.min(w / 2 - 34, h / 2 - 18), ox = w / 2, oy = h / 2;
  // Bow up, port left (body y): a direction h (deg, counter-clockwise from the bow) at screen angle h from up.
  const pt = (hd, f) => { const a = (hd * Math.PI) / 180; return [ox - Math.sin(a) * R * f / fmax, oy - Math.cos(a) * R * f / fmax]; };
  const ring = Math.pow(10, Math.floor(Math.log10(fmax))), step = fmax / ring > 5 ? 2 * ring : fmax / ring > 2 ? ring : ring / 2;
  g.strokeStyle = "#2a3846"; g.fillStyle = "#8b9bab"; g.font = "10px system-ui"; g.lineWidth = 1;
  for (let f = step; f <= fmax * 1.0001; f += step) {
    g.beginPath(); g.arc(ox, oy, (R * f) / fmax, 0, 2 * Math.PI); g.stroke();
    g.fillText(`${+f.toPrecision(3)} N`, ox + 3, oy - (R * f) / fmax - 2);
  }
  for (const [hd, t] of [[0, "bow"], [90, "port"], [180, "stern"], [270, "stbd"]]) {
    const [x, y] = pt(hd, fmax * 1.08);
    g.beginPath(); g.moveTo(ox, oy); g.lineTo(...pt(hd, fmax)); g.stroke();
    g.textAlign = "center"; g.textBaseline = "middle"; g.fillText(t, x, y); g.textAlign = "left"; g.textBaseline = "alphabetic";
  }
  for (const cv of curves.slice(1).concat(curves.slice(0, 1))) { // intact on top
    const hs = cv.curve.headings_deg, fs = cv.curve.force;
    g.strokeStyle = cv.color; g.lineWidth = cv.width; g.setLineDash(cv.dash); g.beginPath();
    hs.forEach((hd, k) => { const [x, y] = pt(hd, fs[k]); if (k) g.lineTo(x, y); else g.moveTo(x, y); });
    g.closePath(); g.stroke(); g.setLineDash([]);
  }
  const m = (cv) => `moment +${fmt(cv.curve.moment_pos, 1)} / −${fmt(cv.curve.moment_neg, 1)} N m`;
  $("cap-legend").innerHTML = curves.map((cv) => `<span title="${esc(m(cv))}; weakest direction ${fmt(cv.curve.min_force, 1)} N${cv.curve.closure ? "" : "; no force closure"}">` +
    `<i class="sw" style="border-top: ${cv.width}px ${cv.dash.length ? "dashed" : "solid"} ${cv.color}"></i>${esc(cv.label)}` +
    `${cv.worst ? " (worst)" : ""}${cv.curve.closure ? "" : " <b class=\"no\">no closure</b>"}: min ${fmt(cv.curve.min_force, 1)} N, ${esc(m(cv))}</span>`).join("");
}
window.addEventListener("resize", drawCapability);

// Replay indicator: the embedded 3D view may show a recording while the status is live.
async function refreshReplay() {
  const r = await api("GET", "/api/replay", undefined, { quiet: true });
  const name = r.ok && r.data ? r.data.replaying : null;
  $("replay-state").hidden = !name;
  $("replay-name").textContent = name || "";
  document.body.classList.toggle("replaying", !!name);
}
$("replay-live").addEventListener("click", async () => {
  const r = await api("DELETE", "/api/replay");
  if (!r.ok) say($("rec-msg"), `back to live refused: ${r.error}`, false);
  refreshReplay();
});
setInterval(refreshReplay, 2000);

// Keyboard map: ? opens and closes it (never while typing in a field).
function keymap(show) {
  const k = $("keymap");
  k.hidden = show === undefined ? !k.hidden : !show;
  if (!k.hidden) $("keymap-close").focus();
}
$("keys-open").addEventListener("click", () => keymap(true));
$("keymap-close").addEventListener("click", () => keymap(false));
$("keymap").addEventListener("click", (e) => { if (e.target === $("keymap")) keymap(false); });
window.addEventListener("keydown", (e) => {
  const t = e.target;
  if (t && (t.isContentEditable || /^(INPUT|TEXTAREA|SELECT)$/.test(t.tagName))) return;
  if (e.key === "?") { e.preventDefault(); keymap(); }
});

// Offline: every number greyed (CSS body.offline), a banner saying since when the data is old.
let offlineSince = null;
function offlineChanged(ok) {
  if (ok) { if (offlineSince !== null) { offlineSince = null; $("offline-banner").hidden = true; backOnline(); } return; }
  if (offlineSince === null) {
    offlineSince = new Date();
    $("offline-banner").textContent = `DISCONNECTED: the numbers below are the last received, at ${offlineSince.toLocaleTimeString()}`
      + (last ? ` (sim time ${fmt(last.t, 1)} s)` : "") + "; reconnecting…";
  }
  $("offline-banner").hidden = false;
}

// Back after an outage (e.g. the console restarted): the session, kept by the console across a restart, is
// checked again (signed in again by itself, or told to sign in), and the viewer reconnects with a fresh pass.
async function backOnline() {
  const wasMe = me;
  const ok = await checkSession();
  if (!ok && wasMe) setSignedIn(null, "the console restarted without this session: sign in again");
  reloadViewer();
  refreshRecordings();
}

onFrame(() => { drawCharts(); plot.drawIfDirty(); });   // in the frames something asked for (frame.js)
// The viewer after the session check: its websocket then carries the cookie at once (no reload needed).
checkSession().finally(setupViewer);
refreshRecordings();
refreshReplay();
setInterval(refreshRecordings, 10000);
initAlarms(api);
initFleet({ api, say, compassText, mathDeg, me: () => me, capability: () => capability });
initRoute({ api, say, plot, state: () => last });
initCharts(api, { history: (h) => plot.loadTrail(h.t, h.pose) });
connect();
