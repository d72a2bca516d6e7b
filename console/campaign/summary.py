"""What a campaign found: the summary (success rate, worst runs, per-layout figures) as data and as text."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np

from engine import parse_scenario
from engine.capability import current_capability
from engine.heading import compass_deg, math_to_compass
from engine.placement import default_length, layout_quality

from .spec import Campaign

# --------------------------------------------------------------------------------------------------------------
# summary and plots


def _finite(a):
    a = np.asarray(a, dtype=float)
    return a[np.isfinite(a)]


#: The floor of `min_capability_margin`: 1 - engine.grasp.UTILIZATION_CAP (a command at or beyond the cap, e.g.
#: a direction the tugs cannot push at all). A sentinel, not a measurement: left out of the quantiles, counted.
MARGIN_FLOOR = -99.0


def summarize(table, c: Campaign, worst: int = 10) -> dict:
    """Counts, success rate overall and per parameter value (continuous values in quantile bins), metric
    quantiles, the worst runs, and the errors."""
    d = table.to_pydict()
    n = len(d["run"])
    status = np.array(d["status"], dtype=object)
    succ = np.array(d["success"], dtype=bool)
    out: dict[str, Any] = {
        "campaign": c.name, "runs": n, "counts": {s: int(np.sum(status == s)) for s in ("ok", "refused", "error")},
        "success_rate": float(succ.mean()) if n else 0.0,
        "closure_lost": int(np.sum(np.array(d["closure_lost"], dtype=bool))), "by_parameter": {}, "metrics": {}}
    for name in c.param_names:
        col = d[name]
        vals = sorted(set(col), key=lambda x: (isinstance(x, str), x))
        rows = []
        if len(vals) <= 40:
            arr = np.array(col, dtype=object)
            for v in vals:
                m = arr == v
                rows.append({"value": v, "runs": int(m.sum()), "success_rate": float(succ[m].mean())})
        else:
            x = np.array(col, dtype=float)
            edges = np.unique(np.quantile(x, np.linspace(0, 1, 9)))
            idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
            for b in range(len(edges) - 1):
                m = idx == b
                if m.any():
                    rows.append({"value": f"[{edges[b]:.4g}, {edges[b + 1]:.4g}]", "runs": int(m.sum()),
                                 "success_rate": float(succ[m].mean())})
        out["by_parameter"][name] = rows
    out["metrics_at_floor"] = {}
    for m in ("peak_tracking_error_m", "rms_tracking_error_m", "final_position_error_m", "time_to_goal_s",
              "saturation_time_s", "effort_ns", "min_capability_margin"):
        x = _finite(d[m])
        if m == "min_capability_margin":
            floor = x <= MARGIN_FLOOR + 1e-9
            out["metrics_at_floor"][m] = {"floor": MARGIN_FLOOR, "runs": int(floor.sum())}
            x = x[~floor]
        out["metrics"][m] = ({"min": float(x.min()), "p50": float(np.median(x)), "p90": float(np.quantile(x, 0.9)),
                              "max": float(x.max()), "runs": int(x.size)} if x.size else None)
    pk = np.array(d["peak_tracking_error_m"], dtype=float)
    order = sorted(range(n), key=lambda i: (status[i] == "ok", bool(succ[i]), -(pk[i] if np.isfinite(pk[i]) else 0)))
    out["worst"] = [{"run": d["run"][i], "status": d["status"][i], "success": bool(succ[i]),
                     "peak_tracking_error_m": float(pk[i]), "final_position_error_m": float(d["final_position_error_m"][i]),
                     **{k: d[k][i] for k in c.param_names}, "error": d["error"][i]} for i in order[:worst]]
    errs = [(d["run"][i], d["error"][i]) for i in range(n) if status[i] != "ok"]
    out["errors"] = [{"run": r, "error": e} for r, e in errs[:20]]
    if "swarm.layout" in c.param_names:
        col = np.array(d["swarm.layout"], dtype=object)
        figs = layout_figures(c)
        out["layouts"] = {v: figs.get(v, {}) | {"runs": int((col == v).sum()),
                                                "success_rate": float(succ[col == v].mean()) if (col == v).any() else 0.0}
                          for v in sorted(set(col))}
    lim = current_limits(table, c)
    if lim is not None:
        out["current_limits"] = lim
    return out


def current_limits(table, c: Campaign) -> dict | None:
    """Static against dynamic limits (issue 20 item 6; DNV-ST-0111 levels 1 and 3), for a campaign over the
    current's speed and direction. Per direction the current sets toward (30 degree sectors for random
    directions):

      held_mps               the largest speed at which every run at that direction succeeded, every slower one
                             too (whatever the other parameters: faults, layouts, noise); 0 if the slowest failed
      all_held               every speed tried there succeeded (held_mps is then a lower bound)
      static_mps             the capability table's limit (engine.capability, exact): the steady current the
                             intact swarm balances at the mission's goal heading, run 0's layout and true drag
      static_worst_loss_mps  the same after the worst single tug loss (0 where a loss breaks closure)

    None when the campaign does not vary both `current.speed` and `current.heading_deg`."""
    names = c.param_names
    if "current.heading_deg" not in names or "current.speed" not in names:
        return None
    d = table.to_pydict()
    if not d["run"]:
        return None
    hd = np.mod(np.array(d["current.heading_deg"], dtype=float), 360.0)
    sp = np.array(d["current.speed"], dtype=float)
    ok = np.array(d["success"], dtype=bool) & (np.array(d["status"], dtype=object) == "ok")
    sector = None
    if np.unique(hd).size > 72:   # random directions: 30 degree sectors (as the polar chart draws them)
        sector = 30.0
        hd = np.floor(hd / sector) * sector + sector / 2
    dirs = np.unique(hd)
    sc = c.scenario(0)
    heading = compass_deg(float(sc.mission.goal[2]))
    compass = np.asarray(math_to_compass(np.radians(dirs)), dtype=float)
    cap = current_capability(sc.layout.B, sc.layout.u_max, sc.vessel.drag, heading, directions_deg=compass)
    rows = []
    for k, h in enumerate(dirs):
        m = hd == h
        held, every = 0.0, True
        for s in np.unique(sp[m]):
            if not ok[m & (sp == s)].all():
                every = False
                break
            held = float(s)

        def fin(x):
            return float(x) if np.isfinite(x) else None
        rows.append({"current_heading_deg": float(h), "direction_deg": float(compass[k]), "runs": int(m.sum()),
                     "held_mps": held, "all_held": every, "static_mps": fin(cap.limit_mps[k]),
                     "static_worst_loss_mps": fin(cap.limit_worst_loss_mps[k])})
    return {"heading_deg": float(cap.heading_deg), "sector_deg": sector, "directions": rows}


def layout_figures(c: Campaign) -> dict:
    """What each layout the campaign varies can do, for the summary: tugs, capability (N, moments / half the
    hull's largest dimension), eq (6), the capability after the worst single loss, redundancy; generated layouts
    also say how they were designed."""
    out = {}
    vals = next((v for n, v in c.grid if n == "swarm.layout"), None) or (
        [c.fixed["swarm.layout"]] if "swarm.layout" in c.fixed else [])
    for v in vals:
        d = copy.deepcopy(c.base_data)
        d.pop("faults", None)
        if v != "base":
            d["swarm"] = copy.deepcopy(c.layouts[v]["swarm"])
            if "hull" in c.layouts[v]:
                d["hull"] = copy.deepcopy(c.layouts[v]["hull"])
        sc = parse_scenario(d, where=f"layout {v}")
        q = layout_quality(sc.layout, default_length(sc.hull))
        out[v] = {"tugs": sc.layout.n, "capability_n": q.capability, "eq6": q.eq6,
                  "worst_loss_capability_n": min(q.loss_capability, default=0.0), "redundant": q.redundant}
        g = (c.layouts.get(v) or {}).get("generated")
        if g:
            out[v]["generated"] = g
    return out


def _facet_label(c: Campaign, facet: str, v) -> str:
    """A polar panel's title: "tug 3 lost" (by id), "no fault", "place:8:tolerate1 (8 tugs, 88.1 N)", ..."""
    if facet in ("fault.id", "fault.tug"):
        tid = v if facet == "fault.id" else v + 1
        return f"tug {tid} lost" if tid > 0 else "no fault"
    if facet == "swarm.layout":
        g = (c.layouts.get(v) or {}).get("generated") or {}
        if "capability_n" in g:
            return f"{v} ({g['tugs']} tugs, {g['capability_n']:.0f} N)"
        return str(v)
    return f"{facet} = {v}"


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def summary_text(s: dict) -> str:
    k = s["counts"]
    lines = [f"# Campaign {s['campaign']}", "",
             f"{s['runs']} runs: {k['ok']} ran, {k['refused']} refused, {k['error']} failed; "
             f"success {s['success_rate']:.1%}; force closure lost in {s['closure_lost']}.", ""]
    for name, rows in s["by_parameter"].items():
        lines.append(f"## success by {name}")
        lines.append("| value | runs | success |")
        lines.append("| --- | --- | --- |")
        lines += [f"| {_fmt(r['value'])} | {r['runs']} | {r['success_rate']:.0%} |" for r in rows]
        lines.append("")
    if s.get("layouts"):
        lines.append("## layouts compared")
        lines.append("| layout | tugs | capability (N) | eq (6) | after the worst single loss (N) | runs | success |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- |")
        for v, f in s["layouts"].items():
            cap = f"{f['capability_n']:.1f}" if "capability_n" in f else "-"
            eq6 = f"{f['eq6']:.2f}" if "eq6" in f else "-"
            wl = f"{f['worst_loss_capability_n']:.1f}" if "worst_loss_capability_n" in f else "-"
            lines.append(f"| {v} | {f.get('tugs', '-')} | {cap} | {eq6} | {wl} | {f['runs']} | {f['success_rate']:.0%} |")
        lines.append("")
    if s.get("current_limits"):
        lim = s["current_limits"]
        lines.append(f"## current limits: held in simulation against the capability table (goal heading "
                     f"{lim['heading_deg']:05.1f})")
        lines.append("| current toward | runs | held (m/s) | static, intact (m/s) | static, worst single loss (m/s) |")
        lines.append("| --- | --- | --- | --- | --- |")
        for r in lim["directions"]:
            def ms(x):
                return "-" if x is None else f"{x:.3f}"
            held = f"{'>= ' if r['all_held'] else ''}{r['held_mps']:.3f}"
            lines.append(f"| {r['direction_deg']:05.1f} | {r['runs']} | {held} | {ms(r['static_mps'])} | "
                         f"{ms(r['static_worst_loss_mps'])} |")
        lines.append("")
    lines.append("## metrics (runs that ran)")
    lines.append("| metric | min | median | p90 | max |")
    lines.append("| --- | --- | --- | --- | --- |")
    for m, q in s["metrics"].items():
        if q:
            lines.append(f"| {m} | {q['min']:.4g} | {q['p50']:.4g} | {q['p90']:.4g} | {q['max']:.4g} |")
    for m, f in (s.get("metrics_at_floor") or {}).items():
        if f["runs"]:
            lines.append("")
            lines.append(f"{m}: {f['runs']} runs at its floor ({f['floor']:g}: asked for a wrench at or beyond "
                         f"{1 - f['floor']:g} x what the tugs could give) left out of the quantiles.")
    lines.append("")
    lines.append("## worst runs")
    for w in s["worst"]:
        ps = ", ".join(f"{k} = {_fmt(v)}" for k, v in w.items()
                       if k not in ("run", "status", "success", "peak_tracking_error_m", "final_position_error_m",
                                    "error"))
        what = (f"peak tracking error {w['peak_tracking_error_m']:.3g} m, final error "
                f"{w['final_position_error_m']:.3g} m" if w["status"] == "ok" else f"{w['status']}: {w['error']}")
        lines.append(f"- run {w['run']} ({'success' if w['success'] else 'failure'}): {what}; {ps}")
    if s["errors"]:
        lines += ["", "## errors"] + [f"- run {e['run']}: {e['error']}" for e in s["errors"]]
    return "\n".join(lines) + "\n"


def write_summary(out: Path, s: dict) -> None:
    (out / "summary.json").write_text(json.dumps(s, indent=1, default=str) + "\n")
    (out / "summary.md").write_text(summary_text(s))
