// Strip charts on a canvas (issue 13 item 4): a time window of several series on one or two y axes, each axis with
// its unit, ticks at 1-2-5 steps printed in plain decimals (never 3.53e-9: a span below the axis' `minSpan` is
// widened to it, so a chart at rest reads 0), and a legend that draws each line's own style (solid commanded,
// dashed allocated, ...). No dependencies.
//
//   new StripChart(canvas, series, { window: 60, axes: [{ unit: "N", minSpan: 2 }, { unit: "N m" }] })
//   series: [{ label, color, dash: false | true | [on, off], axis: 0 | 1, clip: false }]
//   `clip: true` series never stretch their axis beyond CLIP_RATIO times what the other series need: a commanded
//   4000 N spike keeps the 50 N allocation readable; clipped points sit on the edge and the legend says
//   "off scale" with the peak.
//
// The tick labels drawn last are in canvas.dataset.ticks (JSON, per axis), the legend's texts in dataset.legend and
// the seconds of data held in dataset.span: for tests and for the curious.

import { frameOnResize, requestFrame } from "./frame.js";

const CLIP_RATIO = 3;
const MAX_WINDOW_S = 600;

/** Tick positions for [lo, hi]: the largest 1-2-2.5-5 step that gives at least `n` intervals (so at least n
 * ticks inside, at most about 2.5 n). */
export function niceTicks(lo, hi, n = 4) {
  const span = hi - lo;
  const raw = span / Math.max(1, n);
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [10, 5, 2.5, 2, 1].map((k) => k * mag).find((s) => s <= raw * (1 + 1e-9)) || mag;
  const k0 = Math.ceil(lo / step - 1e-9), k1 = Math.floor(hi / step + 1e-9);
  const ticks = [];
  for (let k = k0; k <= k1 && ticks.length < 50; k++) ticks.push(k === 0 ? 0 : k * step);
  return { ticks, step };
}

/** A tick label with just the decimals its step needs, in plain notation ("0", "-2.5", "0.05", "12000"). */
export function tickLabel(v, step) {
  const e = Math.floor(Math.log10(step) + 1e-9), lead = step / 10 ** e;   // step = lead x 10^e, lead 1, 2, 2.5, 5
  const dec = Math.max(0, Math.min(6, -e + (Math.abs(lead - 2.5) < 1e-6 ? 1 : 0)));
  const s = v.toFixed(dec);
  return /^-?0(\.0*)?$/.test(s) ? "0" : s;
}

export class StripChart {
  constructor(canvas, series, { window = 60, unit = "", axes = null, minSpan = 1 } = {}) {
    this.canvas = canvas;
    this.series = series.map((s) => ({ axis: 0, ...s }));
    this.window = window;
    this.axes = axes || [{ unit, minSpan }];
    this.t = [];
    this.y = series.map(() => []);
    this.dirty = true;
    frameOnResize(canvas);
  }

  // Marking the chart dirty asks for a frame (frame.js): it is drawn in the next one, and none is drawn idle.
  get dirty() { return this._dirty; }
  set dirty(v) { this._dirty = v; if (v) requestFrame(); }

  setWindow(seconds) {
    this.window = Math.min(MAX_WINDOW_S, seconds);
    this.dirty = true;
  }

  push(t, values) {
    if (this.t.length && t < this.t[this.t.length - 1]) this.clear(); // time went back: a reset
    if (this.t.length && t === this.t[this.t.length - 1]) return;   // the same tick again
    this.t.push(t);
    values.forEach((v, i) => this.y[i].push(v == null ? NaN : v));
    const t0 = t - MAX_WINDOW_S;   // keep the longest window, draw the chosen one
    let k = 0;
    while (k < this.t.length && this.t[k] < t0) k++;
    if (k > 0) {
      this.t.splice(0, k);
      this.y.forEach((a) => a.splice(0, k));
    }
    this.dirty = true;
  }

  /** Replace the data with a history (t ascending, rows of values); later pushes continue it. */
  load(ts, rows) {
    this.clear();
    ts.forEach((t, k) => this.push(t, rows[k]));
  }

  clear() {
    this.t = [];
    this.y = this.series.map(() => []);
    this.dirty = true;
  }

  get lastT() { return this.t.length ? this.t[this.t.length - 1] : -Infinity; }

  _range(axis, i0) {
    // [lo, hi] of the axis over the visible part; clip series bounded by CLIP_RATIO x the others' extent.
    let lo = Infinity, hi = -Infinity, clo = Infinity, chi = -Infinity;
    this.series.forEach((s, j) => {
      if (s.axis !== axis) return;
      const a = this.y[j];
      for (let k = i0; k < a.length; k++) {
        const v = a[k];
        if (!Number.isFinite(v)) continue;
        if (s.clip) { clo = Math.min(clo, v); chi = Math.max(chi, v); } else { lo = Math.min(lo, v); hi = Math.max(hi, v); }
      }
    });
    const min = this.axes[axis].minSpan ?? 1;
    if (!Number.isFinite(lo)) { lo = Number.isFinite(clo) ? clo : 0; hi = Number.isFinite(chi) ? chi : 0; }
    else if (Number.isFinite(clo)) {
      const ext = Math.max(Math.abs(lo), Math.abs(hi), min / 2) * CLIP_RATIO;
      lo = Math.min(lo, Math.max(clo, -ext)); hi = Math.max(hi, Math.min(chi, ext));
    }
    if (hi - lo < min) { const c = (hi + lo) / 2; lo = c - min / 2; hi = c + min / 2; }
    const pad = 0.06 * (hi - lo);
    return [lo - pad, hi + pad];
  }

  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth, h = c.clientHeight || Number(c.getAttribute("height"));
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) { c.width = Math.round(w * dpr); c.height = Math.round(h * dpr); }
    const g = c.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    g.font = "11px system-ui";
    const two = this.axes.length > 1;
    const left = 46, right = two ? 46 : 8, top = 30, bottom = 16;
    const t1 = this.t.length ? this.t[this.t.length - 1] : 0, t0 = t1 - this.window;
    let i0 = 0;
    while (i0 < this.t.length && this.t[i0] < t0) i0++;
    const X = (t) => left + ((t - t0) / this.window) * (w - left - right);
    const ranges = this.axes.map((_, a) => this._range(a, i0));
    const Y = (a, v) => { const [lo, hi] = ranges[a]; return top + (1 - (v - lo) / (hi - lo)) * (h - top - bottom); };
    const labels = [];
    this.axes.forEach((ax, a) => {
      const [lo, hi] = ranges[a];
      const { ticks, step } = niceTicks(lo, hi, Math.max(2, Math.floor((h - top - bottom) / 28)));
      const out = [];
      g.textAlign = a === 0 ? "right" : "left";
      for (const v of ticks) {
        const y = Y(a, v), s = tickLabel(v, step);
        out.push(s);
        if (a === 0) { g.strokeStyle = v === 0 ? "#3d4f61" : "#22303d"; g.lineWidth = 1; g.beginPath(); g.moveTo(left, y); g.lineTo(w - right, y); g.stroke(); }
        g.fillStyle = "#8b9bab";
        g.fillText(s, a === 0 ? left - 4 : w - right + 4, y + 4);
      }
      labels.push(out);
      g.fillStyle = "#c9d6e3";
      g.fillText(ax.unit, a === 0 ? left - 4 : w - right + 4, top - 4);
    });
    g.textAlign = "left";
    c.dataset.ticks = JSON.stringify(labels);
    c.dataset.span = this.t.length ? (t1 - this.t[0]).toFixed(2) : "0";   // seconds of data held
    g.fillStyle = "#8b9bab";
    const win = this.window >= 120 ? `${this.window / 60} min` : `${this.window} s`;
    g.fillText(`last ${win}`, left, h - 3);
    // Legend: each line's own colour and dash, then the label (and "off scale" for clipped peaks).
    let lx = left, ly = 11;
    const legendText = [];
    this.series.forEach((s, i) => {
      const [lo, hi] = ranges[s.axis];
      let peak = 0, off = false;
      for (let k = i0; k < this.t.length; k++) {
        const v = this.y[i][k];
        if (Number.isFinite(v) && (v > hi || v < lo)) { off = true; if (Math.abs(v) > Math.abs(peak)) peak = v; }
      }
      const text = s.label + (off ? ` (off scale, ${peak.toFixed(0)})` : "");
      legendText.push(text);
      const tw = g.measureText(text).width + 30;
      if (lx + tw > w - 4 && lx > left) { lx = left; ly += 13; }
      g.strokeStyle = s.color; g.lineWidth = 2; g.setLineDash(dashOf(s));
      g.beginPath(); g.moveTo(lx, ly - 4); g.lineTo(lx + 20, ly - 4); g.stroke(); g.setLineDash([]);
      g.fillStyle = off ? "#f0c36a" : "#c9d6e3";
      g.fillText(text, lx + 24, ly);
      lx += tw;
    });
    c.dataset.legend = JSON.stringify(legendText);
    if (this.t.length - i0 < 2) return;
    // Lines: at most ~2 points per pixel column over long windows, each bucket's min and max (a one-tick spike
    // shows, as on a scope), never a plain stride that would step over it.
    const stride = Math.max(1, Math.floor((this.t.length - i0) / (w - left - right)));
    g.save();
    g.beginPath(); g.rect(left, top - 1, w - left - right, h - top - bottom + 2); g.clip();
    this.series.forEach((s, i) => {
      const [lo, hi] = ranges[s.axis];
      g.strokeStyle = s.color; g.setLineDash(dashOf(s)); g.lineWidth = 1.5;
      g.beginPath();
      const [pt, py] = envelope(this.t, this.y[i], i0, stride);
      let pen = false;
      for (let k = 0; k < pt.length; k++) {
        const v = py[k];
        if (!Number.isFinite(v)) { pen = false; continue; }
        const y = Y(s.axis, Math.min(hi, Math.max(lo, v)));
        if (pen) g.lineTo(X(pt[k]), y); else g.moveTo(X(pt[k]), y);
        pen = true;
      }
      g.stroke();
      g.setLineDash([]);
    });
    g.restore();
  }
}

/** The points to draw of samples t[i0..], y[i0..] in buckets of `stride`: every sample when stride is 1, else per
 * bucket its smallest and largest finite value in the order they occur (one point when they are the same sample),
 * and a NaN where a bucket holds no finite value (the line breaks there, as it does at a gap). */
export function envelope(t, y, i0, stride) {
  const pt = [], py = [];
  if (stride <= 1) {
    for (let k = i0; k < t.length; k++) { pt.push(t[k]); py.push(y[k]); }
    return [pt, py];
  }
  for (let b = i0; b < t.length; b += stride) {
    const e = Math.min(t.length, b + stride);
    let kmin = -1, kmax = -1;
    for (let k = b; k < e; k++) {
      const v = y[k];
      if (!Number.isFinite(v)) continue;
      if (kmin < 0 || v < y[kmin]) kmin = k;
      if (kmax < 0 || v > y[kmax]) kmax = k;
    }
    if (kmin < 0) { pt.push(t[b]); py.push(NaN); continue; }
    const a = Math.min(kmin, kmax), z = Math.max(kmin, kmax);
    pt.push(t[a]); py.push(y[a]);
    if (z !== a) { pt.push(t[z]); py.push(y[z]); }
  }
  return [pt, py];
}

function dashOf(s) {
  return s.dash === true ? [6, 4] : Array.isArray(s.dash) ? s.dash : [];
}
