"""The campaign's figures: the polar success chart (heading x current speed) per facet, and the others."""

from __future__ import annotations

import math
from pathlib import Path
from typing import cast

import numpy as np

from engine.heading import compass_deg, math_to_compass

from .spec import Campaign
from .summary import _facet_label, current_limits


def speed_rings(speeds, bins=None) -> tuple[np.ndarray, np.ndarray]:
    """Ring edges and tick radii (m/s) of a polar success chart, the radius being the current's speed: a ring per
    speed from half way to the next slower speed to half way to the next faster one (the slowest from the same
    distance below it, not below 0), ticks at the speeds. With `bins` (speed bin edges, m/s; the speeds are then
    bin indices): the bins' edges, ticks at their middles."""
    if bins is not None:
        q = np.asarray(bins, dtype=float)
        return q, 0.5 * (q[:-1] + q[1:])
    S = np.unique(np.asarray(speeds, dtype=float))
    if S.size == 1:
        return (np.array([0.0, 2.0 * S[0]]) if S[0] > 0 else np.array([0.0, 1.0])), S
    mid = 0.5 * (S[:-1] + S[1:])
    first = max(0.0, S[0] - (mid[0] - S[0]))
    last = S[-1] + (S[-1] - mid[-1])
    return np.concatenate([[first], mid, [last]]), S


def _polar(ax, hd, sp, ok, title=None, cmap=None, labels=None, bins=None):
    """Success rate per (heading, speed) cell on a polar axes; returns the mesh. Radius: speed (m/s), see
    `speed_rings`. `labels` names the speed rings ({value: text}) when the speeds are bin indices of `bins`.
    `hd`: the current's direction as the parameter gives it (math angle, deg); drawn as a compass (north up,
    clockwise), as an operator reads a heading."""
    hd = np.asarray(math_to_compass(np.radians(np.asarray(hd, dtype=float))))
    H = np.unique(hd)
    S = np.unique(sp) if bins is None else np.arange(len(bins) - 1, dtype=float)
    rate = np.full((S.size, H.size), np.nan)
    for a, h in enumerate(H):
        for b, s in enumerate(S):
            m = (hd == h) & (sp == s)
            if m.any():
                rate[b, a] = ok[m].mean()
    if H.size > 1:
        dh = np.diff(np.concatenate([H, [H[0] + 360.0]]))
        th_edges = np.radians(np.concatenate([[H[0] - dh[-1] / 2], H + dh / 2]))
    else:
        th_edges = np.radians([H[0] - 180.0, H[0] + 180.0])
    # Radius proportional to speed (a ring twice as far out is twice as fast), the slowest innermost.
    r_edges, ticks = speed_rings(S, bins)
    mesh = ax.pcolormesh(th_edges, r_edges, rate, cmap=cmap, vmin=0.0, vmax=1.0, shading="flat")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_rlim(0, r_edges[-1])
    ax.set_rticks(ticks)
    ax.set_yticklabels([labels.get(float(s), f"{s:g}") if labels else f"{s:g}" for s in S], fontsize=6)
    ax.set_rlabel_position(112.5)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    return mesh


def _draw_limits(ax, lim) -> None:
    """Over the success polar: the static limits of the capability table (intact solid, after the worst single
    loss dashed) and the speed held in simulation per direction (dots; open where every speed tried held, a
    lower bound). Beyond the chart's outer ring a limit is drawn on it."""
    if not lim or not lim["directions"]:
        return
    rows = sorted(lim["directions"], key=lambda r: r["direction_deg"])
    th = np.radians([r["direction_deg"] for r in rows])
    rmax = ax.get_rmax()
    closed = lambda a: np.concatenate([a, a[:1]])   # noqa: E731
    for key, style, label in (("static_mps", "-", "static limit, intact"),
                              ("static_worst_loss_mps", "--", "static limit, worst single loss")):
        r = np.array([rmax if r[key] is None else min(r[key], rmax) for r in rows])
        if len(rows) > 1:
            ax.plot(closed(th), closed(r), style, color="k", lw=1.2, label=label)
        else:
            ax.plot(th, r, "k" + ("s" if style == "-" else "^"), ms=5, label=label)
    held = np.array([min(r["held_mps"], rmax) for r in rows])
    every = np.array([r["all_held"] for r in rows])
    ax.plot(th[~every], held[~every], "o", color="tab:blue", ms=5, label="held in simulation")
    if every.any():
        ax.plot(th[every], held[every], "o", mfc="none", color="tab:blue", ms=5, label="held (every speed tried)")
    ax.set_rlim(0, rmax)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=2, fontsize=7, frameon=False)


def _over(names: list[str]) -> str:
    s = "all values of " + ", ".join(names)
    return s if len(s) <= 90 else f"all values of the other {len(names)} parameters"


def make_plots(table, c: Campaign, out: Path) -> list[Path]:
    """polar_success.png (success over current heading and speed, if both vary), polar_success_by_<param>.png
    (one polar chart per value of the fault / layout), tracking_error.png (distributions). Agg backend."""
    import matplotlib  # lazy: heavy, only this step needs it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: heavy, only this step needs it
    from matplotlib.projections.polar import PolarAxes  # lazy: as pyplot

    d = table.to_pydict()
    ok = np.array(d["success"], dtype=bool)
    made = []
    cmap = plt.get_cmap("RdYlGn")
    names = c.param_names
    if "current.heading_deg" in names and "current.speed" in names and ok.size:
        hd = np.mod(np.array(d["current.heading_deg"], dtype=float), 360.0)
        sp = np.array(d["current.speed"], dtype=float)
        labels = bins = None
        if np.unique(hd).size > 72:  # random headings: 30 degree sectors
            hd = np.floor(hd / 30.0) * 30.0 + 15.0
        if np.unique(sp).size > 12:  # random speeds: four quantile bins
            q = np.unique(np.quantile(sp, np.linspace(0, 1, 5)))
            j = np.clip(np.searchsorted(q, sp, side="right") - 1, 0, q.size - 2)
            sp = j.astype(float)
            labels = {float(b): f"{q[b]:.2g}-{q[b + 1]:.2g}" for b in range(q.size - 1)}
            bins = q
        course = None
        try:
            m = c.base_data["mission"]
            start = m.get("start", [0, 0])
            course = compass_deg(math.atan2(m["goal"][1] - start[1], m["goal"][0] - start[0]))   # as drawn
        except (KeyError, TypeError, IndexError):
            pass
        others = [n for n in names if n not in ("current.heading_deg", "current.speed")]
        fig = plt.figure(figsize=(7, 6.2))
        ax = cast(PolarAxes, fig.add_subplot(projection="polar"))  # matplotlib types it Axes (all but "3d")
        mesh = _polar(ax, hd, sp, ok, cmap=cmap, labels=labels, bins=bins)
        if course is not None and "mission.goal_x" not in names and "mission.goal_y" not in names:
            ax.annotate("", xy=(math.radians(course), ax.get_rmax() * 0.95), xytext=(math.radians(course), 0.0),
                        arrowprops=dict(arrowstyle="->", color="k", lw=1.2))
            ax.text(math.radians(course), ax.get_rmax() * 1.02, "course", fontsize=7, ha="center")
        if bins is None:
            _draw_limits(ax, current_limits(table, c))
        fig.colorbar(mesh, ax=ax, pad=0.1, shrink=0.8, label="success rate")
        ax.set_title(f"{c.name}: success rate over the current ({int(ok.size)} runs)\nangle: direction the water "
                     f"flows toward (world frame); radius: speed (m/s, to scale){chr(10) + _over(others) if others else ''}",
                     fontsize=9)
        p = out / "polar_success.png"
        fig.savefig(p, dpi=120, bbox_inches="tight")
        plt.close(fig)
        made.append(p)
        for facet in ("fault.id", "fault.tug", "swarm.layout", "vessel.drag_factor", "sensor.latency_s"):
            if facet not in others:
                continue
            vals = sorted(set(d[facet]), key=lambda x: (isinstance(x, str), x))
            if not 1 < len(vals) <= 16:
                continue
            fv = np.array(d[facet], dtype=object)
            ncol = min(len(vals), 4 if len(vals) > 6 else 3)
            nrow = math.ceil(len(vals) / ncol)
            fig = plt.figure(figsize=(3.6 * ncol, 3.6 * nrow + 0.6))
            for k, v in enumerate(vals):
                m = fv == v
                ax = cast(PolarAxes, fig.add_subplot(nrow, ncol, k + 1, projection="polar"))
                rate = ok[m].mean()
                label = _facet_label(c, facet, v)
                mesh = _polar(ax, hd[m], sp[m], ok[m], cmap=cmap, title=f"{label}: {rate:.0%}", labels=labels,
                              bins=bins)
            fig.subplots_adjust(wspace=0.45, hspace=0.45)
            fig.suptitle(f"{c.name}: success rate over the current, by {facet}\nangle: direction the water flows "
                         f"toward (world frame); radius: speed (m/s, to scale)", fontsize=10)
            fig.colorbar(mesh, ax=fig.axes, shrink=0.6, label="success rate")
            p = out / f"polar_success_by_{facet}.png"
            fig.savefig(p, dpi=110, bbox_inches="tight")
            plt.close(fig)
            made.append(p)
    status = np.array(d["status"], dtype=object)
    ran = status == "ok"
    if ran.any():
        fig, axs = plt.subplots(1, 2, figsize=(11, 4))
        for ax, m, label in ((axs[0], "peak_tracking_error_m", "peak tracking error (m)"),
                             (axs[1], "rms_tracking_error_m", "RMS tracking error (m)")):
            x = np.array(d[m], dtype=float)
            lo = max(np.nanmin(x[ran]), 1e-6)
            hi = max(np.nanmax(x[ran]), lo * 10)
            bins = np.logspace(np.log10(lo), np.log10(hi), 40)
            ax.hist([np.clip(x[ran & ok], lo, hi), np.clip(x[ran & ~ok], lo, hi)], bins=bins, stacked=True,
                    color=["tab:green", "tab:red"], label=[f"success ({int((ran & ok).sum())})",
                                                          f"failure ({int((ran & ~ok).sum())})"])
            ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("runs")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        fig.suptitle(f"{c.name}: tracking error distributions ({int(ran.sum())} runs that ran)", fontsize=10)
        p = out / "tracking_error.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        made.append(p)
    return made
