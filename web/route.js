// Route panel (issue 21): draw a route on the position plot (a click adds a waypoint, a drag moves one), edit it
// in the table (x, y, compass heading, speed, hold), save it to a file and load one (the body of POST /api/route,
// as `tugswarm ctl route load FILE.json` takes it), let the planner find one around the no-go zones, send it
// (checked whole by the console: a refusal names the leg), and follow, pause, resume, skip or abort it.
// app.js gives it its API call, message line, plot and state (initRoute); headings convert as plot.js does.

import { compassDeg, psiDegFromCompass } from "./plot.js";

const $ = (id) => document.getElementById(id);
let deps = null;
let draft = [];       // [{x, y, hdg, speed, hold}] (hdg: compass degrees; speed, hold: numbers or null)
let drawing = false;

const compassOfPsiDeg = (deg) => compassDeg((deg * Math.PI) / 180);
const round = (v, d = 2) => Math.round(v * 10 ** d) / 10 ** d;

export function initRoute(d) {
  deps = d;
  d.plot.onClick = (x, y) => { if (drawing) add(x, y); };
  d.plot.onDraftMove = (i, x, y) => { if (draft[i]) { draft[i].x = round(x); draft[i].y = round(y); render(); } };
  $("route-save").addEventListener("click", save);
  $("route-load").addEventListener("click", () => $("route-file").click());
  $("route-file").addEventListener("change", load);
  $("route-draw").addEventListener("click", () => setDrawing(!drawing));
  $("route-clear").addEventListener("click", () => { draft = []; render(); say("", ""); });
  $("route-send").addEventListener("click", send);
  $("route-plan").addEventListener("click", planAround);
  for (const [id, method, path] of [["route-pause", "POST", "/api/route/pause"], ["route-resume", "POST", "/api/route/resume"],
                                    ["route-skip", "POST", "/api/route/skip"], ["route-abort", "DELETE", "/api/route"]]) {
    $(id).addEventListener("click", async () => {
      const r = await deps.api(method, path);
      say(r.ok ? `route ${r.data.state}` : `refused: ${r.error}`, r.ok);
    });
  }
  $("route-wps").tBodies[0].addEventListener("change", onEdit);
  $("route-wps").tBodies[0].addEventListener("click", (e) => {
    const b = e.target.closest("button[data-del]");
    if (b) { draft.splice(Number(b.dataset.del), 1); render(); }
  });
}

function say(text, kind) { deps.say($("route-msg"), text, kind); }

function setDrawing(on) {
  drawing = on;
  $("route-draw").setAttribute("aria-pressed", String(on));
  $("route-draw").textContent = on ? "Drawing: click the plot (again here to stop)" : "Draw on the plot";
  if (on) $("route-box").open = true;
}

// A waypoint where the plot was clicked, heading along the leg to it (the course made good).
function add(x, y) {
  const prev = draft.length ? draft[draft.length - 1] : (deps.state() ? { x: deps.state().pose[0], y: deps.state().pose[1] } : { x: 0, y: 0 });
  const course = Math.hypot(x - prev.x, y - prev.y) > 1e-6 ? compassDeg(Math.atan2(y - prev.y, x - prev.x)) : 0;
  draft.push({ x: round(x), y: round(y), hdg: round(course, 1), speed: null, hold: null });
  render();
}

function onEdit(e) {
  const el = e.target;
  const i = Number(el.dataset.i), k = el.dataset.k;
  if (!draft[i] || !k) return;
  const v = el.value.trim() === "" ? null : Number(el.value);
  if (v !== null && !Number.isFinite(v)) { say(`waypoint ${i + 1} ${k}: not a number`, false); return; }
  draft[i][k] = (k === "x" || k === "y" || k === "hdg") && v === null ? 0 : v;
  render();
}

function render() {
  const num = (i, k, v, step) => `<input data-i="${i}" data-k="${k}" type="number" step="${step}" value="${v === null ? "" : v}" size="5">`;
  $("route-wps").tBodies[0].innerHTML = draft.map((w, i) => `<tr><td>${i + 1}</td><td>${num(i, "x", w.x, "any")}</td>
    <td>${num(i, "y", w.y, "any")}</td><td>${num(i, "hdg", w.hdg, "any")}</td><td>${num(i, "speed", w.speed, "any")}</td>
    <td>${num(i, "hold", w.hold, "any")}</td><td><button type="button" data-del="${i}" title="Remove waypoint ${i + 1}">✕</button></td></tr>`).join("");
  deps.plot.setDraft(draft.map((w) => [w.x, w.y]));
  $("route-send").disabled = !draft.length;
  $("route-save").disabled = !draft.length;
  $("route-plan").disabled = !draft.length;
}

function body() {
  return { name: "dashboard", waypoints: draft.map((w) => Object.assign({ x: w.x, y: w.y, psi_deg: psiDegFromCompass(w.hdg) },
    w.speed ? { speed_mps: w.speed } : {}, w.hold ? { hold_s: w.hold } : {})) };
}

// The draft as a file: the body POST /api/route takes (psi_deg math angles, like the API and `ctl route load`).
function save() {
  if (!draft.length) return;
  const url = URL.createObjectURL(new Blob([JSON.stringify(body(), null, 2) + "\n"], { type: "application/json" }));
  const a = document.createElement("a");
  a.href = url; a.download = "route.json";
  document.body.append(a); a.click(); a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
  say(`saved ${draft.length} waypoints to route.json`, true);
}

async function load(e) {
  const f = e.target.files && e.target.files[0];
  e.target.value = "";            // the same file may be loaded again
  if (!f) return;
  let wps;
  try {
    const j = JSON.parse(await f.text());
    wps = Array.isArray(j) ? j : j && j.waypoints;
    if (!Array.isArray(wps) || !wps.length) throw new Error("no waypoints: expected {\"waypoints\": [{x, y, psi_deg}, ...]}");
    wps = wps.map((w, i) => {
      for (const k of ["x", "y"]) if (!Number.isFinite(w && w[k])) throw new Error(`waypoints[${i}].${k}: a number is needed`);
      for (const k of ["psi_deg", "speed_mps", "hold_s"]) {
        if (w[k] !== undefined && w[k] !== null && !Number.isFinite(w[k])) throw new Error(`waypoints[${i}].${k}: not a number`);
      }
      return { x: round(w.x), y: round(w.y), hdg: round(compassOfPsiDeg(w.psi_deg || 0), 1), speed: w.speed_mps || null, hold: w.hold_s || null };
    });
  } catch (err) {
    say(`${f.name}: ${err.message}`, false);   // the draft is kept as it was
    return;
  }
  draft = wps;
  $("route-box").open = true;
  render();
  say(`loaded ${draft.length} waypoints from ${f.name}; check and send`, true);
}

async function send() {
  if (!draft.length) return;
  const r = await deps.api("POST", "/api/route", body());
  if (!r.ok) { say(`refused: ${r.error}`, false); return; }   // the console names the first failing leg
  say(`route of ${r.data.legs.length} legs under way: ${r.data.legs.reduce((a, g) => a + g.length_m, 0).toFixed(1)} m, eta ${Math.round(r.data.eta_s)} s`, true);
  draft = [];
  setDrawing(false);
  render();
}

// The planner's way to the last waypoint around the zones replaces the draft (nothing moves until it is sent).
async function planAround() {
  const last = draft[draft.length - 1];
  if (!last) return;
  const r = await deps.api("POST", "/api/route/plan", { to: { x: last.x, y: last.y, psi_deg: psiDegFromCompass(last.hdg) } });
  if (!r.ok) { say(`no way: ${r.error}`, false); return; }
  draft = r.data.waypoints.map((w) => ({ x: round(w.x), y: round(w.y), hdg: round(compassOfPsiDeg(w.psi_deg), 1), speed: null, hold: null }));
  say(`planned around ${r.data.zones.length} zone(s): ${r.data.waypoints.length} waypoints, ${r.data.length_m.toFixed(1)} m; check and send`, true);
  render();
}

// The route under way, from the stream (state.route).
export function renderRoute(s) {
  const r = s && s.route;
  const el = $("route-status");
  if (!r || !r.state) { el.textContent = ""; return; }
  el.textContent = r.state === "done" || r.state === "aborted" ? `(${r.name}: ${r.state})`
    : `(${r.name}: ${r.state}, leg ${r.leg}/${r.legs.length}, ${r.distance_to_go_m.toFixed(1)} m to go, eta ${Math.round(r.eta_s)} s)`;
}
