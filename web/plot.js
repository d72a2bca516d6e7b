// Position plot (top view, to scale): grid, scale bar, north, the hull and tugs to scale with thrust arrows,
// trail, planned path, goal, workspace limits. World frame: x east, y north (metres); headings are shown as
// compass degrees (clockwise from north), the math angle psi (counter-clockwise from +x) on hover.
//
// Views: "fit" (default) frames the route (plan start, goal, path, barge) and re-frames only when the content
// leaves the view or shrinks well inside it (hysteresis), at scales from a fixed ladder, so the zoom does not
// jump as the barge moves; "follow" keeps the barge centred at the operator's zoom; "free" after a drag or wheel.

import { drawEnvironment } from "./environment.js";
import { frameOnResize, requestFrame } from "./frame.js";

export const TUG_LEN = 0.14, TUG_W = 0.07; // m, the tug boxes of the 3D view (console scene.py BOAT_LEN, BOAT_W)
export const COLORS = {
  bg: "#0b1118", grid: "#1c2a38", gridMajor: "#2a3c4f", text: "#c9d6e3",
  hull: "rgb(227, 179, 65)",      // the hull fill: a colour nothing else on the plot uses (tests measure it)
  hullEdge: "#6b4f12", symbol: "#ffd866",  // the own-ship symbol when the hull is below scale (not the hull's colour)
  scale: "rgb(255, 255, 255)",    // the scale bar: the only pure white on the plot (tests measure it)
  tug: "#58a6ff", tugOff: "#5a6470", thrust: "#00e5ff", thrustSat: "#ff5a52",
  trail: "#8b9bab", path: "#3d7bff", desired: "#b39dff", goal: "#3fb950", workspace: "#da3633",
  nogo: "#ff4fd8", area: "#f0883e", route: "#00e5ff", draft: "#ffd166",
};

/** Compass heading (deg, [0, 360), clockwise from north) of a math angle psi (rad, counter-clockwise from +x east). */
export function compassDeg(psi) {
  const d = 90 - (psi * 180) / Math.PI;
  return ((d % 360) + 360) % 360;
}
/** The math angle psi_deg the API takes (deg, (-180, 180], counter-clockwise from +x east) of a compass heading (deg). */
export function psiDegFromCompass(hdg) {
  let p = (90 - hdg) % 360;
  if (p > 180) p -= 360;
  if (p <= -180) p += 360;
  return p;
}
/** "045.0°": a compass heading as an operator reads it (three digits, one decimal). */
export function compassText(psi) {
  const d = compassDeg(psi);
  const r = Math.round(d * 10) / 10 >= 360 ? 0 : d;
  return `${r.toFixed(1).padStart(5, "0")}°`;
}
/** The math angle (deg, (-180, 180]) of a psi in radians. */
export function mathDeg(psi) {
  let d = ((psi * 180) / Math.PI) % 360;
  if (d > 180) d -= 360;
  if (d <= -180) d += 360;
  return d;
}

// A "nice" length (1, 2 or 5 x 10^n) no longer than v.
function niceBelow(v) {
  const e = Math.pow(10, Math.floor(Math.log10(v)));
  for (const m of [5, 2, 1]) if (m * e <= v) return m * e;
  return e;
}
// A ladder of scales (metres per pixel 1, 1.25, 1.6, 2, 2.5, 3.2, 4, 5, 6.3, 8 x 10^n: each 25 % from the next),
// the next one at or below k (pixels per metre): a fit is at most 25 % looser than it could be.
const LADDER = [1, 1.25, 1.6, 2, 2.5, 3.2, 4, 5, 6.3, 8, 10];
function ladderBelow(k) {
  const mpp = 1 / k; // metres per pixel: round up to the ladder
  const e = Math.pow(10, Math.floor(Math.log10(mpp)));
  for (const m of LADDER) if (m * e >= mpp * (1 - 1e-9)) return 1 / (m * e);
  return 1 / (10 * e);
}

export class PositionPlot {
  constructor(canvas, { scaleLabel, heading, cursor, modeButtons } = {}) {
    this.c = canvas;
    this.scaleLabel = scaleLabel; // an element over the canvas: the scale bar's length, as text
    this.heading = heading;       // an element: the barge's compass heading (title: the math angle)
    this.cursor = cursor;         // an element: the cursor's position in the world
    this.modeButtons = modeButtons || {};
    this.mode = "fit";
    this.k = 20;                  // pixels per metre
    this.cx = 0; this.cy = 0;     // world point at the canvas centre
    this.followK = null;          // the follow view's zoom (null: from the hull size)
    this.trail = [];              // [x, y] of the barge, thinned
    this.path = null;             // planned path [[x, y], ...] (from /api/plan), or null
    this.workspace = null;        // [xmin, xmax, ymin, ymax] or null
    this.area = null;             // the operating area's polygon [[x, y], ...] (scenario [area]) or null
    this.nogo = [];               // the no-go zones [{name, polygon, margin_m}] (scenario [[nogo]])
    this.draft = [];              // a route being drawn (route.js): [[x, y], ...] from the barge, not yet sent
    this.onClick = null;          // (x, y) => ...: a click (not a drag) on the plot, in world metres
    this.onDraftMove = null;      // (i, x, y) => ...: draft waypoint i dragged to (x, y), world metres
    this.s = null;
    this.drawn = null;            // what the last draw used (tests and hover read it)
    this._fitBox = null;
    this._bind();
    this.setMode("fit");
    frameOnResize(canvas);
  }

  // Marking the plot dirty asks for a frame (frame.js): drawIfDirty draws it then; an idle plot draws nothing.
  get dirty() { return this._dirty; }
  set dirty(v) { this._dirty = v; if (v) requestFrame(); }

  setMode(m) {
    this.mode = m;
    if (m === "fit") this._fitBox = null; // re-frame now
    for (const [k, b] of Object.entries(this.modeButtons)) if (b) b.setAttribute("aria-pressed", String(k === m));
    this.c.dataset.mode = m;
    this.draw();
  }
  zoom(f, at) {
    // Zoom by f about a canvas point `at` (default the centre); leaves "fit" for "free" (follow stays follow).
    this._size();
    const w = this._w, h = this._h;
    const [px, py] = at || [w / 2, h / 2];
    const [wx, wy] = this.toWorld(px, py);
    this.k = Math.min(5000, Math.max(0.02, this.k * f));
    if (this.mode === "follow") { this.followK = this.k; }
    else {
      if (this.mode === "fit") this.setMode("free");
      this.cx = wx - (px - w / 2) / this.k; this.cy = wy + (py - h / 2) / this.k;
    }
    this.draw();
  }
  centre() {
    // Centre on the barge once, at the present zoom.
    if (!this.s) return;
    if (this.mode === "fit") this.setMode("free");
    this.cx = this.s.pose[0]; this.cy = this.s.pose[1];
    this.draw();
  }
  clearTrail() { this.trail = []; this.draw(); }
  /** The trail from the console's history (GET /api/history's t and pose), thinned as live states are, so a
   * reload shows where the barge went; live states continue it. */
  loadTrail(ts, poses) {
    const trail = [], hr = this._hullRadius();
    (poses || []).forEach((q) => {
      if (!q || !Number.isFinite(q[0]) || !Number.isFinite(q[1])) return;
      const last = trail[trail.length - 1];
      if (!last || Math.hypot(q[0] - last[0], q[1] - last[1]) > Math.max(0.02, hr / 10)) trail.push([q[0], q[1]]);
    });
    if (this.s && ts && ts.length && this.s.t < ts[ts.length - 1] - 1e-6) return; // a reset since: not this run
    const lastLive = this.trail[this.trail.length - 1];
    this.trail = trail.slice(-5000);
    if (lastLive) this.trail.push(lastLive);
    this.dirty = true;
  }
  setPath(path) { this.path = path; this.dirty = true; }
  setWorkspace(ws) { this.workspace = ws; this.dirty = true; }
  setChart(area, nogo) { this.area = area || null; this.nogo = nogo || []; this.dirty = true; }
  /** Redraw only when something changed (a new state, the view, the canvas size): the page calls it in each frame asked for
   * (frame.js: a change marks it dirty, a resize asks for one). */
  drawIfDirty() {
    const c = this.c, dpr = window.devicePixelRatio || 1;
    if (this.dirty || c.width !== Math.round(c.clientWidth * dpr) || c.height !== Math.round(c.clientHeight * dpr)) this.draw();
  }

  // The canvas size is read once per draw (clientWidth is a layout read: thousands per frame cost milliseconds).
  _size() { this._w = this.c.clientWidth; this._h = this.c.clientHeight; }
  toWorld(px, py) {
    if (this._w === undefined) this._size();
    return [this.cx + (px - this._w / 2) / this.k, this.cy - (py - this._h / 2) / this.k];
  }
  toPx(x, y) {
    if (this._w === undefined) this._size();
    return [this._w / 2 + (x - this.cx) * this.k, this._h / 2 - (y - this.cy) * this.k];
  }

  update(s) {
    const prev = this.s;
    this.s = s;
    this.dirty = true;
    if (prev && s.t < prev.t - 1e-6) this.trail = []; // time went back: a sim reset
    const p = [s.pose[0], s.pose[1]], lastP = this.trail[this.trail.length - 1];
    const hr = this._hullRadius();
    if (!lastP || Math.hypot(p[0] - lastP[0], p[1] - lastP[1]) > Math.max(0.02, hr / 10)) {
      this.trail.push(p);
      if (this.trail.length > 6000) this.trail.splice(0, this.trail.length - 5000);
    }
  }

  _hullRadius() {
    const hull = (this.s && this.s.hull) || [];
    return Math.max(0.05, ...hull.map((q) => Math.hypot(q[0], q[1])));
  }

  // The box the "fit" view frames: the barge (with its hull), the desired pose, the goal, the plan's path.
  _contentBox() {
    const s = this.s, r = this._hullRadius() + TUG_LEN;
    const pts = [[s.pose[0] - r, s.pose[1] - r], [s.pose[0] + r, s.pose[1] + r], [s.pose_desired[0], s.pose_desired[1]]];
    if (s.goal) pts.push([s.goal[0] - r, s.goal[1] - r], [s.goal[0] + r, s.goal[1] + r]);
    if (s.plan && s.plan.start) pts.push([s.plan.start[0], s.plan.start[1]]);
    if (this.path) for (const q of this.path) pts.push(q);
    for (const q of this._routePoints()) pts.push(q);
    const xs = pts.map((q) => q[0]), ys = pts.map((q) => q[1]);
    return [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  }

  _fit(w, h) {
    const [x0, x1, y0, y1] = this._contentBox();
    const margin = 28; // px kept clear at the edges (scale bar, labels)
    const vw = Math.max(20, w - 2 * margin), vh = Math.max(20, h - 2 * margin);
    // Hysteresis: keep the view while the content stays inside it and fills at least a third of it.
    if (this._fitBox) {
      const [a, b] = this.toPx(x0, y1), [c, d] = this.toPx(x1, y0);
      const inside = a >= margin * 0.5 && c <= w - margin * 0.5 && b >= margin * 0.5 && d <= h - margin * 0.5;
      const fill = Math.max((c - a) / vw, (d - b) / vh);
      if (inside && fill >= 0.33) return;
    }
    const span = Math.max(x1 - x0, 1e-3), spanY = Math.max(y1 - y0, 1e-3);
    // The largest scale on the ladder at which the content fits with 15 % to spare.
    this.k = ladderBelow(Math.min(vw / (span * 1.15), vh / (spanY * 1.15)));
    this.cx = (x0 + x1) / 2; this.cy = (y0 + y1) / 2;
    this._fitBox = [x0, x1, y0, y1];
  }

  draw() {
    this.dirty = false;
    const c = this.c, dpr = window.devicePixelRatio || 1;
    this._size();
    const w = this._w, h = this._h;
    if (!w || !h) return;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr); this._fitBox = null;
    }
    const g = c.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.fillStyle = COLORS.bg; g.fillRect(0, 0, w, h);
    const s = this.s;
    if (!s) return;
    if (this.mode === "fit") this._fit(w, h);
    else if (this.mode === "follow") {
      if (this.followK == null) this.followK = Math.min(w, h) / (8 * this._hullRadius());
      this.k = this.followK; this.cx = s.pose[0]; this.cy = s.pose[1];
    }
    const P = (x, y) => this.toPx(x, y);
    this._grid(g, w, h);
    this._workspace(g, w, h, P);
    this._chart(g, P);
    this._route(g, P);
    this._draft(g, P);
    // Planned path, then the trail over it (where the barge went), goal and desired pose, all under the hull
    // (drawn last, opaque).
    const path = this.path || (s.plan && s.plan.start && !s.plan.regulate ? [s.plan.start, s.plan.goal] : null);
    if (path && path.length > 1) {
      g.strokeStyle = COLORS.path; g.lineWidth = 1.5; g.setLineDash([6, 4]); g.beginPath();
      path.forEach((q, i) => { const [x, y] = P(q[0], q[1]); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
      g.stroke(); g.setLineDash([]);
    }
    if (this.trail.length > 1) {
      g.strokeStyle = COLORS.trail; g.lineWidth = 1.2; g.setLineDash([]); g.beginPath();
      // Screen-space thinning: a point closer than 1.5 px to the last one drawn adds nothing but stroking time.
      let lx = NaN, ly = NaN;
      for (const q of this.trail) {
        const [x, y] = P(q[0], q[1]);
        if (Number.isNaN(lx)) g.moveTo(x, y);
        else if (Math.abs(x - lx) + Math.abs(y - ly) < 1.5) continue;
        else g.lineTo(x, y);
        lx = x; ly = y;
      }
      const [x, y] = P(s.pose[0], s.pose[1]); g.lineTo(x, y); g.stroke();
    }
    const hull = s.hull || [];
    const hullPx = 2 * this._hullRadius() * this.k;
    const symbol = hullPx < 10; // the hull under 10 px: a symbol (not to scale) marks where it is
    if (s.goal) {
      const [gx, gy] = P(s.goal[0], s.goal[1]);
      g.strokeStyle = COLORS.goal; g.lineWidth = 1.5;
      if (!symbol) this._outline(g, hull, s.goal, P, COLORS.goal, [4, 3]);
      g.beginPath(); g.moveTo(gx - 7, gy); g.lineTo(gx + 7, gy); g.moveTo(gx, gy - 7); g.lineTo(gx, gy + 7); g.stroke();
      g.beginPath(); g.arc(gx, gy, 5, 0, 2 * Math.PI); g.stroke();
    }
    // The desired pose's outline, unless it sits on the hull (within a pixel and a degree): nothing to show then.
    const dd = s.pose_desired, off = Math.hypot(dd[0] - s.pose[0], dd[1] - s.pose[1]) * this.k;
    const dpsi = Math.abs(Math.atan2(Math.sin(dd[2] - s.pose[2]), Math.cos(dd[2] - s.pose[2])));
    if (!symbol && (off > 1 || dpsi > 0.0175)) this._outline(g, hull, dd, P, COLORS.desired, [2, 3]);
    else { const [dx, dy] = P(s.pose_desired[0], s.pose_desired[1]); g.fillStyle = COLORS.desired; g.fillRect(dx - 2, dy - 2, 4, 4); }
    this._barge(g, s, hull, P, symbol);
    const fRef = (s.tugs || []).reduce((a, t) => a + (t.available ? t.u_max : 0), 0) / 2;
    c.dataset.env = JSON.stringify(drawEnvironment(g, s.environment, P, s.pose, w, fRef)); // web/environment.js
    this._scaleBar(g, w, h);
    this._north(g, w);
    this.drawn = { k: this.k, cx: this.cx, cy: this.cy, mode: this.mode, symbol, hullPx, dpr };
    c.dataset.pxPerM = this.k.toFixed(4);
    c.dataset.centre = `${this.cx.toFixed(4)},${this.cy.toFixed(4)}`;   // the view's centre (m): tests find points by it
    c.dataset.trail = JSON.stringify({ n: this.trail.length, first: this.trail[0] || null });
    if (this.heading) {
      this.heading.textContent = `HDG ${compassText(s.pose[2])}`;
      this.heading.title = `heading ${compassText(s.pose[2])} compass (clockwise from north); ` +
        `math angle ψ = ${mathDeg(s.pose[2]).toFixed(1)}° (counter-clockwise from +x, east)`;
    }
  }

  _grid(g, w, h) {
    // Grid lines every `step` metres (about 60 px apart), labelled at the left and bottom edges.
    const step = niceBelow(90 / this.k);
    const [x0, y1] = this.toWorld(0, 0), [x1, y0] = this.toWorld(w, h);
    g.lineWidth = 1; g.font = "10px system-ui"; g.fillStyle = "#6e7f90";
    const decimals = step >= 1 ? 0 : Math.min(3, Math.ceil(-Math.log10(step)));
    for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
      const [px] = this.toPx(x, 0);
      g.strokeStyle = Math.abs(x) < step / 2 ? COLORS.gridMajor : COLORS.grid;
      g.beginPath(); g.moveTo(Math.round(px) + 0.5, 0); g.lineTo(Math.round(px) + 0.5, h); g.stroke();
      g.fillText(`${(Math.abs(x) < step / 2 ? 0 : x).toFixed(decimals)}`, px + 2, h - 3);
    }
    for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
      const [, py] = this.toPx(0, y);
      g.strokeStyle = Math.abs(y) < step / 2 ? COLORS.gridMajor : COLORS.grid;
      g.beginPath(); g.moveTo(0, Math.round(py) + 0.5); g.lineTo(w, Math.round(py) + 0.5); g.stroke();
      g.fillText(`${(Math.abs(y) < step / 2 ? 0 : y).toFixed(decimals)}`, 2, py - 2);
    }
    this.gridStep = step;
  }

  // The route under way (state.route): its waypoints from leg 1's start, or [] (none, done or aborted).
  _routePoints() {
    const r = this.s && this.s.route;
    if (!r || !r.legs || !r.legs.length || r.state === "done" || r.state === "aborted") return [];
    return [[r.legs[0].from.x, r.legs[0].from.y], ...r.legs.map((g) => [g.to.x, g.to.y])];
  }

  // Operating area (dashed orange outline) and no-go zones (magenta, filled, named).
  _chart(g, P) {
    const poly = (pts) => { g.beginPath(); pts.forEach((q, i) => { const [x, y] = P(q[0], q[1]); if (i) g.lineTo(x, y); else g.moveTo(x, y); }); g.closePath(); };
    if (this.area) {
      g.strokeStyle = COLORS.area; g.lineWidth = 1.5; g.setLineDash([10, 4]); poly(this.area); g.stroke(); g.setLineDash([]);
    }
    for (const z of this.nogo) {
      poly(z.polygon);
      g.fillStyle = "rgba(255, 79, 216, 0.35)"; g.fill();
      g.strokeStyle = COLORS.nogo; g.lineWidth = 1.5; g.stroke();
      const c = z.polygon.reduce((a, q) => [a[0] + q[0] / z.polygon.length, a[1] + q[1] / z.polygon.length], [0, 0]);
      const [x, y] = P(c[0], c[1]);
      g.fillStyle = COLORS.nogo; g.font = "11px sans-serif"; g.textAlign = "center"; g.fillText(z.name, x, y);
    }
    g.textAlign = "left";
  }

  // The route: its legs (cyan; the active one solid, the others dashed) and numbered waypoints.
  _route(g, P) {
    const pts = this._routePoints(), r = this.s && this.s.route;
    if (!pts.length) return;
    for (let i = 1; i < pts.length; i++) {
      const [x0, y0] = P(pts[i - 1][0], pts[i - 1][1]), [x1, y1] = P(pts[i][0], pts[i][1]);
      g.strokeStyle = COLORS.route; g.lineWidth = i === r.leg ? 3 : 1.5; g.setLineDash(i === r.leg ? [] : [4, 4]);
      g.beginPath(); g.moveTo(x0, y0); g.lineTo(x1, y1); g.stroke();
    }
    g.setLineDash([]);
    pts.slice(1).forEach((q, i) => {
      const [x, y] = P(q[0], q[1]);
      g.fillStyle = COLORS.route; g.beginPath(); g.arc(x, y, 7, 0, 2 * Math.PI); g.fill();
      g.fillStyle = "#000"; g.font = "bold 10px sans-serif"; g.textAlign = "center"; g.textBaseline = "middle";
      g.fillText(String(i + 1), x, y); g.textBaseline = "alphabetic"; g.textAlign = "left";
    });
  }

  // The route being drawn (amber, dashed): from the barge through the draft's numbered waypoints.
  _draft(g, P) {
    if (!this.draft.length || !this.s) return;
    const pts = [[this.s.pose[0], this.s.pose[1]], ...this.draft];
    g.strokeStyle = COLORS.draft; g.lineWidth = 2; g.setLineDash([6, 3]); g.beginPath();
    pts.forEach((q, i) => { const [x, y] = P(q[0], q[1]); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
    g.stroke(); g.setLineDash([]);
    this.draft.forEach((q, i) => {
      const [x, y] = P(q[0], q[1]);
      g.strokeStyle = COLORS.draft; g.lineWidth = 2; g.beginPath(); g.arc(x, y, 7, 0, 2 * Math.PI); g.stroke();
      g.fillStyle = COLORS.draft; g.font = "bold 10px sans-serif"; g.textAlign = "center"; g.textBaseline = "middle";
      g.fillText(String(i + 1), x, y); g.textBaseline = "alphabetic"; g.textAlign = "left";
    });
  }
  setDraft(pts) { this.draft = pts || []; this.dirty = true; }
  // The draft waypoint drawn under the canvas pixel (px, py) (its 7 px ring, with 3 px to spare), or -1.
  _draftAt(px, py) {
    for (let i = this.draft.length - 1; i >= 0; i--) {
      const [x, y] = this.toPx(this.draft[i][0], this.draft[i][1]);
      if (Math.hypot(px - x, py - y) <= 10) return i;
    }
    return -1;
  }

  _workspace(g, w, h, P) {
    if (!this.workspace) return;
    const [a, b, c, d] = this.workspace;
    const [x0, y0] = P(a, d), [x1, y1] = P(b, c);
    // Outside the limits: shaded; the limit itself a dashed red line.
    g.fillStyle = "rgba(218, 54, 51, 0.10)";
    g.beginPath(); g.rect(0, 0, w, h); g.rect(x0, y0, x1 - x0, y1 - y0); g.fill("evenodd");
    g.strokeStyle = COLORS.workspace; g.lineWidth = 1.5; g.setLineDash([8, 5]);
    g.strokeRect(x0, y0, x1 - x0, y1 - y0); g.setLineDash([]);
  }

  _outline(g, hull, pose, P, color, dash) {
    if (!hull.length) return;
    const c0 = Math.cos(pose[2]), s0 = Math.sin(pose[2]);
    g.strokeStyle = color; g.lineWidth = 1.5; g.setLineDash(dash); g.beginPath();
    hull.forEach((q, i) => {
      const [x, y] = P(pose[0] + c0 * q[0] - s0 * q[1], pose[1] + s0 * q[0] + c0 * q[1]);
      if (i) g.lineTo(x, y); else g.moveTo(x, y);
    });
    g.closePath(); g.stroke(); g.setLineDash([]);
  }

  _barge(g, s, hull, P, symbol) {
    const [x, y, psi] = s.pose, c0 = Math.cos(psi), s0 = Math.sin(psi);
    const W = (bx, by) => P(x + c0 * bx - s0 * by, y + s0 * bx + c0 * by);
    if (symbol) {
      // Below scale: a fixed-size chevron pointing along the heading (a symbol, like a chart's own-ship mark).
      const [px, py] = P(x, y), a = -psi; // screen y points down
      const pt = (r, ang) => [px + r * Math.cos(a + ang), py + r * Math.sin(a + ang)];
      g.strokeStyle = COLORS.symbol; g.lineWidth = 2; g.beginPath();
      const [ax, ay] = pt(9, 0), [bx, by] = pt(7, 2.5), [cx, cy] = pt(7, -2.5);
      g.moveTo(ax, ay); g.lineTo(bx, by); g.lineTo(px, py); g.lineTo(cx, cy); g.closePath(); g.stroke();
      return;
    }
    // Tugs to scale: a box behind each contact along its push direction; the thrust arrow behind the tug, its
    // length thrust / u_max times the hull's radius (full length at u_max), red when saturated.
    const R = this._hullRadius();
    for (const t of s.tugs || []) {
      const al = (t.alpha_deg * Math.PI) / 180, ux = Math.cos(al), uy = Math.sin(al);
      const box = [[0, -TUG_W / 2], [0, TUG_W / 2], [-TUG_LEN, TUG_W / 2], [-TUG_LEN, -TUG_W / 2]]
        .map(([a, b]) => W(t.x - 0.005 * ux + a * ux - b * uy, t.y - 0.005 * uy + a * uy + b * ux));
      g.fillStyle = t.available ? COLORS.tug : COLORS.tugOff; g.beginPath();
      box.forEach(([bx, by], i) => (i ? g.lineTo(bx, by) : g.moveTo(bx, by))); g.closePath(); g.fill();
      const frac = t.u_max > 0 ? Math.max(0, Math.min(1, t.thrust / t.u_max)) : 0;
      if (frac > 0.002 && t.available) {
        const L = frac * R, back = 0.005 + TUG_LEN + 0.01;
        const [hx, hy] = W(t.x - back * ux, t.y - back * uy), [tx, ty] = W(t.x - (back + L) * ux, t.y - (back + L) * uy);
        g.strokeStyle = g.fillStyle = t.saturated ? COLORS.thrustSat : COLORS.thrust; g.lineWidth = 2;
        g.beginPath(); g.moveTo(tx, ty); g.lineTo(hx, hy); g.stroke();
        const ang = Math.atan2(hy - ty, hx - tx), hs = Math.min(8, Math.max(4, L * this.k * 0.3));
        g.beginPath(); g.moveTo(hx, hy);
        g.lineTo(hx - hs * Math.cos(ang - 0.45), hy - hs * Math.sin(ang - 0.45));
        g.lineTo(hx - hs * Math.cos(ang + 0.45), hy - hs * Math.sin(ang + 0.45)); g.closePath(); g.fill();
      }
      if (R * this.k > 60) {
        const [lx, ly] = W(t.x - (0.005 + TUG_LEN / 2) * ux, t.y - (0.005 + TUG_LEN / 2) * uy);
        g.fillStyle = "#0b1118"; g.font = "bold 10px system-ui"; g.textAlign = "center"; g.textBaseline = "middle";
        if (TUG_W * this.k > 11) g.fillText(String(t.id), lx, ly);
        g.textAlign = "left"; g.textBaseline = "alphabetic";
      }
    }
    // The hull to scale, opaque, last.
    g.fillStyle = COLORS.hull; g.beginPath();
    hull.forEach((q, i) => { const [px, py] = W(q[0], q[1]); if (i) g.lineTo(px, py); else g.moveTo(px, py); });
    g.closePath(); g.fill();
    // The bow: a line from the centroid along +x of the body (inside the hull, darker).
    const bow = Math.max(...hull.map((q) => q[0]), 0.01);
    const [ox, oy] = W(0, 0), [fx, fy] = W(0.8 * bow, 0);
    g.strokeStyle = COLORS.hullEdge; g.lineWidth = 2; g.beginPath(); g.moveTo(ox, oy); g.lineTo(fx, fy); g.stroke();
  }

  _scaleBar(g, w, h) {
    // A bar of a round length (1-2-5) near 100 px, bottom left above the grid labels; its label is the overlay.
    const m = niceBelow(110 / this.k), L = m * this.k;
    const x = 12, y = h - 22;
    g.fillStyle = "rgba(11, 17, 24, 0.75)"; g.fillRect(x - 6, y - 16, L + 12, 24);
    g.fillStyle = COLORS.scale;
    g.fillRect(x, y, L, 4);
    g.fillRect(x, y - 5, 2, 9); g.fillRect(x + L - 2, y - 5, 2, 9);
    this.scaleM = m; this.scalePx = L;
    if (this.scaleLabel) {
      this.scaleLabel.textContent = m >= 1000 ? `${m / 1000} km` : m >= 1 ? `${m} m` : `${+(m * 100).toPrecision(3)} cm`;
      this.scaleLabel.dataset.metres = String(m);
      this.scaleLabel.style.left = `${x + L + 8}px`;
      this.scaleLabel.style.top = `${y - 9}px`;
    }
  }

  _north(g, w) {
    // North is up (+y): an arrow and N at the top right.
    const x = w - 18, y = 10;
    g.fillStyle = COLORS.text; g.strokeStyle = COLORS.text; g.lineWidth = 1.5;
    g.beginPath(); g.moveTo(x, y); g.lineTo(x - 5, y + 13); g.lineTo(x, y + 10); g.lineTo(x + 5, y + 13); g.closePath(); g.fill();
    g.font = "bold 11px system-ui"; g.textAlign = "center"; g.fillText("N", x, y + 25); g.textAlign = "left";
  }

  _bind() {
    const c = this.c;
    c.addEventListener("wheel", (e) => {
      e.preventDefault();
      const r = c.getBoundingClientRect();
      this.zoom(e.deltaY < 0 ? 1.25 : 0.8, [e.clientX - r.left, e.clientY - r.top]);
    }, { passive: false });
    let drag = null, wp = -1;     // a pan, or the draft waypoint being dragged (its index)
    c.addEventListener("pointerdown", (e) => {
      const r = c.getBoundingClientRect();
      wp = this.onDraftMove ? this._draftAt(e.clientX - r.left, e.clientY - r.top) : -1;
      drag = [e.clientX, e.clientY, this.cx, this.cy];
      c.setPointerCapture(e.pointerId);
    });
    c.addEventListener("pointerup", (e) => {
      // A click (the pointer moved less than a drag's 3 px): where, in the world, for whoever listens.
      if (drag && wp < 0 && this.onClick && Math.hypot(e.clientX - drag[0], e.clientY - drag[1]) <= 3) {
        const r = c.getBoundingClientRect();
        this.onClick(...this.toWorld(e.clientX - r.left, e.clientY - r.top));
      }
      drag = null; wp = -1;
    });
    c.addEventListener("pointermove", (e) => {
      const r = c.getBoundingClientRect(), px = e.clientX - r.left, py = e.clientY - r.top;
      if (drag && wp >= 0) {            // a draft waypoint follows the pointer (route.js updates its table)
        if (Math.hypot(e.clientX - drag[0], e.clientY - drag[1]) > 3) {
          if (this.mode !== "free") this.setMode("free");   // the view holds still under the dragged waypoint
          this.onDraftMove(wp, ...this.toWorld(px, py));
        }
      } else if (drag && Math.hypot(e.clientX - drag[0], e.clientY - drag[1]) > 3) {
        if (this.mode !== "free") this.setMode("free");
        this.cx = drag[2] - (e.clientX - drag[0]) / this.k; this.cy = drag[3] + (e.clientY - drag[1]) / this.k;
        this.draw();
      }
      this._hover(px, py);
    });
    c.addEventListener("pointerleave", () => { if (this.cursor) this.cursor.textContent = ""; c.title = ""; });
  }

  _hover(px, py) {
    const [x, y] = this.toWorld(px, py);
    const d = this.k >= 50 ? 2 : this.k >= 5 ? 1 : 0;
    if (this.cursor) this.cursor.textContent = `x ${x.toFixed(d)} m E, y ${y.toFixed(d)} m N`;
    const s = this.s;
    if (!s) return;
    // Over the barge: its heading both ways (compass and the math angle).
    const [bx, by] = this.toPx(s.pose[0], s.pose[1]);
    const near = Math.hypot(px - bx, py - by) < Math.max(12, this._hullRadius() * this.k);
    this.c.title = near ? `barge: heading ${compassText(s.pose[2])} (compass), ψ = ${mathDeg(s.pose[2]).toFixed(1)}° (math, from +x east, counter-clockwise)` : "";
  }
}
