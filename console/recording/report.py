"""`tugswarm report`: the paper's figures for one recorded run, as PNG files, and a summary.

Figures: x, y, psi vs desired (the paper's Fig. 3 and 5; psi unwrapped, so a heading through +-180 deg is a
line, not a square wave), the path (actual coloured by time, desired dashed, start and goal marked), commanded vs
allocated forces and torque (Fig. 2), drag estimates (Fig. 6) with the simulation's true drag when the run was
simulated, thrust per tug with saturation, and the tug layouts on the hull (every layout change the recording's
/scene holds: a re-grasp's tugs moving to their new stations); the recording's events (goals, refusals, faults,
e-stops, ...) marked on every time plot and on the path. What is drawn comes from `figure_data` (tested on its
own). Summary: engine.metrics' figures (the names and shapes of `simulate --json` and of a campaign's table).

Where: `-o DIR`, else `reports/<recording name>/` under the current directory (`default_out_dir`): never inside
the recordings folder, whose files are the console's (and not the repository's).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from engine.capability import current_capability
from engine.heading import compass_deg
from engine.hull import effectiveness_matrix
from engine.metrics import SATURATION, add_deprecated_aliases, json_ready, series_metrics
from engine.trajectory import track_offsets

from .reader import Recording
from .schema import TOPIC_ROUTE, RecordingError

__all__ = ["REPORTS_DIR", "default_out_dir", "figure_data", "summarize", "unwrap_heading", "write_report"]

#: Reports go under this folder of the current directory unless -o says where.
REPORTS_DIR = "reports"
#: Event kinds not marked on the figures (chatter, not moments of the run).
_QUIET_EVENTS = {"info", "debug"}

_MAX_POINTS = 20000  # plotted points per line: a one-hour 100 Hz run is decimated by min/max envelopes


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def unwrap_heading(psi, psi_desired=None):
    """Headings (rad) as continuous series: np.unwrap of the actual heading, and the desired one unwrapped and
    moved by whole turns onto the actual's branch at the start (so the two lines are drawn together). Recorded
    headings may be wrapped to (-pi, pi]: a goal at 180 deg then reads as a square wave between +-180."""
    a = np.unwrap(np.asarray(psi, dtype=float))
    if psi_desired is None:
        return a
    d = np.unwrap(np.asarray(psi_desired, dtype=float))
    if a.size and d.size:
        d = d + 2 * np.pi * np.round((a[0] - d[0]) / (2 * np.pi))
    return a, d


def default_out_dir(recording: str | Path, cwd: str | Path | None = None) -> Path:
    """reports/<recording's stem>/ under `cwd` (the current directory): outside the recordings folder."""
    return Path(cwd if cwd is not None else Path.cwd()) / REPORTS_DIR / Path(recording).stem


def figure_data(a: dict, config: dict, events: list[dict] | None = None) -> dict:
    """What the figures draw, from a recording's /control arrays, /config and /events:

    t; x, y, psi_deg actual and desired (psi unwrapped, see `unwrap_heading`); path: start (x, y), goal
    (x, y, psi_deg or None: the mission's, else the last goal event's), the desired path; events: (t, kind,
    message) to mark; true_drag: the simulated vessel's drag (Xu, Yv, Nr) or None when the run drove a real
    plant (mode serve-live) or the config has none."""
    psi, psi_d = unwrap_heading(a["pose"][:, 2], a["pose_desired"][:, 2])
    goal = _goal_of(a, config)
    evs = [(float(e["t"]), str(e.get("kind", "")), str(e.get("message", ""))) for e in (events or [])
           if str(e.get("kind", "")) not in _QUIET_EVENTS]
    vessel = config.get("vessel") or {}
    true_drag = None
    if config.get("mode") != "serve-live" and isinstance(vessel.get("drag"), (list, tuple)) and \
            len(vessel["drag"]) == 3:
        true_drag = [float(v) for v in vessel["drag"]]
    return {
        "t": a["t"], "x": a["pose"][:, 0], "y": a["pose"][:, 1], "psi_deg": np.degrees(psi),
        "x_desired": a["pose_desired"][:, 0], "y_desired": a["pose_desired"][:, 1],
        "psi_desired_deg": np.degrees(psi_d),
        "start": (float(a["pose"][0, 0]), float(a["pose"][0, 1])) if a["t"].size else None,
        "goal": None if goal is None else (float(goal[0]), float(goal[1]),
                                           math.degrees(float(goal[2])) if len(goal) > 2 else None),
        "events": evs, "true_drag": true_drag,
    }


def goal_segments(a: dict) -> list[tuple[int, int, tuple[float, float, float]]]:
    """(first tick, end tick, goal) of each run of ticks under one commanded goal: the per-tick `goal` of
    /control (NaN rows while there was none). Empty when the recording has no per-tick goal."""
    g = a.get("goal")
    if g is None or g.ndim != 2 or g.shape[1] < 3 or not g.shape[0]:
        return []
    G = g[:, :3]
    ok = np.isfinite(G).all(axis=1)
    # A run starts where the goal differs from the tick before (a NaN row differs from everything, itself too).
    new = np.ones(G.shape[0], dtype=bool)
    new[1:] = ~np.all(G[1:] == G[:-1], axis=1)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], G.shape[0])
    return [(int(i0), int(i1), (float(G[i0, 0]), float(G[i0, 1]), float(G[i0, 2])))
            for i0, i1 in zip(starts, ends) if ok[i0]]


def goal_table(a: dict, config: dict) -> list[dict]:
    """One row per goal actually commanded (see goal_segments), judged by engine.metrics over the ticks under
    it: when it was commanded, where (x, y, compass heading), whether and when (s after it was commanded) the
    barge reached it, and its final error when the next goal replaced it or the recording ended."""
    t = a["t"]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    u_max = _u_max(a, config)
    rows = []
    for i0, i1, g in goal_segments(a):
        m = series_metrics(dt, a["pose"][i0:i1], a["pose_desired"][i0:i1], a["wrench_command"][i0:i1],
                           a["wrench_allocated"][i0:i1], np.nan_to_num(a["thrust"][i0:i1], nan=0.0),
                           a["drag_estimate"][i0:i1], u_max, g)
        rows.append({"t_s": float(t[i0]), "until_s": float(t[i1 - 1]), "x": g[0], "y": g[1],
                     "heading_deg": compass_deg(g[2]), "psi_deg": math.degrees(g[2]),
                     "reached": bool(m["reached"]), "time_to_goal_s": m["time_to_goal_s"],
                     "final_position_error_m": m["final_position_error_m"],
                     "final_heading_error_deg": m["final_heading_error_deg"]})
    return rows


def route_legs(route_msgs: list, a: dict) -> list[dict]:
    """One row per leg flown of every route (not plain goals, whose table is goal_table), from the /route records
    `route_msgs` [(t, message)] and /control: when the leg ran (pauses and resumes merged), its track line as
    planned at load, and the barge's cross-track off it (peak and RMS, m; positive left of travel)."""
    t, pose = a["t"], a["pose"]
    rows: list[dict] = []
    for k, (t0, m) in enumerate(route_msgs):
        if m.get("state") != "running" or not m.get("legs") or m.get("name") == "goal":
            continue
        t1 = route_msgs[k + 1][0] if k + 1 < len(route_msgs) else float(t[-1]) + 1e-9
        g = m["legs"][int(m["leg"]) - 1]
        sel = np.flatnonzero((t >= t0) & (t < t1))
        if not sel.size:
            continue
        a0, b0 = (g["from"]["x"], g["from"]["y"]), (g["to"]["x"], g["to"]["y"])
        cross = np.array([track_offsets(a0, b0, pose[i])[1] for i in sel])
        last = rows[-1] if rows else None
        if last is not None and last["route"] == m["name"] and last["leg"] == m["leg"] and last["_end"] <= sel[0]:
            last["_cross"] = np.concatenate([last["_cross"], cross])
            last["until_s"], last["_end"] = float(t[sel[-1]]), int(sel[-1]) + 1
            continue
        rows.append({"route": m["name"], "leg": int(m["leg"]), "from": list(a0), "to": list(b0),
                     "t_s": float(t[sel[0]]), "until_s": float(t[sel[-1]]), "_cross": cross,
                     "_end": int(sel[-1]) + 1})
    for r in rows:
        c = r.pop("_cross")
        r.pop("_end")
        r["peak_cross_track_m"] = float(np.max(np.abs(c)))
        r["rms_cross_track_m"] = float(np.sqrt(np.mean(c * c)))
    return rows


def capability_polar(cap, path, *, title: str = "", present=None) -> None:
    """The DP capability polar (engine.capability.CurrentCapability; compass: north up, clockwise): the limiting
    current per direction, intact and after the worst single loss, to a PNG. `present`: an optional (speed m/s,
    compass direction deg) drawn as a point."""
    import matplotlib  # lazy: matplotlib is slow to import
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    th = np.radians(np.append(cap.direction_deg, cap.direction_deg[:1]))
    fig = plt.figure(figsize=(6, 6))
    ax: Any = fig.add_subplot(projection="polar")  # a PolarAxes (typed as plain Axes)
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    lim = np.append(cap.limit_mps, cap.limit_mps[:1])
    worst = np.append(cap.limit_worst_loss_mps, cap.limit_worst_loss_mps[:1])
    ax.plot(th, lim, color="#1f77b4", label="intact")
    ax.plot(th, worst, color="#d62728", linestyle="--", label="worst single loss")
    if present is not None and present[0] > 0:
        ax.plot([math.radians(present[1])], [present[0]], "ko", label=f"present {present[0]:.3f} m/s")
    ax.set_title(title or f"limiting current (m/s), heading {cap.heading_deg:05.1f}", fontsize=10)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def end_capability(a: dict, config: dict, layout: list[dict], env: dict):
    """The capability table at the recording's end (engine.capability.current_capability): its last layout
    (tugs enabled and available then), its final heading, and its final drag estimate (the scenario's drag
    where the estimate is not positive); with the present estimated current (speed, compass direction) or
    None. (None, None) when the recording says too little (no layout, no drag)."""
    if not layout:
        return None, None
    pts = np.array([[float(tg["x"]), float(tg["y"])] for tg in layout])
    B = effectiveness_matrix(pts, np.radians([float(tg["alpha_deg"]) for tg in layout]))
    u_max = np.array([float(tg.get("u_max") or 0.0) for tg in layout])
    mask = np.array([bool(tg.get("enabled", True)) for tg in layout])
    avail = a.get("available")
    if avail is not None and np.ndim(avail) == 2 and np.shape(avail)[1] == len(layout):
        mask &= np.asarray(avail[-1], dtype=bool)
    drag = np.asarray(a["drag_estimate"][-1], dtype=float)
    if not (np.all(np.isfinite(drag[:2])) and np.all(drag[:2] > 0)):
        drag = np.asarray((config.get("vessel") or {}).get("drag") or [np.nan] * 3, dtype=float)
        if not (np.all(np.isfinite(drag[:2])) and np.all(drag[:2] > 0)):
            return None, None
    cap = current_capability(B, u_max, drag, compass_deg(float(a["pose"][-1, 2])), mask)
    present = None
    if env["t"].size and np.isfinite(env["current_mps"][-1]) and np.isfinite(env["current_dir_deg"][-1]):
        present = (float(env["current_mps"][-1]), float(env["current_dir_deg"][-1]))
    return cap, present


def _u_max(a: dict, config: dict) -> np.ndarray:
    thrust = np.nan_to_num(a["thrust"], nan=0.0)
    u_max = np.asarray(config.get("tugs", {}).get("u_max", []), dtype=float)
    n = thrust.shape[1]
    return u_max if u_max.size == n else np.full(n, np.nanmax(thrust) if thrust.size else 1.0)


def _goal_of(a: dict, config: dict):
    """The goal a run is judged against: the last one commanded (per-tick goals), else the scenario's."""
    segs = goal_segments(a)
    if segs:
        return segs[-1][2]
    return config.get("mission", {}).get("goal")


def _mark_events(ax, evs, t0, t1, label: bool) -> None:
    """Thin vertical lines at the run's events (within the plotted time), labelled on the top axes only."""
    gap = (t1 - t0) / 45.0 if t1 > t0 else 0.0   # labels closer than this would overprint: the first one says how many
    shown: list[list] = []                         # [t, kind, count] of the labels drawn
    for t, kind, _msg in evs:
        if t0 <= t <= t1:
            ax.axvline(t, color="0.45", lw=0.7, ls=":", zorder=0)
            if shown and t - shown[-1][0] < gap:
                shown[-1][2] += 1
            else:
                shown.append([t, kind, 1])
    if label:
        for t, kind, count in shown:
            ax.annotate(kind if count == 1 else f"{kind} +{count - 1}", (t, 1.0), xycoords=("data", "axes fraction"),
                        rotation=90, fontsize=6, va="top", ha="right", color="0.3")


def summarize(a: dict, config: dict) -> dict:
    """Figures of a run from its /control arrays (see Recording.control_arrays), by engine.metrics: RUN_METRICS
    and SERIES_METRICS (null where a recording cannot tell: capability, closure, plan; the goal figures when the
    recording names no goal), plus the deprecated aliases."""
    t = a["t"]
    if t.size == 0:
        return {"ticks": 0}
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    thrust = np.nan_to_num(a["thrust"], nan=0.0)
    u_max = _u_max(a, config)
    goal = _goal_of(a, config)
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
    """Write the PNG figures and summary.json / summary.md of a recording into `out_dir` (default:
    `default_out_dir(path)`, reports/<name>/ under the current directory); returns the summary."""
    import matplotlib  # lazy: matplotlib is slow to import

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib is slow to import

    rec = Recording.open(path)
    a = rec.control_arrays()
    if a["t"].size == 0:
        raise RecordingError(f"{path}: no /control messages to report on")
    out = Path(out_dir) if out_dir is not None else default_out_dir(path)
    out.mkdir(parents=True, exist_ok=True)
    name = rec.config.get("name", Path(path).stem)
    t = a["t"]
    files = []

    def save(fig, fname):
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
        files.append(fname)

    fd = figure_data(a, rec.config, rec.events())
    evs, t0, t1 = fd["events"], float(t[0]), float(t[-1])

    # Fig. 3 / 5: position and heading vs desired (heading unwrapped: continuous through +-180 deg).
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    # The heading as people read it: compass (90 - psi), unwrapped like psi (so it may leave 0-360).
    for i, (lab, unit, key) in enumerate([("x", "m", "x"), ("y", "m", "y"), ("heading HDG (unwrapped)", "deg",
                                                                              "psi_deg")]):
        desired = fd["x_desired" if key == "x" else "y_desired" if key == "y" else "psi_desired_deg"]
        actual = fd[key]
        if key == "psi_deg":
            desired, actual = 90.0 - desired, 90.0 - actual
        _lines(ax[i], t, [desired, actual], ["desired", "actual"], ["--", "-"])
        ax[i].set_ylabel(f"{lab} ({unit})")
        ax[i].legend(loc="best", fontsize=8)
        ax[i].grid(alpha=0.3)
        _mark_events(ax[i], evs, t0, t1, label=i == 0)
    ax[-1].set_xlabel("time (s)")
    ax[0].set_title(f"{name}: pose vs desired (paper Fig. 3 / 5)", pad=14 if evs else 6)
    save(fig, "pose.png")

    # The path: actual coloured by time, desired dashed, start and goal, events where the barge was then.
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(7, 6))
    tt, xx, yy = _decimate(t, fd["x"], fd["y"])
    pts = np.column_stack([xx, yy]).reshape(-1, 1, 2)
    lc = LineCollection(list(np.concatenate([pts[:-1], pts[1:]], axis=1)), cmap="viridis", linewidths=2.0)
    lc.set_array(tt[:-1])
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label="time (s)", shrink=0.8)
    ax.plot(fd["x_desired"], fd["y_desired"], "--", color="0.25", lw=1.0, label="desired")
    if fd["start"] is not None:
        ax.plot(*fd["start"], "o", color="tab:blue", ms=8, label="start")
    goals = goal_table(a, rec.config)
    if goals:
        gx, gy = [r["x"] for r in goals], [r["y"] for r in goals]
        ax.plot(gx, gy, "*", color="tab:red", ms=12, label=f"goals commanded ({len(goals)})")
        for num, r in enumerate(goals, 1):
            ax.annotate(f" {num}", (r["x"], r["y"]), fontsize=8, color="tab:red")
    elif fd["goal"] is not None:
        ax.plot(fd["goal"][0], fd["goal"][1], "*", color="tab:red", ms=14, label="goal")
    legs = route_legs(list(rec.messages(TOPIC_ROUTE)), a)
    for j, lg in enumerate(legs):
        ax.plot([lg["from"][0], lg["to"][0]], [lg["from"][1], lg["to"][1]], "-", color="c", lw=1.2, alpha=0.8,
                label="route legs (track lines)" if j == 0 else None)
        ax.annotate(f"{lg['route']} {lg['leg']}", lg["to"], fontsize=7, color="teal")
    if evs:
        at = np.clip(np.searchsorted(t, [e[0] for e in evs]), 0, t.size - 1)
        ax.plot(fd["x"][at], fd["y"][at], "x", color="0.3", ms=6, label="events")
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")
    ax.axis("equal")
    ax.autoscale_view()
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    ax.set_title(f"{name}: path (colour: time)")
    save(fig, "path.png")

    # Fig. 2: commanded vs allocated wrench.
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, lab in enumerate(["Fx (N)", "Fy (N)", "Mz (N m)"]):
        _lines(ax[i], t, [a["wrench_command"][:, i], a["wrench_allocated"][:, i]], ["commanded u_net", "allocated Bu"],
               ["-", "--"])
        ax[i].set_ylabel(lab)
        ax[i].legend(loc="best", fontsize=8)
        ax[i].grid(alpha=0.3)
        _mark_events(ax[i], evs, t0, t1, label=i == 0)
    ax[-1].set_xlabel("time (s)")
    ax[0].set_title(f"{name}: commanded vs allocated wrench (paper Fig. 2)", pad=14 if evs else 6)
    save(fig, "wrench.png")

    # Fig. 6: drag estimates.
    fig, ax = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for i, lab in enumerate(["Xu (N s/m)", "Yv (N s/m)", "Nr (N m s)"]):
        _lines(ax[i], t, [a["drag_estimate"][:, i]], ["estimate"])
        if fd["true_drag"] is not None:
            ax[i].axhline(fd["true_drag"][i], color="tab:red", ls="--", lw=1.0, label="true (simulated vessel)")
        ax[i].set_ylabel(lab)
        ax[i].legend(loc="best", fontsize=8)
        ax[i].grid(alpha=0.3)
        _mark_events(ax[i], evs, t0, t1, label=i == 0)
    ax[-1].set_xlabel("time (s)")
    ax[0].set_title(f"{name}: drag estimates (paper Fig. 6)", pad=14 if evs else 6)
    save(fig, "drag.png")

    # The environment: the load estimate b_hat (world frame) beside the simulated plant's true load.
    env = rec.environment_arrays()
    if env["t"].size:
        fig, ax = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
        est = [env["force_n"][:, 0], env["force_n"][:, 1], env["moment_nm"]]
        true = None if "true_force_n" not in env else [env["true_force_n"][:, 0], env["true_force_n"][:, 1],
                                                       env["true_moment_nm"]]
        for i, lab in enumerate(["Fx world (N)", "Fy world (N)", "Mz (N m)"]):
            _lines(ax[i], env["t"], [est[i]] + ([true[i]] if true is not None else []),
                   ["estimate b_hat"] + (["true (simulated plant)"] if true is not None else []), ["-", "--"])
            ax[i].set_ylabel(lab)
            ax[i].legend(loc="best", fontsize=8)
            ax[i].grid(alpha=0.3)
            _mark_events(ax[i], evs, t0, t1, label=i == 0)
        ax[-1].set_xlabel("time (s)")
        last = env["current_mps"][-1]
        cur = "" if not np.isfinite(last) else (f"; equivalent current now {last:.3f} m/s toward "
                                                f"{env['current_dir_deg'][-1]:05.1f}")
        ax[0].set_title(f"{name}: environmental load{cur}", pad=14 if evs else 6)
        save(fig, "environment.png")

    # The DP capability at the end (engine.capability): the limiting current per direction, with the present one.
    lays = rec.layouts()
    cap, present = end_capability(a, rec.config, lays[-1][1] if lays else [], env)
    cap_summary = None
    if cap is not None:
        capability_polar(cap, out / "capability.png", present=present,
                         title=f"{name}: limiting current (m/s) at the end, HDG {cap.heading_deg:05.1f}")
        files.append("capability.png")
        cap_summary = {"heading_deg": cap.heading_deg, "min_limit_mps": float(np.min(cap.limit_mps)),
                       "min_limit_worst_loss_mps": float(np.min(cap.limit_worst_loss_mps)),
                       "present": None if present is None else {"current_mps": present[0],
                                                                "current_dir_deg": present[1]}}

    # Thrust per tug with saturation.
    thrust = a["thrust"]
    n = thrust.shape[1]
    u_max = np.asarray(rec.config.get("tugs", {}).get("u_max", []), dtype=float)
    ids = rec.tug_ids()
    fig, ax = plt.subplots(n, 1, figsize=(8, 1.3 * n + 1), sharex=True, squeeze=False)
    for i in range(n):
        y = np.nan_to_num(thrust[:, i], nan=0.0)
        tt, yy = _decimate(t, y)
        ax[i, 0].plot(tt, yy, lw=1.0)
        if u_max.size == n:
            ax[i, 0].axhline(u_max[i], color="r", ls=":", lw=1.0)
            sat = y >= u_max[i] * SATURATION
            if sat.any():
                ax[i, 0].fill_between(t, 0, u_max[i], where=sat, color="r", alpha=0.2, step="mid")
        ax[i, 0].set_ylabel(f"tug {ids[i]} (N)" if i < len(ids) else f"u{i} (N)")
        ax[i, 0].grid(alpha=0.3)
        _mark_events(ax[i, 0], evs, t0, t1, label=i == 0)
    ax[-1, 0].set_xlabel("time (s)")
    ax[0, 0].set_title(f"{name}: thrust per tug (red: u_max, shaded: saturated)")
    save(fig, "thrust.png")

    # The layouts over time: the first solid, every later one (a re-grasp, a tug moved) after it.
    hull = (rec.config.get("hull") or {}).get("polygon")
    if hull:
        fig, ax = plt.subplots(figsize=(6, 6))
        hp = np.array(hull + hull[:1], dtype=float)
        ax.plot(hp[:, 0], hp[:, 1], "-", color="0.3", lw=1.5)
        size = float(np.abs(hp).max())
        cmap = plt.get_cmap("viridis")
        prev: dict = {}
        for j, (tl, tugs) in enumerate(lays):
            col = cmap(j / max(1, len(lays) - 1))
            for tg in tugs:
                x, y, al = float(tg["x"]), float(tg["y"]), math.radians(float(tg["alpha_deg"]))
                L_ = 0.25 * size
                ax.annotate("", (x, y), (x - L_ * math.cos(al), y - L_ * math.sin(al)),
                            arrowprops={"arrowstyle": "->", "color": col, "lw": 1.5 if j == 0 else 1.0})
                old = prev.get(tg["id"])
                if old is not None and math.hypot(old[0] - x, old[1] - y) > 1e-6:
                    ax.plot([old[0], x], [old[1], y], ":", color=col)
                if old is None or math.hypot(old[0] - x, old[1] - y) > 1e-6:
                    ax.text(x, y, f" {tg['id']}", color=col, fontsize=8)
                prev[tg["id"]] = (x, y)
            ax.plot([], [], "-", color=col, label=f"{tl:.1f} s")
        ax.axis("equal")
        ax.legend(title="layout from", fontsize=7, loc="best")
        ax.set_xlabel("x body (m)")
        ax.set_ylabel("y body (m)")
        ax.set_title(f"{name}: tug layouts ({len(lays)})")
        save(fig, "layouts.png")

    summ: dict[str, Any] = summarize(a, rec.config) | {
        "recording": str(path), "damaged": rec.damaged, "scenario": name, "figures": files,
        "events_marked": len(evs), "true_drag": fd["true_drag"], "goals": json_ready(goals),
        "route_legs": json_ready(legs), "capability": json_ready(cap_summary),
        "layouts": [{"t": tl, "ids": [tg["id"] for tg in tugs],
                     "pushing": [tg["id"] for tg in tugs if tg.get("enabled", True)]} for tl, tugs in lays]}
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
    if len(lays) > 1:
        lines.append(f"| layout changes | {len(lays) - 1}, at {', '.join(f'{tl:.2f} s' for tl, _ in lays[1:])} |")
    if goals:
        lines += ["", "Goals commanded (judged over the time each was the goal; 5 cm, 2 deg):", "",
                  "| # | at (s) | x (m) | y (m) | heading | reached | after (s) | final error (m) | (deg) |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for num, r in enumerate(goals, 1):
            ttg = r["time_to_goal_s"]
            lines.append(f"| {num} | {r['t_s']:.1f} | {r['x']:.2f} | {r['y']:.2f} | HDG {r['heading_deg']:05.1f} | "
                         f"{'yes' if r['reached'] else 'no'} | {'-' if not np.isfinite(ttg) else f'{ttg:.1f}'} | "
                         f"{r['final_position_error_m']:.3f} | {r['final_heading_error_deg']:.1f} |")
    if legs:
        lines += ["", "Route legs flown (cross-track off the leg's track line, positive left of travel):", "",
                  "| route | leg | from (m) | to (m) | at (s) | until (s) | peak cross-track (m) | rms (m) |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for lg in legs:
            lines.append(f"| {lg['route']} | {lg['leg']} | ({lg['from'][0]:.1f}, {lg['from'][1]:.1f}) | "
                         f"({lg['to'][0]:.1f}, {lg['to'][1]:.1f}) | {lg['t_s']:.1f} | {lg['until_s']:.1f} | "
                         f"{lg['peak_cross_track_m']:.3f} | {lg['rms_cross_track_m']:.3f} |")
    lines += [""] + [f"![{f}]({f})" for f in files]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    summ["out_dir"] = str(out)
    return summ
