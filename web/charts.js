// The dashboard's charts (issue 13 item 4): force and moment on their own axes (commanded solid, allocated
// dashed), the drag estimates (N s/m left, N m s right), and one tug's thrust setpoint vs the plant's feedback.
// On open they are filled from the console's history (GET /api/history?seconds=600: 10 minutes at 5 Hz), then
// the live stream continues them; the window (30 s to 10 min) is the operator's choice, kept per browser.
import { StripChart } from "./chart.js";

const $ = (id) => document.getElementById(id);
const WINDOW_KEY = "tugswarm-chart-window";
const C = { x: "#58a6ff", y: "#3fb950", z: "#d29922", fb: "#f778ba", lim: "#8b9bab" };

let charts = null;
let thrustTug = null;      // the tug id the thrust chart shows
let loaded = false;        // history loaded: live points are pushed straight in
const early = [];          // live states that came before the history did

function make() {
  const force = new StripChart($("chart-force"), [
    { label: "Fx commanded", color: C.x, clip: true }, { label: "Fx allocated", color: C.x, dash: true },
    { label: "Fy commanded", color: C.y, clip: true }, { label: "Fy allocated", color: C.y, dash: true },
  ], { axes: [{ unit: "N", minSpan: 2 }] });
  const moment = new StripChart($("chart-moment"), [
    { label: "Mz commanded", color: C.z, clip: true }, { label: "Mz allocated", color: C.z, dash: true },
  ], { axes: [{ unit: "N m", minSpan: 2 }] });
  const drag = new StripChart($("chart-drag"), [
    { label: "Xu (N s/m)", color: C.x }, { label: "Yv (N s/m)", color: C.y }, { label: "Nr (N m s, right)", color: C.z, axis: 1 },
  ], { axes: [{ unit: "N s/m", minSpan: 1 }, { unit: "N m s", minSpan: 0.5 }] });
  const thrust = new StripChart($("chart-thrust"), [
    { label: "setpoint", color: C.x }, { label: "feedback (applied)", color: C.fb, dash: true },
    { label: "u_max", color: C.lim, dash: [2, 3] },
  ], { axes: [{ unit: "N", minSpan: 2 }] });
  return { force, moment, drag, thrust };
}

function rows(s) {
  const wc = s.wrench_command, wa = s.wrench_allocated;
  return { force: [wc[0], wa[0], wc[1], wa[1]], moment: [wc[2], wa[2]], drag: s.drag_estimate };
}

function thrustRow(ids, thrust, feedback, umax) {
  const i = ids.indexOf(thrustTug);
  if (i < 0) return [NaN, NaN, NaN];
  return [thrust[i], feedback ? feedback[i] : NaN, umax];
}

let umaxOf = {};
function pushLive(s) {
  const r = rows(s);
  charts.force.push(s.t, r.force);
  charts.moment.push(s.t, r.moment);
  charts.drag.push(s.t, r.drag);
  const ids = s.tugs.map((t) => t.id);
  s.tugs.forEach((t) => { umaxOf[t.id] = t.u_max; });
  const fb = s.tugs.every((t) => t.thrust_feedback == null) ? null : s.tugs.map((t) => t.thrust_feedback);
  charts.thrust.push(s.t, thrustRow(ids, s.tugs.map((t) => t.thrust), fb, umaxOf[thrustTug]));
  $("thrust-feedback-note").hidden = fb !== null;
}

function setWindow(sec) {
  for (const c of Object.values(charts)) c.setWindow(sec);
  try { localStorage.setItem(WINDOW_KEY, String(sec)); } catch (_) { /* storage disabled */ }
}

let hist = null;
function fillFromHistory() {
  const h = hist;
  if (!h) return;
  const n = h.t.length;
  const f = [], m = [], d = [], th = [];
  for (let k = 0; k < n; k++) {
    const wc = h.wrench_command[k], wa = h.wrench_allocated[k];
    f.push([wc[0], wa[0], wc[1], wa[1]]);
    m.push([wc[2], wa[2]]);
    d.push(h.drag_estimate[k]);
    th.push(thrustRow(h.tug_ids[k], h.thrust[k], h.thrust_feedback[k], umaxOf[thrustTug]));
  }
  charts.force.load(h.t, f);
  charts.moment.load(h.t, m);
  charts.drag.load(h.t, d);
  charts.thrust.load(h.t, th);
}

let api = null;
let onHistory = null;      // told each history loaded (the position plot's trail)
async function loadHistory() {
  loaded = false;
  const r = await api("GET", "/api/history?seconds=600", undefined, { quiet: true });
  if (r.ok) {
    hist = r.data;
    fillFromHistory();
    if (onHistory) onHistory(hist);
  }
  loaded = true;
  for (const s of early.splice(0)) if (s.t > charts.force.lastT) pushLive(s);
  $("charts-history").textContent = r.ok
    ? `history: ${r.data.t.length ? `${((r.data.t.at(-1) - r.data.t[0]) / 60).toFixed(1)} min` : "none yet"} loaded from the console`
    : "history: not available";
}

export function initCharts(apiFn, { history } = {}) {
  api = apiFn;
  onHistory = history || null;
  charts = make();
  let sec = 120;
  try { sec = Number(localStorage.getItem(WINDOW_KEY)) || 120; } catch (_) { /* storage disabled */ }
  $("chart-window").value = String(sec);
  setWindow(Number($("chart-window").value) || 120);
  $("chart-window").addEventListener("change", () => setWindow(Number($("chart-window").value)));
  $("thrust-tug").addEventListener("change", () => {
    thrustTug = Number($("thrust-tug").value);
    loadHistory();               // the chosen tug's past from the history, then live again
  });
  loadHistory();
}

let tugKey = "";
export function pushCharts(s) {
  if (!charts) return;
  const key = s.tugs.map((t) => `${t.id}:${t.name}`).join("|");
  if (key !== tugKey) {      // the tug list changed: the selector follows it, keeping the choice
    tugKey = key;
    const sel = $("thrust-tug");
    if (thrustTug === null || !s.tugs.some((t) => t.id === thrustTug)) thrustTug = s.tugs.length ? s.tugs[0].id : null;
    sel.innerHTML = s.tugs.map((t) => `<option value="${t.id}">${t.id}${t.name ? ` (${t.name})` : ""}</option>`).join("");
    sel.value = String(thrustTug);
  }
  if (!loaded) { early.push(s); return; }
  pushLive(s);
}

export function drawCharts() {
  if (!charts) return;
  for (const c of Object.values(charts)) c.draw();
}
