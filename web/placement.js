// Placement panel (issue 14): the heat map along the hull (what one more tug at each station would add), a
// suggested layout as ghost tugs with the capability before and after, applied by the station in command, and a
// proposed / running re-grasp (accept it, watch each tug's progress to its station). Kept apart from app.js: it
// listens to the state app.js receives ("tugswarm-state") and calls the REST API itself (same-origin cookie).

const $ = (id) => document.getElementById(id);
const NS = $("pl-map").namespaceURI; // the SVG namespace, from the page's own <svg> (no URL in the source)
const fmt = (v, d = 1) => (Number.isFinite(v) ? v.toFixed(d) : "—");

let state = null;
let heat = null;
let heatKey = "";
let heatBusy = false;
let drawnKey = "";

// The session's anti-CSRF token (kept by app.js's sign-in in this tab's sessionStorage).
function csrf() { try { return sessionStorage.getItem("tugswarm-csrf") || ""; } catch (_) { return ""; } }

async function call(method, path, body) {
  let r;
  try {
    r = await fetch(path, { method, credentials: "same-origin",
                            headers: Object.assign(body === undefined ? {} : { "Content-Type": "application/json" },
                                                   method === "GET" ? {} : { "X-Tugswarm-CSRF": csrf() }),
                            body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (_) { return { ok: false, error: "the console is not reachable" }; }
  let data = null;
  try { data = await r.json(); } catch (_) { data = null; }
  return { ok: r.ok, status: r.status, data, error: r.ok ? null : (data && data.error) || `HTTP ${r.status}` };
}

function say(text, kind) {
  const el = $("pl-msg");
  el.textContent = text;
  el.className = "msg " + (kind || "");
}

// Heat colours: blue (nothing) -> cyan -> yellow -> red (the most), as in the 3D view.
function color(v) {
  const stops = [[40, 70, 200], [40, 200, 220], [250, 220, 40], [230, 40, 30]];
  const x = Math.min(1, Math.max(0, v)) * (stops.length - 1);
  const i = Math.min(Math.floor(x), stops.length - 2), f = x - i;
  const c = stops[i].map((a, k) => Math.round(a * (1 - f) + stops[i + 1][k] * f));
  return `rgb(${c[0]},${c[1]},${c[2]})`;
}

function el(name, attrs, parent) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function layoutKey(s) {
  return JSON.stringify([s.hull, s.tugs.map((t) => [t.id, t.x, t.y, t.alpha_deg, t.u_max, t.available])]);
}

async function refreshHeat() {
  if (heatBusy || !state) return;
  const key = layoutKey(state);
  if (key === heatKey) return;
  heatBusy = true;
  const r = await call("GET", "/api/placement");
  heatBusy = false;
  if (!r.ok) return;
  heat = r.data.heat;
  heatKey = key;
  drawnKey = "";
  draw();
  refreshHeat(); // the layout may have moved on meanwhile
}

function draw() {
  const s = state;
  if (!s) return;
  const key = JSON.stringify([heatKey, s.tugs.map((t) => [t.x, t.y, t.available]), s.proposal && s.proposal.id,
                              s.regrasp && [s.regrasp.id, s.regrasp.state, s.regrasp.tugs.map((g) => [g.at_x, g.at_y])]]);
  if (key === drawnKey) return;
  drawnKey = key;
  const svg = $("pl-map");
  // The hull's box with a margin for the heat ring and the ghosts (y flips: body y up, SVG y down).
  const xs = s.hull.map((p) => p[0]), ys = s.hull.map((p) => p[1]);
  const m = 0.25 * Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys), 0.1);
  const x0 = Math.min(...xs) - m, x1 = Math.max(...xs) + m, y0 = -Math.max(...ys) - m, y1 = -Math.min(...ys) + m;
  svg.setAttribute("viewBox", `${x0} ${y0} ${x1 - x0} ${y1 - y0}`);
  svg.replaceChildren();
  const g = el("g", { transform: "scale(1,-1)" }, svg); // body frame: y up
  el("polygon", { class: "hull", points: s.hull.map((p) => p.join(",")).join(" ") }, g);
  if (heat && heat.points.length > 1) {
    const v = heat.shown === "gain" ? heat.gain_n : heat.soft_gain_n;
    const top = Math.max(...v, 1e-12);
    const n = heat.points.length;
    for (let j = 0; j < n; j++) {
      const a = heat.points[j], b = heat.points[(j + 1) % n];
      el("line", { x1: a[0] * 1.08, y1: a[1] * 1.08, x2: b[0] * 1.08, y2: b[1] * 1.08, "stroke-width": 0.03,
                   stroke: color(0.5 * (v[j] + v[(j + 1) % n]) / top), class: "heat" }, g);
    }
  }
  const rg = s.regrasp && (s.regrasp.state === "proposed" || s.regrasp.state === "moving" || s.regrasp.state === "halted") ? s.regrasp : null;
  if (rg) {
    for (const t of rg.tugs.filter((t) => t.moving)) {
      el("line", { class: "transit", x1: t.from_x, y1: t.from_y, x2: t.x, y2: t.y }, g);
      el("circle", { class: "station", cx: t.x, cy: t.y, r: 0.04, "data-tug": t.id }, g);
      el("circle", { class: "at", cx: t.at_x, cy: t.at_y, r: 0.02, "data-tug": t.id }, g);
    }
  }
  for (const t of s.tugs) {
    el("circle", { class: "tug" + (t.available ? "" : " off"), cx: t.x, cy: t.y, r: 0.03, "data-tug": t.id }, g);
    const lab = el("text", { x: t.x + 0.035, y: -t.y }, svg);
    lab.textContent = String(t.id);
  }
  const p = s.proposal;
  if (p) {
    for (const t of p.tugs) {
      el("line", { class: "glink", x1: t.from_x, y1: t.from_y, x2: t.x, y2: t.y }, g);
      el("circle", { class: "ghost", cx: t.x, cy: t.y, r: 0.04, "data-tug": t.id }, g);
    }
  }
  // words
  if (heat) {
    const what = heat.tolerate ? "capability after the worst single loss" : "capability";
    $("pl-heat").textContent = heat.shown === "gain"
      ? `Heat map (around the hull): one more tug adds up to ${fmt(Math.max(...heat.gain_n))} N to the ${what} (${fmt(heat.base_n)} N now).`
      : `Heat map: one more tug alone adds nothing to the ${what} (${fmt(heat.base_n)} N); coloured by how much it lifts the weakest directions together.`;
  }
  const pp = $("pl-proposal");
  pp.hidden = !p;
  $("pl-apply").hidden = !p;
  if (p) {
    const obj = p.tolerate ? "after the worst single loss" : "capability";
    pp.textContent = `Suggested layout ${p.id} (dashed ghosts): ${obj} ${fmt(p.before.objective_n)} N → ${fmt(p.after.objective_n)} N, ` +
      `intact ${fmt(p.before.capability_n)} N → ${fmt(p.after.capability_n)} N; applied ${p.applies}.`;
    pp.dataset.proposal = p.id;
  }
  const box = $("pl-regrasp");
  box.hidden = !rg;
  if (rg) {
    const mv = rg.tugs.filter((t) => t.moving);
    $("pl-regrasp-text").textContent = rg.state === "proposed"
      ? `Re-grasp ${rg.id} proposed (${rg.why}): tugs ${mv.map((t) => t.id).join(", ")} move ${fmt(rg.transit_m, 2)} m along the hull; capability ${fmt(rg.capability_before_n)} → ${fmt(rg.capability_after_n)} N`
      : `Re-grasp ${rg.id} ${rg.state === "halted" ? "halted by the e-stop" : "under way"}: ` + mv.map((t) => `tug ${t.id} ${t.arrived ? "on station" : Math.round(100 * t.progress) + " %"}`).join(", ");
    $("pl-regrasp-accept").hidden = rg.state !== "proposed";
    box.dataset.state = rg.state;
  }
}

window.addEventListener("tugswarm-state", (ev) => {
  state = ev.detail;
  refreshHeat();
  draw();
});

$("pl-suggest").addEventListener("click", async () => {
  say("designing a layout…");
  const demand = $("pl-demand").checked;
  const r = await call("POST", "/api/placement/suggest" + (demand ? "?objective=demand" : ""));
  if (r.ok && r.data.after && r.data.after.demand_factor !== undefined) {
    say(`suggestion ${r.data.id}: holds ${fmt(r.data.before.demand_factor, 2)} → ${fmt(r.data.after.demand_factor, 2)} × the present load at any heading`, "ok");
  } else if (r.ok) say(`suggestion ${r.data.id}: ${fmt(r.data.before.objective_n)} N → ${fmt(r.data.after.objective_n)} N`, "ok");
  else say(`refused: ${r.error}`, "error");
});

$("pl-apply").addEventListener("click", async () => {
  const p = state && state.proposal;
  if (!p) return;
  const r = await call("POST", "/api/placement/apply", { proposal: p.id });
  if (r.ok) say(`suggestion ${p.id} applied`, "ok");
  else say(`refused: ${r.error}`, "error");
});

$("pl-regrasp-accept").addEventListener("click", async () => {
  const rg = state && state.regrasp;
  if (!rg) return;
  const r = await call("POST", "/api/regrasp/accept", { plan: rg.id });
  if (r.ok) say(`re-grasp ${rg.id} accepted: the tugs are on their way`, "ok");
  else say(`refused: ${r.error}`, "error");
});
