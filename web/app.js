// Tugswarm operator dashboard: live state over /api/stream (server-sent events), commands over the REST API.
import { StripChart } from "./chart.js";

const $ = (id) => document.getElementById(id);
const deg = (r) => (r * 180) / Math.PI;
const fmt = (v, d = 2) => (Number.isFinite(v) ? v.toFixed(d) : "—");
const esc = (s) => String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);

let token = localStorage.getItem("tugswarm-token") || "";
let last = null; // latest state
let capability = null; // {byId: {id: percent kept}}
let layoutKey = "";

// Sign-in -----------------------------------------------------------------------------------------------
function setSignedIn(ok, text) {
  $("signin-state").textContent = text;
  $("signin-state").className = ok ? "yes" : "muted";
}
$("token").value = token;
$("signin").addEventListener("submit", async (e) => {
  e.preventDefault();
  token = $("token").value.trim();
  localStorage.setItem("tugswarm-token", token);
  await checkToken();
  connect();
});

async function checkToken() {
  if (!token) { setSignedIn(false, "signed out"); return false; }
  const r = await api("GET", "/api/session", undefined, { quiet: true });
  const ok = r.ok;
  setSignedIn(ok, ok ? "signed in" : "wrong token");
  return ok;
}

async function api(method, path, body, { quiet = false } = {}) {
  const headers = {};
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  let r;
  try {
    r = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (err) {
    return { ok: false, status: 0, error: "the console is not reachable" };
  }
  let data = null;
  try { data = await r.json(); } catch (_) { data = null; }
  const error = !r.ok ? (data && data.error) || `HTTP ${r.status}` : null;
  if (r.status === 401 && !quiet) setSignedIn(false, "sign in with the token to command");
  return { ok: r.ok, status: r.status, data, error };
}

function say(el, text, ok) {
  el.textContent = text;
  el.className = "msg " + (ok ? "ok" : "error");
}

// Commands ------------------------------------------------------------------------------------------------
$("goal-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const body = { x: Number($("goal-x").value), y: Number($("goal-y").value),
                 psi_deg: Number($("goal-psi").value || 0), regulate: $("goal-regulate").checked };
  const r = await api("POST", "/api/goal", body);
  if (r.ok) {
    const p = r.data;
    say($("goal-msg"), p.regulate ? `regulating at (${body.x} m, ${body.y} m, ${body.psi_deg} deg)`
      : `planned: ${fmt(p.duration_s, 1)} s at V = ${fmt(p.velocity[0], 2)} m/s` + (p.slowed ? " (slowed for capability)" : ""), true);
  } else say($("goal-msg"), `refused: ${r.error}`, false);
});
$("hold").addEventListener("click", async () => {
  const r = await api("POST", "/api/hold");
  say($("goal-msg"), r.ok ? "holding the current pose" : `refused: ${r.error}`, r.ok);
});
async function estop() {
  const r = await api("POST", "/api/estop");
  say($("goal-msg"), r.ok ? "E-STOP: all thrust zero until reset" : `E-STOP failed: ${r.error}`, r.ok);
}
$("estop").addEventListener("click", estop);
document.addEventListener("keydown", (e) => { if (e.key === "Escape") { e.preventDefault(); estop(); } });
$("estop-reset").addEventListener("click", async () => {
  const r = await api("POST", "/api/estop/reset");
  say($("goal-msg"), r.ok ? "e-stop released: holding position" : `refused: ${r.error}`, r.ok);
});

// Live state ------------------------------------------------------------------------------------------------
const wrenchChart = new StripChart($("chart-wrench"), [
  { label: "Fx cmd", color: "#58a6ff" }, { label: "Fx alloc", color: "#58a6ff", dash: true },
  { label: "Fy cmd", color: "#3fb950" }, { label: "Fy alloc", color: "#3fb950", dash: true },
  { label: "Mz cmd", color: "#d29922" }, { label: "Mz alloc", color: "#d29922", dash: true },
], { unit: "N, N m" });
const dragChart = new StripChart($("chart-drag"), [
  { label: "Xu", color: "#58a6ff" }, { label: "Yv", color: "#3fb950" }, { label: "Nr", color: "#d29922" },
], { unit: "N s/m, N m s" });

let es = null;
let lastMessage = 0;
function connect() {
  if (es) es.close();
  const q = token ? `&token=${encodeURIComponent(token)}` : "";
  es = new EventSource(`/api/stream?hz=10${q}`);
  es.onmessage = (ev) => {
    lastMessage = performance.now();
    setConn(true);
    render(JSON.parse(ev.data));
  };
  es.onerror = () => setConn(false); // EventSource reconnects by itself (retry: 1000)
}
function setConn(ok) {
  const b = $("conn");
  b.textContent = ok ? "live" : "disconnected: reconnecting…";
  b.className = "badge " + (ok ? "ok" : "bad");
  document.body.classList.toggle("offline", !ok);
}
setInterval(() => { if (performance.now() - lastMessage > 2500) setConn(false); }, 1000);

function render(s) {
  last = s;
  $("mode").textContent = `mode ${s.mode}`;
  $("mode").className = "badge " + (s.estop ? "bad" : s.mode === "track" ? "ok" : "");
  $("alarms").textContent = s.alarms.join(" · ");
  const st = [
    ["time", `${fmt(s.t, 1)} s`],
    ["pose", `x ${fmt(s.pose[0])} m, y ${fmt(s.pose[1])} m, ψ ${fmt(deg(s.pose[2]), 1)} deg`],
    ["desired", `x ${fmt(s.pose_desired[0])} m, y ${fmt(s.pose_desired[1])} m, ψ ${fmt(deg(s.pose_desired[2]), 1)} deg`],
    ["goal", s.goal ? `x ${fmt(s.goal[0])} m, y ${fmt(s.goal[1])} m, ψ ${fmt(deg(s.goal[2]), 1)} deg` : "—"],
    ["velocity", `u ${fmt(s.velocity[0], 3)} m/s, v ${fmt(s.velocity[1], 3)} m/s, r ${fmt(deg(s.velocity[2]), 2)} deg/s`],
    ["force closure", s.closure.ok ? `yes (margin ${fmt(s.closure.margin, 3)})` : "NO"],
    ["drag estimate", `Xu ${fmt(s.drag_estimate[0], 3)} N s/m, Yv ${fmt(s.drag_estimate[1], 3)} N s/m, Nr ${fmt(s.drag_estimate[2], 3)} N m s`],
    ["loop", `${fmt(s.loop.rate_hz, 0)} Hz, tick p50 ${fmt(s.loop.tick_ms_p50, 2)} ms, p99 ${fmt(s.loop.tick_ms_p99, 2)} ms, late ${s.loop.late_ticks}`],
    ["plant", s.plant],
  ];
  $("status").innerHTML = st.map(([k, v]) => `<dt>${esc(k)}</dt><dd>${esc(v)}</dd>`).join("");
  renderFleet(s);
  renderEvents(s.events || []);
  wrenchChart.push(s.t, [s.wrench_command[0], s.wrench_allocated[0], s.wrench_command[1], s.wrench_allocated[1],
                         s.wrench_command[2], s.wrench_allocated[2]]);
  dragChart.push(s.t, s.drag_estimate);
  drawMap(s);
  const key = s.tugs.map((t) => `${t.id}:${t.x.toFixed(4)}:${t.y.toFixed(4)}:${t.alpha_deg.toFixed(2)}:${t.u_max}:${t.available}`).join("|");
  if (key !== layoutKey) { layoutKey = key; refreshCapability(); }
}

async function refreshCapability() {
  const r = await api("GET", "/api/capability", undefined, { quiet: true });
  if (!r.ok) return;
  const d = r.data, intact = d.intact, byId = {};
  // Per direction (force headings, then moment each way) the share of the intact capability a loss keeps.
  const dirs = (c) => [...c.force, c.moment_pos, c.moment_neg];
  const ref = dirs(intact);
  d.tug_ids.forEach((id, i) => {
    const loss = d.losses[String(i)];
    if (!loss) return;
    const kept = dirs(loss).map((v, k) => (ref[k] > 0 ? v / ref[k] : 1));
    byId[id] = { mean: (100 * kept.reduce((a, b) => a + b, 0)) / kept.length, worst: 100 * Math.min(...kept),
                 closure: loss.closure };
  });
  capability = { byId, worst: d.worst_tug_id };
  if (last) renderFleet(last);
}

function renderFleet(s) {
  const rows = s.tugs.map((t) => {
    const frac = t.u_max > 0 ? Math.min(1, t.thrust / t.u_max) : 0;
    const cls = !t.available ? "off" : t.saturated ? "sat" : "";
    const cap = capability && capability.byId[t.id];
    const capText = cap ? `${fmt(cap.mean, 0)} % avg, ${fmt(cap.worst, 0)} % weakest dir.`
      + (cap.closure ? "" : ", closure LOST") + (capability.worst === t.id ? " (worst loss)" : "") : "—";
    return `<tr class="${t.available ? "" : "off"}" data-tug="${t.id}">
      <td>${t.id}</td><td>${esc(t.link)}</td><td>${t.armed === undefined ? "—" : t.armed ? "yes" : "no"}</td>
      <td>${fmt(t.theta_deg, 1)}</td><td>${fmt(t.alpha_deg, 1)}</td>
      <td><span class="bar ${cls}"><i style="width:${(100 * frac).toFixed(1)}%"></i></span> ${fmt(t.thrust, 2)} / ${fmt(t.u_max, 1)}</td>
      <td class="${t.saturated ? "no" : ""}">${t.saturated ? "SAT" : "—"}</td>
      <td class="${t.available ? "yes" : "no"}">${t.available ? "yes" : "no"}</td>
      <td>${esc(capText)}</td>
      <td><button type="button" data-toggle="${t.id}" data-enabled="${t.enabled}">${t.enabled ? "Disable" : "Enable"}</button></td></tr>`;
  });
  $("fleet").tBodies[0].innerHTML = rows.join("");
}
$("fleet").addEventListener("click", async (e) => {
  const b = e.target.closest("button[data-toggle]");
  if (!b) return;
  const id = b.dataset.toggle, enable = b.dataset.enabled !== "true";
  const r = await api("PUT", `/api/tugs/${id}`, { enabled: enable });
  say($("fleet-msg"), r.ok ? `tug ${id} ${enable ? "enabled" : "disabled"}` : `refused: ${r.error}`, r.ok);
});

let eventsKey = "";
function renderEvents(events) {
  const key = events.length + ":" + (events.length ? events[events.length - 1].t + events[events.length - 1].message : "");
  if (key === eventsKey) return;
  eventsKey = key;
  $("events").innerHTML = events.slice().reverse().map((e) =>
    `<li class="l${e.level}"><b>${fmt(e.t, 1)} s</b> [${esc(e.kind)}] ${esc(e.message)}</li>`).join("");
}

function drawMap(s) {
  const c = $("map"), dpr = window.devicePixelRatio || 1;
  const w = c.clientWidth, h = c.clientHeight;
  if (c.width !== Math.round(w * dpr)) { c.width = Math.round(w * dpr); c.height = Math.round(h * dpr); }
  const g = c.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const pts = [[s.pose[0], s.pose[1]], [s.pose_desired[0], s.pose_desired[1]]];
  if (s.goal) pts.push([s.goal[0], s.goal[1]]);
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  const span = Math.max(4, Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys)) * 1.3;
  const cx = (Math.max(...xs) + Math.min(...xs)) / 2, cy = (Math.max(...ys) + Math.min(...ys)) / 2;
  const k = Math.min(w, h) / span;
  const P = (x, y) => [w / 2 + (x - cx) * k, h / 2 - (y - cy) * k];
  g.fillStyle = "#8b9bab"; g.font = "11px system-ui";
  g.fillText(`top view, ${span.toFixed(1)} m across`, 6, 12);
  if (s.goal) { const [gx, gy] = P(s.goal[0], s.goal[1]); g.strokeStyle = "#3fb950"; g.beginPath(); g.arc(gx, gy, 6, 0, 7); g.stroke(); }
  const [dx, dy] = P(s.pose_desired[0], s.pose_desired[1]);
  g.fillStyle = "#d29922"; g.fillRect(dx - 2, dy - 2, 4, 4);
  const c0 = Math.cos(s.pose[2]), s0 = Math.sin(s.pose[2]);
  const world = (bx, by) => P(s.pose[0] + c0 * bx - s0 * by, s.pose[1] + s0 * bx + c0 * by);
  const hull = s.hull || [];
  const scale = Math.max(1, 8 / (k * Math.max(...hull.map((p) => Math.hypot(p[0], p[1])), 0.1)));
  g.strokeStyle = "#e3b341"; g.lineWidth = 2; g.beginPath();
  hull.forEach((p, i) => { const [x, y] = world(p[0] * scale, p[1] * scale); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
  g.closePath(); g.stroke();
}

// Viewer and recordings ----------------------------------------------------------------------------------
async function setupViewer() {
  const r = await api("GET", "/api/viewer", undefined, { quiet: true });
  if (r.ok && r.data.url) {
    $("viewer").src = r.data.url;
    $("viewer-link").href = r.data.url;
  } else {
    $("viewer").replaceWith(Object.assign(document.createElement("p"), { className: "muted", textContent: "no 3D viewer running (serve --no-viewer)" }));
  }
}

async function refreshRecordings() {
  const r = await api("GET", "/api/recordings", undefined, { quiet: true });
  if (!r.ok) { say($("rec-msg"), `recordings: ${r.error}`, false); return; }
  $("recordings").tBodies[0].innerHTML = r.data.map((x) => `<tr data-rec="${esc(x.name)}">
    <td>${esc(x.name)}</td><td>${esc(x.scenario || "—")}</td><td>${fmt(x.duration_s, 1)}</td><td>${fmt(x.size_bytes / 1e6, 2)}</td>
    <td>${x.recording_now ? "recording" : x.damaged ? "damaged" : "ok"}</td>
    <td><button type="button" data-act="download">Download</button> <button type="button" data-act="replay">Replay</button>
        <button type="button" data-act="delete" ${x.recording_now ? "disabled" : ""}>Delete</button></td></tr>`).join("");
}
$("rec-refresh").addEventListener("click", refreshRecordings);
$("recordings").addEventListener("click", async (e) => {
  const b = e.target.closest("button[data-act]");
  if (!b) return;
  const name = b.closest("tr").dataset.rec, path = `/api/recordings/${encodeURIComponent(name)}`;
  if (b.dataset.act === "download") {
    const r = await fetch(path, { headers: token ? { Authorization: `Bearer ${token}` } : {} });
    if (!r.ok) { say($("rec-msg"), `download failed: HTTP ${r.status}`, false); return; }
    const a = Object.assign(document.createElement("a"), { href: URL.createObjectURL(await r.blob()), download: name });
    a.click();
    URL.revokeObjectURL(a.href);
  } else if (b.dataset.act === "replay") {
    const r = await api("POST", `/api/replay/${encodeURIComponent(name)}`);
    say($("rec-msg"), r.ok ? `${name} loaded in the 3D view` : `replay refused: ${r.error}`, r.ok);
  } else if (b.dataset.act === "delete") {
    if (!confirm(`Delete ${name}?`)) return;
    const r = await api("DELETE", path);
    say($("rec-msg"), r.ok ? `${name} deleted` : `delete refused: ${r.error}`, r.ok);
    refreshRecordings();
  }
});

function frame() { wrenchChart.draw(); dragChart.draw(); requestAnimationFrame(frame); }
requestAnimationFrame(frame);
checkToken();
setupViewer();
refreshRecordings();
setInterval(refreshRecordings, 10000);
connect();
