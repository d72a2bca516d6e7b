// The estimated environment on the position plot (issue 20): an arrow at the barge along the load the swarm
// holds against (the controller's b_hat, world frame: the way the current and wind push), and a readout of the
// equivalent current (compass, the direction it sets toward) and the load. Drawn from state.environment.

const ENV_COLOR = "#f0883e";

/** "0.058 m/s → 031°, 0.45 N": the readout of an environment, or "" when there is none to show. */
export function environmentText(env) {
  if (!env) return "";
  const f = Math.hypot(env.force_n[0], env.force_n[1]);
  if (f < 1e-6 && Math.abs(env.moment_nm) < 1e-6) return ""; // no load estimated (or the estimate off)
  const cur = env.current_mps == null ? "current ?" :
    `${env.current_mps.toFixed(3)} m/s → ${String(Math.round(env.current_dir_deg) % 360).padStart(3, "0")}°`;
  return `ENV ${cur}, ${f.toFixed(2)} N` + (Math.abs(env.moment_nm) >= 0.005 ? `, ${env.moment_nm.toFixed(2)} N m` : "");
}

/** Draw the arrow from the barge's centre (screen px) along the world load, 30-80 px by its share of `fRef`
 * (N, the force at which it is drawn full length), and the readout at the top right. Returns what was drawn
 * (tests read it from the canvas's data-env). */
export function drawEnvironment(g, env, P, pose, w, fRef) {
  if (!env) return null;
  const fx = env.force_n[0], fy = env.force_n[1], f = Math.hypot(fx, fy);
  const text = environmentText(env);
  let arrow = null;
  if (f > 1e-6) {
    const [x0, y0] = P(pose[0], pose[1]);
    const len = 30 + 50 * Math.min(1, f / Math.max(fRef || f, 1e-9));
    const ux = fx / f, uy = -fy / f;   // screen y points down
    const x1 = x0 + len * ux, y1 = y0 + len * uy;
    g.strokeStyle = g.fillStyle = ENV_COLOR; g.lineWidth = 2.5; g.setLineDash([]);
    g.beginPath(); g.moveTo(x0, y0); g.lineTo(x1, y1); g.stroke();
    const a = Math.atan2(uy, ux);
    g.beginPath(); g.moveTo(x1, y1);
    g.lineTo(x1 - 10 * Math.cos(a - 0.4), y1 - 10 * Math.sin(a - 0.4));
    g.lineTo(x1 - 10 * Math.cos(a + 0.4), y1 - 10 * Math.sin(a + 0.4)); g.closePath(); g.fill();
    arrow = { x0, y0, x1, y1 };
  }
  if (text) {
    g.font = "12px system-ui"; g.fillStyle = ENV_COLOR; g.textAlign = "right";
    g.fillText(text, w - 8, 34); g.textAlign = "left";
  }
  return { arrow, text, color: ENV_COLOR, force_n: [fx, fy] };
}
