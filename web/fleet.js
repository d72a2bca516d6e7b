// The fleet table (issue 22 item 1): rows keyed by tug id, cells updated in place, so the buttons in it stay the
// same elements at any update rate (a table rebuilt 10 times a second replaced a button under the pointer and the
// click was lost). Arm / Disarm (all, and per tug) and Accept for live tugs; Enable / Disable for every tug.
// Actions that move thrust (arm, accept, enable) ask for confirmation first.


const fmt = (v, d = 2) => (Number.isFinite(v) ? v.toFixed(d) : "—");
const $ = (id) => document.getElementById(id);

// Columns: [data-label, builder(t, s, cap) -> {text, cls, title, html?}].
const COLS = ["tug", "link", "armed", "θ", "α", "push hdg", "thrust", "sat.", "available", "if lost"];

let deps = null; // {api, say, compassText, mathDeg, me(), capability()}
let lastState = null;

/** `api(method, path, body)`, `say(el, text, ok)`, heading helpers and getters for the station and capability. */
export function initFleet(d) {
  deps = d;
  $("fleet").tBodies[0].addEventListener("click", onRowClick);
  $("arm-all").addEventListener("click", () => armAll(true));
  $("disarm-all").addEventListener("click", () => armAll(false));
}

function setCell(td, text, cls = "", title = "") {
  if (td.textContent !== text) td.textContent = text;
  if (td.className !== cls) td.className = cls;
  if ((td.getAttribute("title") || "") !== title) {
    if (title) td.setAttribute("title", title); else td.removeAttribute("title");
  }
}
function setBtn(b, text, hidden, data = {}) {
  if (b.textContent !== text) b.textContent = text;
  if (b.hidden !== hidden) b.hidden = hidden;
  for (const [k, v] of Object.entries(data)) if (b.dataset[k] !== v) b.dataset[k] = v;
}

function makeRow(id) {
  const tr = document.createElement("tr");
  tr.dataset.tug = String(id);
  for (const label of COLS) {
    const td = document.createElement("td");
    td.dataset.label = label;
    tr.append(td);
  }
  // The tug cell: id and name in two spans; the thrust cell: a bar and a number.
  const tugTd = tr.cells[0];
  tugTd.innerHTML = `<span class="tid"></span> <small class="name"></small>`;
  const thr = tr.cells[6];
  thr.innerHTML = `<span class="bar"><i></i></span> <span class="num"></span>`;
  const act = document.createElement("td");
  act.className = "actions";
  act.innerHTML = `<button type="button" data-act="toggle"></button> <button type="button" data-act="arm" hidden></button> `
    + `<button type="button" data-act="accept" hidden>Accept</button>`;
  tr.append(act);
  return tr;
}

function updateRow(tr, t, s) {
  const c = tr.cells;
  tr.className = t.available ? "" : "off";
  c[0].querySelector(".tid").textContent = String(t.id);
  c[0].querySelector(".name").textContent = t.name || "";
  setCell(c[1], String(t.link));
  const live = !(t.link === "sim" || t.armed === null || t.armed === undefined);
  if (!live) setCell(c[2], "n/a (sim)", "muted", "simulated tug: no arming, it pushes whenever allocated");
  else setCell(c[2], t.armed ? "yes" : "no", t.armed ? "yes" : "no");
  setCell(c[3], fmt(t.theta_deg, 1));
  setCell(c[4], fmt(t.alpha_deg, 1));
  const push = s.pose[2] + (t.alpha_deg * Math.PI) / 180;
  setCell(c[5], deps.compassText(push), "", `ψ + α = ${fmt(deps.mathDeg(push), 1)}° (math angle)`);
  const frac = t.u_max > 0 ? Math.min(1, t.thrust / t.u_max) : 0;
  const bar = c[6].querySelector(".bar"), barCls = "bar " + (!t.available ? "off" : t.saturated ? "sat" : "");
  if (bar.className !== barCls) bar.className = barCls;
  bar.firstElementChild.style.width = `${(100 * frac).toFixed(1)}%`;
  const num = `${fmt(t.thrust, 2)} / ${fmt(t.u_max, 1)} N`, n = c[6].querySelector(".num");
  if (n.textContent !== num) n.textContent = num;
  setCell(c[7], t.saturated ? "SAT" : "—", t.saturated ? "no" : "");
  setCell(c[8], t.available ? "yes" : "no", t.available ? "yes" : "no");
  const capAll = deps.capability(), cap = capAll && capAll.byId[t.id];
  const capText = cap ? `${fmt(cap.mean, 0)} % avg, ${fmt(cap.worst, 0)} % weakest dir.`
    + (cap.closure ? "" : ", closure LOST") + (capAll.worst === t.id ? " (worst loss)" : "") : "—";
  setCell(c[9], capText, "", "the share of the present capability the other tugs keep if this one is lost (mean over the directions; the weakest direction)");
  const [toggle, arm, accept] = c[10].querySelectorAll("button");
  setBtn(toggle, t.enabled ? "Disable" : "Enable", false, { tug: String(t.id), enabled: String(!!t.enabled) });
  setBtn(arm, t.armed ? "Disarm" : "Arm", !live || t.link === "LOST", { tug: String(t.id), armed: String(!!t.armed) });
  setBtn(accept, "Accept", !(t.accepted === false && t.link !== "LOST"), { tug: String(t.id) });
}

/** Every streamed state (and after a capability refresh): rows added, updated in place, removed, ordered. */
export function renderFleet(s) {
  lastState = s;
  const body = $("fleet").tBodies[0];
  const rows = new Map([...body.rows].map((r) => [r.dataset.tug, r]));
  let at = body.firstElementChild;
  for (const t of s.tugs) {
    const key = String(t.id);
    let tr = rows.get(key);
    if (!tr) tr = makeRow(t.id);
    rows.delete(key);
    if (tr !== at) body.insertBefore(tr, at); else at = at.nextElementSibling;
    updateRow(tr, t, s);
  }
  for (const r of rows.values()) r.remove();
  // Arm / Disarm all: live fleets only, for the station in command (or any signed-in station when nobody is).
  const live = s.tugs.some((t) => t.link !== "sim" && t.armed !== null && t.armed !== undefined);
  const st = s.command && s.command.station, me = deps.me();
  const other = !!st && st !== me;
  for (const id of ["arm-all", "disarm-all"]) {
    const b = $(id);
    b.hidden = !live;
    b.disabled = !me || other;
    b.title = !me ? "sign in to arm or disarm" : other ? `${st} is in command: take command to arm or disarm`
      : id === "arm-all" ? "Arm every tug (MAVLink arm command; each tug answers); asks first" : "Disarm every tug: their thrust stops";
  }
}

function tugById(id) { return lastState && lastState.tugs.find((t) => String(t.id) === String(id)); }

async function onRowClick(e) {
  const b = e.target.closest("button[data-act]");
  if (!b) return;
  const id = b.dataset.tug, msg = $("fleet-msg"), t = tugById(id);
  const who = t && t.name ? `${id} (${t.name})` : id;
  if (b.dataset.act === "accept") {  // a live tug whose link came back: the operator lets it rejoin the allocation
    if (!confirm(`Accept tug ${who} back? It rejoins the allocation and pushes (re-armed if the fleet is armed).`)) return;
    const r = await deps.api("POST", `/api/tugs/${id}/accept`);
    deps.say(msg, r.ok ? `tug ${who} accepted back` : `accept refused: ${r.error}`, r.ok);
  } else if (b.dataset.act === "arm") {
    const arm = b.dataset.armed !== "true";
    if (arm && !confirm(`Arm tug ${who}? Once armed it pushes whenever the allocation gives it thrust.`)) return;
    const r = await deps.api("POST", `/api/tugs/${id}/${arm ? "arm" : "disarm"}`);
    deps.say(msg, r.ok ? armText(r.data, arm) : `${arm ? "arm" : "disarm"} refused: ${r.error}`, r.ok && armOk(r.data));
  } else if (b.dataset.act === "toggle") {
    const enable = b.dataset.enabled !== "true";
    if (enable && !confirm(`Enable tug ${who}? It rejoins the allocation and pushes.`)) return;
    const r = await deps.api("PUT", `/api/tugs/${id}`, { enabled: enable });
    deps.say(msg, r.ok ? `tug ${who} ${enable ? "enabled" : "disabled"}` : `refused: ${r.error}`, r.ok);
  }
}

function armOk(d) { return !!d && Array.isArray(d.tugs) && d.tugs.every((x) => x.result === "ACCEPTED"); }
function armText(d, arm) {
  // One line per answer: "tug 2: ACCEPTED; tug 3: SKIPPED (link LOST)".
  const res = (d && d.tugs) || [];
  return `${arm ? "arm" : "disarm"}: ` + (res.map((x) => `tug ${x.id}: ${x.result}${x.reason ? ` (${x.reason})` : ""}`).join("; ") || "no tug");
}

async function armAll(arm) {
  if (arm && !confirm("Arm every tug? Once armed they push whenever the allocation gives them thrust.")) return;
  const r = await deps.api("POST", arm ? "/api/arm" : "/api/disarm");
  deps.say($("fleet-msg"), r.ok ? armText(r.data, arm) : `${arm ? "arm" : "disarm"} refused: ${r.error}`, r.ok && armOk(r.data));
}
