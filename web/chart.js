// A small strip chart on a canvas: fixed time window, several series, a legend with units. No dependencies.

export class StripChart {
  constructor(canvas, series, { window = 20, unit = "" } = {}) {
    this.canvas = canvas;
    this.series = series; // [{label, color, dash}]
    this.window = window;
    this.unit = unit;
    this.t = [];
    this.y = series.map(() => []);
    this.dirty = true;
  }

  push(t, values) {
    if (this.t.length && t < this.t[this.t.length - 1]) this.clear(); // time went back: a reset
    this.t.push(t);
    values.forEach((v, i) => this.y[i].push(v));
    const t0 = t - this.window;
    let k = 0;
    while (k < this.t.length && this.t[k] < t0) k++;
    if (k > 0) {
      this.t.splice(0, k);
      this.y.forEach((a) => a.splice(0, k));
    }
    this.dirty = true;
  }

  clear() {
    this.t = [];
    this.y = this.series.map(() => []);
  }

  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth, h = c.clientHeight || Number(c.getAttribute("height"));
    if (c.width !== Math.round(w * dpr)) { c.width = Math.round(w * dpr); c.height = Math.round(h * dpr); }
    const g = c.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    if (this.t.length < 2) return;
    let lo = Infinity, hi = -Infinity;
    for (const a of this.y) for (const v of a) { if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } }
    if (!Number.isFinite(lo)) return;
    if (hi - lo < 1e-9) { hi += 1; lo -= 1; }
    const pad = 0.08 * (hi - lo); lo -= pad; hi += pad;
    const left = 48, right = 6, top = 16, bottom = 14;
    const t1 = this.t[this.t.length - 1], t0 = t1 - this.window;
    const X = (t) => left + ((t - t0) / this.window) * (w - left - right);
    const Y = (v) => top + (1 - (v - lo) / (hi - lo)) * (h - top - bottom);
    g.strokeStyle = "#2a3846"; g.fillStyle = "#8b9bab"; g.font = "11px system-ui"; g.lineWidth = 1;
    for (const v of [lo + pad, (lo + hi) / 2, hi - pad]) {
      g.beginPath(); g.moveTo(left, Y(v)); g.lineTo(w - right, Y(v)); g.stroke();
      g.fillText(v.toPrecision(3), 2, Y(v) + 4);
    }
    g.fillText(`${this.unit}   last ${this.window} s`, left, h - 2);
    this.series.forEach((s, i) => {
      g.strokeStyle = s.color; g.setLineDash(s.dash ? [5, 4] : []); g.lineWidth = 1.5;
      g.beginPath();
      this.t.forEach((t, k) => { const v = this.y[i][k]; if (k === 0) g.moveTo(X(t), Y(v)); else g.lineTo(X(t), Y(v)); });
      g.stroke();
      g.setLineDash([]);
      g.fillStyle = s.color;
      g.fillText(s.label, left + 4 + i * 78, 11);
    });
  }
}
