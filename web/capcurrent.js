// The Capability panel's DP capability plot (issue 20): per compass direction the current sets toward, the
// largest current the swarm can hold at the present heading (GET /api/capability/current: intact, and after
// the worst single tug loss), with the present estimated current on it. North up, clockwise, like a chart.

const $ = (id) => document.getElementById(id);
let data = null;

function canvas() {
  let c = $("cap-current");
  if (c) return c;
  const anchor = $("cap-legend");
  if (!anchor) return null;
  c = document.createElement("canvas");
  c.id = "cap-current"; c.height = 260; c.setAttribute("aria-label", "capability in current (m/s)");
  c.style.width = "100%"; c.style.height = "260px"; c.style.display = "block";
  const legend = document.createElement("p");
  legend.id = "cap-current-legend"; legend.className = "cap-legend";
  anchor.after(c, legend);
  return c;
}

export function drawCurrentCapability() {
  const c = canvas();
  if (!c) return;
  const dpr = window.devicePixelRatio || 1, w = c.clientWidth, h = c.clientHeight || 260;
  if (!w) return;
  if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) { c.width = Math.round(w * dpr); c.height = Math.round(h * dpr); }
  const g = c.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const d = data;
  if (!d) return;
  const fin = (v) => (v == null ? 0 : v);
  const lim = d.limit_mps.map(fin), worst = d.limit_worst_loss_mps.map(fin);
  const p = d.present, ps = p && p.current_mps != null ? p.current_mps : 0;
  const smax = Math.max(1e-6, ...lim, ps * 1.1);
  const R = Math.min(w / 2 - 30, h / 2 - 16), ox = w / 2, oy = h / 2;
  const pt = (deg, s) => { const a = (deg * Math.PI) / 180; return [ox + Math.sin(a) * R * s / smax, oy - Math.cos(a) * R * s / smax]; };
  g.strokeStyle = "#2a3846"; g.fillStyle = "#8b9bab"; g.font = "10px system-ui"; g.lineWidth = 1;
  const ring = Math.pow(10, Math.floor(Math.log10(smax))), step = smax / ring > 5 ? 2 * ring : smax / ring > 2 ? ring : ring / 2;
  for (let s = step; s <= smax * 1.0001; s += step) {
    g.beginPath(); g.arc(ox, oy, (R * s) / smax, 0, 2 * Math.PI); g.stroke();
    g.fillText(`${+s.toPrecision(3)} m/s`, ox + 3, oy - (R * s) / smax - 2);
  }
  for (const [deg, t] of [[0, "N"], [90, "E"], [180, "S"], [270, "W"]]) {
    const [x, y] = pt(deg, smax * 1.08);
    g.textAlign = "center"; g.textBaseline = "middle"; g.fillText(t, x, y); g.textAlign = "left"; g.textBaseline = "alphabetic";
  }
  const curve = (vals, color, width, dash) => {
    g.strokeStyle = color; g.lineWidth = width; g.setLineDash(dash); g.beginPath();
    d.direction_deg.forEach((deg, k) => { const [x, y] = pt(deg, vals[k]); if (k) g.lineTo(x, y); else g.moveTo(x, y); });
    g.closePath(); g.stroke(); g.setLineDash([]);
  };
  curve(worst, "#ff7b72", 1.6, [5, 3]);
  curve(lim, "#3fb950", 2.5, []);
  let dot = null;
  if (ps > 0) {
    const [x, y] = pt(p.current_dir_deg, ps);
    g.fillStyle = "#f0883e"; g.beginPath(); g.arc(x, y, 5, 0, 2 * Math.PI); g.fill();
    dot = { x, y };
  }
  c.dataset.drawn = JSON.stringify({ smax, R, ox, oy, dot, heading_deg: d.heading_deg });
  const wmin = Math.min(...worst), lmin = Math.min(...lim);
  $("cap-current-legend").textContent = `current the swarm can hold at heading ${String(Math.round(d.heading_deg) % 360).padStart(3, "0")}°: ` +
    `intact (green) weakest ${lmin.toFixed(3)} m/s; worst single loss (red, dashed) weakest ${wmin.toFixed(3)} m/s` +
    (ps > 0 ? `; present (orange) ${ps.toFixed(3)} m/s → ${String(Math.round(p.current_dir_deg) % 360).padStart(3, "0")}°` : "");
}

async function refresh() {
  try {
    const r = await fetch("/api/capability/current", { credentials: "same-origin" });
    if (r.ok) { data = await r.json(); drawCurrentCapability(); }
  } catch (e) { /* offline: the panel keeps its last picture */ }
}
setInterval(refresh, 2000);
refresh();
window.addEventListener("resize", drawCurrentCapability);
