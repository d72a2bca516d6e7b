// Alarm management on the dashboard (issue 13 item 1): the alarm list and history, acknowledgement and the horn.
//
// The console's alarm book is the one truth (GET /api/alarms; the active list also rides on every streamed state
// as `alarm_list`). This module only shows it: a row per alarm with its wall-clock and mission time, severity,
// source, text and state; "Ack" per row and "Acknowledge all" (POST /api/alarms/ack, any signed-in station: the
// console records who acknowledged); "Reset estimates" on an estimate-at-bound alarm (POST /api/estimates/reset,
// the station in command). The horn is a WebAudio oscillator (no audio file): it sounds while an alarm or warning
// is unacknowledged and not silenced; "Silence horn" quiets it for the alarms present (new ones sound again);
// "mute horn" is per browser (localStorage).

const HORN_KEY = "tugswarm-horn-muted";
const BEEP_PERIOD_MS = 1000;
const $ = (id) => document.getElementById(id);
const esc = (s) => String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
const STATE_TEXT = { active_unacked: "ACTIVE, unack.", active_acked: "active, ack.", cleared_unacked: "cleared, unack.",
                     cleared: "cleared" };

let api = null;          // the dashboard's api(method, path, body, opts)
let list = [];           // the active list (newest first)
let version = null;      // the alarm book's version the history was fetched at
let silencedThrough = 0; // alarms with id <= this do not sound (Silence horn)
let fetching = false;

export function initAlarms(apiFn) {
  api = apiFn;
  $("horn-mute").checked = hornMuted();
  $("horn-mute").addEventListener("change", () => {
    try { localStorage.setItem(HORN_KEY, $("horn-mute").checked ? "1" : "0"); } catch (_) { /* storage disabled */ }
    hornUpdate();
  });
  $("horn-silence").addEventListener("click", () => {
    silencedThrough = Math.max(silencedThrough, ...list.map((a) => a.id));
    hornUpdate();
  });
  $("alarm-ack-all").addEventListener("click", () => acknowledge(null));
  $("alarm-list").addEventListener("click", onListClick);
  // Browsers start an AudioContext suspended until the page gets a gesture: any click or key resumes it.
  for (const ev of ["pointerdown", "keydown"]) window.addEventListener(ev, resumeAudio, { capture: true });
  refreshAlarms();
}

// Rendering -------------------------------------------------------------------------------------------------
const clock = (wall) => (Number.isFinite(wall) ? new Date(wall * 1000).toLocaleTimeString([], { hour12: false }) : "—");
const mission = (t) => (Number.isFinite(t) ? `t ${t.toFixed(1)} s` : "");

function row(a, withActions) {
  const action = !withActions ? "" : [
    a.acked || a.severity === "info" ? "" : `<button type="button" data-ack="${a.id}">Ack</button>`,
    a.key.startsWith("estimate:") && a.active ? `<button type="button" data-reset-estimates="1">Reset estimates</button>` : "",
  ].join(" ");
  const cleared = a.cleared_wall != null ? `<br><small class="muted">cleared ${clock(a.cleared_wall)} (${mission(a.cleared_t)})</small>` : "";
  const acked = a.acked_by ? `<br><small class="muted">ack. ${esc(a.acked_by)} ${clock(a.acked_wall)}</small>` : "";
  return `<tr class="alarm-row sev-${esc(a.severity)} st-${esc(a.state)}" data-alarm="${a.id}" data-state="${esc(a.state)}">
    <td class="when">${clock(a.raised_wall)}<br><small class="muted">${mission(a.raised_t)}</small></td>
    <td class="sev"><span class="sev-tag">${esc(a.severity)}</span></td>
    <td class="what"><span class="src">${esc(a.source)}</span> ${esc(a.text)}${a.count > 1 ? ` <small class="muted">(×${a.count})</small>` : ""}${cleared}${acked}</td>
    <td class="state">${a.severity === "info" && a.active ? "active (no ack. needed)" : STATE_TEXT[a.state] || esc(a.state)}</td>
    <td class="act">${action}</td></tr>`;
}

let listKey = "";
/** Every streamed state: the active list; the history is fetched again when the book's version moved. */
export function renderAlarms(s) {
  const active = s.alarm_list;
  if (!Array.isArray(active)) return; // an older console: only the text alarms of the header
  list = active;
  const key = active.map((a) => `${a.id}:${a.state}:${a.count}:${a.text}`).join("|");
  if (key !== listKey) {
    listKey = key;
    $("alarm-list").tBodies[0].innerHTML = active.map((a) => row(a, true)).join("");
    $("alarm-empty").hidden = active.length > 0;
    $("alarm-list").tHead.hidden = active.length === 0;
    const unacked = active.filter((a) => !a.acked && a.severity !== "info").length;   // info needs no ack.
    const c = $("alarm-count");
    c.textContent = unacked ? `${unacked} unack. / ${active.length}` : `${active.length}`;
    c.className = "badge " + (active.some((a) => !a.acked && a.severity === "alarm") ? "bad"
      : active.some((a) => !a.acked && a.severity === "warning") ? "warn" : "");
    $("alarm-ack-all").disabled = unacked === 0;
  }
  if (s.alarms_version !== undefined && s.alarms_version !== version) refreshAlarms();
  hornUpdate();
}

async function refreshAlarms() {
  if (fetching || !api) return;
  fetching = true;
  try {
    const r = await api("GET", "/api/alarms", undefined, { quiet: true });
    if (!r.ok) return;
    version = r.data.version;
    const h = r.data.history;
    $("alarm-history-count").textContent = String(h.length);
    $("alarm-history").querySelector("tbody").innerHTML = h.map((a) => row(a, false)).join("");
    if (!Array.isArray(list) || !list.length) renderAlarms({ alarm_list: r.data.active });
  } finally {
    fetching = false;
  }
}

// Acknowledge and reset -------------------------------------------------------------------------------------
function say(text, ok) {
  const el = $("alarm-msg");
  el.textContent = text;
  el.className = "msg " + (ok ? "ok" : "error");
}

async function acknowledge(ids) {
  const r = await api("POST", "/api/alarms/ack", ids === null ? { all: true } : { ids });
  if (r.ok) {
    const n = r.data.acknowledged.length;
    say(n ? `acknowledged ${n} alarm${n > 1 ? "s" : ""} as ${r.data.station}` : "nothing to acknowledge", true);
    refreshAlarms();
  } else say(r.status === 401 ? "sign in to acknowledge alarms" : `acknowledge refused: ${r.error}`, false);
}

async function onListClick(e) {
  const b = e.target.closest("button");
  if (!b) return;
  if (b.dataset.ack) acknowledge([Number(b.dataset.ack)]);
  else if (b.dataset.resetEstimates) {
    const r = await api("POST", "/api/estimates/reset");
    say(r.ok ? "drag estimates reset to the scenario's initial values" : `reset estimates refused: ${r.error}`, r.ok);
  }
}

// The horn ----------------------------------------------------------------------------------------------------
let ctx = null;
let beepTimer = null;

function hornMuted() {
  try { return localStorage.getItem(HORN_KEY) === "1"; } catch (_) { return false; }
}
function resumeAudio() {
  if (ctx && ctx.state === "suspended") ctx.resume().catch(() => {});
}
function audio() {
  if (!ctx) {
    const AC = window.AudioContext || window.webkitAudioContext;
    if (!AC) return null;
    ctx = new AC();
  }
  return ctx;
}
/** The alarms that call for the horn: unacknowledged alarms and warnings not silenced (info never sounds). */
function calling() {
  return list.filter((a) => !a.acked && a.severity !== "info" && a.id > silencedThrough);
}
function hornUpdate() {
  const want = calling();
  const sounding = want.length > 0 && !hornMuted();
  const panel = $("alarm-panel");
  panel.dataset.horn = sounding ? "on" : want.length ? "muted" : "off";
  $("horn-silence").disabled = want.length === 0;
  if (sounding && beepTimer === null) {
    beep();
    beepTimer = setInterval(beep, BEEP_PERIOD_MS);
  } else if (!sounding && beepTimer !== null) {
    clearInterval(beepTimer);
    beepTimer = null;
  }
}
function beep() {
  const want = calling();
  if (!want.length || hornMuted()) return;
  const ac = audio();
  if (!ac) return;
  // An alarm: two-tone square (880 / 660 Hz); a warning only: one softer 440 Hz tone.
  const alarm = want.some((a) => a.severity === "alarm");
  const t0 = ac.currentTime;
  const tones = alarm ? [[880, 0, 0.22], [660, 0.25, 0.22]] : [[440, 0, 0.35]];
  for (const [f, at, len] of tones) {
    const osc = ac.createOscillator(), gain = ac.createGain();
    osc.type = alarm ? "square" : "sine";
    osc.frequency.value = f;
    gain.gain.setValueAtTime(alarm ? 0.12 : 0.08, t0 + at);
    gain.gain.setValueAtTime(0, t0 + at + len);
    osc.connect(gain).connect(ac.destination);
    osc.start(t0 + at);
    osc.stop(t0 + at + len + 0.02);
  }
}
