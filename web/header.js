// The header's alarm summary (issue 22 item 3): one line that never grows with the alarm count: the active alarms
// counted by severity and the newest one's text; the full list is the alarm panel (a click on the line goes there).

const $ = (id) => document.getElementById(id);
const SEV = [["alarm", "ALARM"], ["warning", "WARNING"], ["info", "info"]];

let wired = false;
/** Every streamed state: `alarm_list` (the alarm book's active list), else the older text list `alarms`. */
export function renderHeaderAlarms(s) {
  const el = $("alarms");
  if (!wired) {
    wired = true;
    el.addEventListener("click", () => $("alarm-panel").scrollIntoView({ block: "nearest" }));
  }
  const list = Array.isArray(s.alarm_list) ? s.alarm_list : (s.alarms || []).map((t, i) => ({ id: i, severity: "alarm", source: "", text: t, active: true, acked: false }));
  const active = list.filter((a) => a.active !== false);
  const shown = active.length ? active : list;
  let text = "", title = "", cls = "alarms";
  if (!shown.length) {
    text = "no active alarms";
    cls += " none";
  } else {
    const counts = SEV.map(([k, label]) => [label, shown.filter((a) => a.severity === k).length]).filter(([, n]) => n);
    const unacked = shown.filter((a) => !a.acked && a.severity !== "info").length;
    const newest = shown.reduce((a, b) => ((b.raised_t ?? 0) > (a.raised_t ?? 0) || ((b.raised_t ?? 0) === (a.raised_t ?? 0) && b.id > a.id) ? b : a));
    text = counts.map(([l, n]) => `${n} ${l}`).join(" · ") + (unacked ? ` (${unacked} unack.)` : "")
      + ` — newest: ${newest.source ? newest.source + ": " : ""}${newest.text}`;
    title = shown.map((a) => `[${a.severity}] ${a.source ? a.source + ": " : ""}${a.text}`).join("\n");
    const worst = shown.some((a) => a.severity === "alarm") ? "sev-alarm" : shown.some((a) => a.severity === "warning") ? "sev-warning" : "sev-info";
    cls += " " + worst + (unacked ? " unacked" : "");
  }
  if (el.textContent !== text) el.textContent = text;
  if (el.className !== cls) el.className = cls;
  if (el.title !== title) el.title = title;
}
