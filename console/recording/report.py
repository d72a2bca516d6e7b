"""`tugswarm report`: the paper's figures for one recorded run, as PNG files, and a summary.

Figures: x, y, psi vs desired (the paper's Fig. 3 and 5), commanded vs allocated forces and torque (Fig. 2), drag
estimates (Fig. 6), thrust per tug with saturation. Summary: engine.metrics' figures (the names and shapes of
`simulate --json` and of a campaign's table).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from engine.metrics import add_deprecated_aliases, json_ready, series_metrics

from .reader import Recording
from .schema import RecordingError

__all__ = ["summarize", "write_report"]

_MAX_POINTS = 20000  # plotted points per line: a one-hour 100 Hz run is decimated by min/max envelopes


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def summarize(a: dict, config: dict) -> dict:
    """Figures of a run from its /control arrays (see Recording.control_arrays), by engine.metrics: RUN_METRICS
    and SERIES_METRICS (null where a recording cannot tell: capability, closure, plan; the goal figures when the
    recording names no goal), plus the deprecated aliases."""
    t = a["t"]
    if t.size == 0:
        return {"ticks": 0}
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    thrust = np.nan_to_num(a["thrust"], nan=0.0)
    u_max = np.asarray(config.get("tugs", {}).get("u_max", []), dtype=float)
    n = thrust.shape[1]
    if u_max.size != n:
        u_max = np.full(n, np.nanmax(thrust) if thrust.size else 1.0)
    goal = config.get("mission", {}).get("goal")
    m = series_metrics(dt, a["pose"], a["pose_desired"], a["wrench_command"], a["wrench_allocated"], thrust,
                       a["drag_estimate"], u_max, goal if goal is not None else (math.nan,) * 3)
    out = {"ticks": int(t.size), "start_s": float(t[0]), "end_s": float(t[-1]), "dt_s": dt,
           "final_drag_estimate": a["drag_estimate"][-1].tolist(), "final_pose": a["pose"][-1].tolist()} | m
    out["peak_heading_error_deg"] = out["peak_heading_tracking_error_deg"]  # deprecated alias
    if goal is not None:
        out["final_goal_error_m"] = out["final_position_error_m"]  # deprecated alias
    return json_ready(add_deprecated_aliases(out))


def _decimate(t, *ys):
    """At most _MAX_POINTS points per line, keeping each bucket's min and max so peaks survive."""
    k = t.size
    if k <= _MAX_POINTS:
        return (t, *ys)
    b = _MAX_POINTS // 2
    edges = np.linspace(0, k, b + 1).astype(int)
    idx = []
    for y in ys[:1]:
        for i in range(b):
            seg = slice(edges[i], edges[i + 1])
            lo = edges[i] + int(np.argmin(y[seg]))
            hi = edges[i] + int(np.argmax(y[seg]))
            idx += sorted((lo, hi))
    keep = np.array(idx)
    return (t[keep], *(y[keep] for y in ys))


def _lines(ax, t, series, labels, styles=None):
    for i, (y, lab) in enumerate(zip(series, labels)):
        tt, yy = _decimate(t, y)
        ax.plot(tt, yy, (styles or [None] * len(series))[i] or "-", label=lab, lw=1.0)


def write_report(path: str | Path, out_dir: str | Path | None = None) -> dict:
    """Write the PNG figures and summary.json / summary.md of a recording; returns the summary."""
    import matplotlib  # lazy: matplotlib is slow to import

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib is slow to import

    rec = Recording.open(path)
    a = rec.control_arrays()
    if a["t"].size == 0:
        raise RecordingError(f"{path}: no /control messages to report on")
    out = Path(out_dir) if out_dir is not None else Path(path).with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    name = rec.config.get("name", Path(path).stem)
    t = a["t"]
    files = []

    def save(fig, fname):
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
        files.append(fname)

    # Fig. 3 / 5: position and heading vs desired.
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, (lab, unit, conv) in enumerate([("x", "m", 1.0), ("y", "m", 1.0), ("psi", "deg", 180 / math.pi)]):
        _lines(ax[i], t, [a["pose_desired"][:, i] * conv, a["pose"][:, i] * conv], ["desired", "actual"], ["--", "-"])
        ax[i].set_ylabel(f"{lab} ({unit})")
        ax[i].legend(loc="best", fontsize=8)
        ax[i].grid(alpha=0.3)
    ax[-1].set_xlabel("time (s)")
    ax[0].set_title(f"{name}: pose vs desired (paper Fig. 3 / 5)")
    save(fig, "pose.png")

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(a["pose_desired"][:, 0], a["pose_desired"][:, 1], "--", label="desired")
    ax.plot(a["pose"][:, 0], a["pose"][:, 1], "-", label="actual")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.axis("equal")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title(f"{name}: path")
    save(fig, "path.png")

    # Fig. 2: commanded vs allocated wrench.
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, lab in enumerate(["Fx (N)", "Fy (N)", "Mz (N m)"]):
        _lines(ax[i], t, [a["wrench_command"][:, i], a["wrench_allocated"][:, i]], ["commanded u_net", "allocated Bu"],
               ["-", "--"])
        ax[i].set_ylabel(lab)
        ax[i].legend(loc="best", fontsize=8)
        ax[i].grid(alpha=0.3)
    ax[-1].set_xlabel("time (s)")
    ax[0].set_title(f"{name}: commanded vs allocated wrench (paper Fig. 2)")
    save(fig, "wrench.png")

    # Fig. 6: drag estimates.
    fig, ax = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for i, lab in enumerate(["Xu (N s/m)", "Yv (N s/m)", "Nr (N m s)"]):
        _lines(ax[i], t, [a["drag_estimate"][:, i]], ["estimate"])
        ax[i].set_ylabel(lab)
        ax[i].grid(alpha=0.3)
    ax[-1].set_xlabel("time (s)")
    ax[0].set_title(f"{name}: drag estimates (paper Fig. 6)")
    save(fig, "drag.png")

    # Thrust per tug with saturation.
    thrust = a["thrust"]
    n = thrust.shape[1]
    u_max = np.asarray(rec.config.get("tugs", {}).get("u_max", []), dtype=float)
    fig, ax = plt.subplots(n, 1, figsize=(8, 1.3 * n + 1), sharex=True, squeeze=False)
    for i in range(n):
        y = np.nan_to_num(thrust[:, i], nan=0.0)
        tt, yy = _decimate(t, y)
        ax[i, 0].plot(tt, yy, lw=1.0)
        if u_max.size == n:
            ax[i, 0].axhline(u_max[i], color="r", ls=":", lw=1.0)
            sat = y >= u_max[i] * (1 - 1e-9)
            if sat.any():
                ax[i, 0].fill_between(t, 0, u_max[i], where=sat, color="r", alpha=0.2, step="mid")
        ax[i, 0].set_ylabel(f"u{i} (N)")
        ax[i, 0].grid(alpha=0.3)
    ax[-1, 0].set_xlabel("time (s)")
    ax[0, 0].set_title(f"{name}: thrust per tug (red: u_max, shaded: saturated)")
    save(fig, "thrust.png")

    summ = summarize(a, rec.config) | {"recording": str(path), "damaged": rec.damaged, "scenario": name,
                                       "figures": files}
    (out / "summary.json").write_text(json.dumps(summ, indent=2))
    lines = [f"# Report: {name}", "", f"recording `{path}`" + (" (damaged: recovered what was readable)" if rec.damaged else ""),
             "", "| figure | value |", "| --- | --- |"]
    for k in ("ticks", "end_s", "peak_tracking_error_m", "rms_tracking_error_m", "final_tracking_error_m",
              "peak_heading_tracking_error_deg", "effort_ns", "peak_thrust_n", "peak_residual", "rms_residual",
              "saturation_time_s", "final_position_error_m", "final_heading_error_deg", "reached",
              "time_to_goal_s"):
        if k in summ:
            v = summ[k]
            lines.append(f"| {k} | {v:.6g} |" if isinstance(v, float) else f"| {k} | {v} |")
    lines.append(f"| saturation_time_per_tug_s | {', '.join(f'{x:.2f}' for x in summ['saturation_time_per_tug_s'])} |")
    lines.append(f"| peak_thrust_per_tug_n | {', '.join(f'{x:.2f}' for x in summ['peak_thrust_per_tug_n'])} |")
    lines.append(f"| final_drag_estimate | {', '.join(f'{x:.4g}' for x in summ['final_drag_estimate'])} |")
    lines += [""] + [f"![{f}]({f})" for f in files]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    summ["out_dir"] = str(out)
    return summ
