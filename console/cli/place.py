"""`tugswarm place`: design a tug layout for a scenario's hull and write it as a scenario file."""

from __future__ import annotations

import json
import math
import math as _m
import sys
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from console.campaign.campaign import toml_dumps
from engine import ScenarioError, list_scenarios, load_scenario
from engine.controller import feedforward_wrench
from engine.placement import (
    PlacementError,
    default_length,
    demand_factor,
    design_wrenches,
    inradius,
    layout_quality,
    min_tugs,
    place,
)
from engine.sim import build_autopilot
from engine.trajectory import Trajectory, mission_axes

__all__ = ["add_place_parser", "design_set", "run_place"]


class PlaceError(Exception):
    """A user error: one line on stderr, exit status 2."""


def add_place_parser(sub) -> None:
    p = sub.add_parser(
        "place", help="design a tug layout (where each tug pushes) for a scenario's hull",
        description="Design where N tugs push on the scenario's hull: maximise the capability (the largest wrench "
                    "in every direction, moments scaled by half the hull's largest dimension) or the margin on a "
                    "design set of wrenches (the plan's demands plus the steady current at every heading), "
                    "optionally after the worst loss of up to K tugs. Prints the objective, eq (6), closure after "
                    "every single loss and the worst tug, before and after; writes a scenario file with --out.")
    p.add_argument("--scenario", default="paper-sim", metavar="NAME|FILE",
                   help=f"built-in scenario ({', '.join(list_scenarios())}) or a TOML file (default: paper-sim)")
    p.add_argument("--tugs", type=int, required=True, metavar="N", help="number of tugs")
    p.add_argument("--tolerate", type=int, default=0, metavar="K",
                   help="design for the worst loss of up to K tugs (default 0)")
    p.add_argument("--cone", type=float, default=0.0, metavar="DEG",
                   help="allowed push angle from the hull's inward normal (default 0; at a corner, any direction "
                        "between the two edge normals)")
    p.add_argument("--spacing", type=float, metavar="M",
                   help="minimum distance along the hull between contacts, a tug's beam (default: a tenth of the "
                        "hull's largest dimension, at most half the perimeter / N)")
    p.add_argument("--objective", choices=("capability", "demand"), default="capability")
    p.add_argument("--u-max", metavar="U[,U...]",
                   help="thrust limit per tug (N), one value or N values (default: the scenario's)")
    p.add_argument("--current", type=float, metavar="M/S",
                   help="steady current speed for the demand objective, at every heading (default: the scenario's)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed of the search (default 0)")
    p.add_argument("--out", metavar="FILE.toml", help="write the scenario with the new layout here")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout")


def design_set(sc, current: float | None = None):
    """The design wrenches of a scenario: the feedforward wrench of its mission (the unslowed trapezoid with the
    drag bound, or the regulator's demand at the start) plus the steady current and wind at every heading."""


    m, c = sc.mission, sc.controller
    if m.mode == "track":
        axes = mission_axes(m.start, m.goal, m.max_velocity, m.max_acceleration, m.sync)
        tr = Trajectory(0.0, tuple(m.start), tuple(m.goal), axes)
        T = tr.duration
        t = np.concatenate([np.linspace(0.0, T, 200)] + [np.array([ax.tb, ax.tf - ax.tb]) + e
                                                          for ax in axes for e in (-1e-9, 1e-9)])
        P, dP, ddP = tr.sample_array(np.clip(t, 0.0, T))
        peaks = feedforward_wrench(c.mass, c.drag_max, P[:, 2], dP, ddP)
    else:
        peaks = build_autopilot(sc).regulation_demand(m.start, m.goal)[None, :]
    cur = float(np.hypot(*sc.vessel.current)) if current is None else float(current)
    return design_wrenches(peaks, drag=sc.vessel.drag, current=cur, wind=sc.vessel.wind)


def _scenario_data(name: str) -> dict:
    if name in list_scenarios():
        return tomllib.loads((resources.files("engine") / "scenarios" / f"{name}.toml").read_text())
    return tomllib.loads(Path(name).read_text())


def _quality_line(label: str, q, value: float, objective: str, tolerate: int) -> list[str]:
    obj = (f"capability {q.capability:.2f} N" if objective == "capability" else f"demand factor {q.demand:.3f}")
    out = [f"{label:7} {obj}" + (f", after the worst loss of {tolerate}: {value:.2f}" if tolerate else "")
           + f"   eq (6) {q.eq6:.2f}   closure {'yes' if q.closure else 'NO'}"]
    # Tugs by their ids: 1..N in the layout's order (as the console numbers a scenario's tugs).
    loss = "  ".join(f"{i}:{'ok' if c else 'LOST'}({v:.1f})" for i, (c, v) in
                     enumerate(zip(q.loss_closure, q.loss_capability), start=1))
    out.append(f"        after losing tug (closure, capability N): {loss}")
    out.append(f"        worst tug {'-' if q.worst is None else q.worst + 1} (capability {min(q.loss_capability, default=0.0):.2f} N without it)"
               + ("; tolerates any single loss" if q.redundant else "; some single loss breaks closure"))
    return out


def run_place(a) -> int:


    try:
        sc = load_scenario(a.scenario)
    except ScenarioError as e:
        raise PlaceError(str(e)) from None
    N, k = a.tugs, a.tolerate
    if k < 0:
        raise PlaceError(f"--tolerate must be >= 0, got {k}")
    if 4 + k > N:
        raise PlaceError(f"--tugs {N}: force closure needs at least 4 tugs" +
                         (f", and 4 + {k} to survive losing {k} (in general position {min_tugs(k)})" if k else ""))
    if not (math.isfinite(a.cone) and 0.0 <= a.cone < 90.0):
        raise PlaceError(f"--cone must be between 0 and 90 deg, got {a.cone:g}")
    if a.spacing is not None and not (math.isfinite(a.spacing) and a.spacing >= 0):
        raise PlaceError(f"--spacing must be a non-negative number of metres, got {a.spacing:g}")
    if a.u_max:
        try:
            u = [float(x) for x in a.u_max.split(",") if x.strip()]
        except ValueError:
            raise PlaceError(f"--u-max must be comma-separated numbers, got {a.u_max!r}") from None
        if len(u) == 1:
            u = u * N
        if len(u) != N or not all(math.isfinite(x) and x > 0 for x in u):
            raise PlaceError(f"--u-max: give one positive limit or {N}, got {a.u_max!r}")
    elif sc.layout.n == N:
        u = sc.layout.u_max.tolist()
    elif np.all(sc.layout.u_max == sc.layout.u_max[0]):
        u = [float(sc.layout.u_max[0])] * N
    else:
        raise PlaceError(f"scenario {sc.name}: its tugs have different u_max and --tugs {N} differs from its "
                         f"{sc.layout.n}: give --u-max")
    if a.current is not None and not (math.isfinite(a.current) and a.current >= 0):
        raise PlaceError(f"--current must be a non-negative speed, got {a.current:g}")
    W = design_set(sc, a.current)
    if a.objective == "demand" and not len(W):
        raise PlaceError(f"scenario {sc.name}: no design wrenches (no motion, current or wind) for --objective demand")
    L = default_length(sc.hull)

    bar = None
    if not a.json:
        from tqdm import tqdm  # lazy: only with a progress bar
        bar = tqdm(total=1, unit="start", desc=f"place {N} tugs", file=sys.stderr, dynamic_ncols=True,
                   mininterval=0.2, disable=None, leave=False)

    def progress(i, n):
        if bar is not None:
            bar.total = n
            bar.n = i
            bar.refresh()

    initial = [sc.layout] if (sc.layout.n == N and np.array_equal(sc.layout.u_max, np.asarray(u))) else []
    try:
        pl = place(sc.hull, u, cone_deg=a.cone, spacing=a.spacing, objective=a.objective,
                   demand=W if a.objective == "demand" else None, tolerate=k, length=L, seed=a.seed,
                   initial=initial, progress=progress)
    except PlacementError as e:
        raise PlaceError(str(e)) from None
    finally:
        if bar is not None:
            bar.close()

    Wq = W if len(W) else None
    before_q = layout_quality(sc.layout, L, Wq, k)
    B0, u0 = sc.layout.B, sc.layout.u_max
    before_v = (inradius(B0, u0, L, k) if a.objective == "capability" else
                demand_factor(B0, u0, W, L, k))
    after_q = layout_quality(pl.layout, L, Wq, k)

    out_path = None
    if a.out:
        out_path = _write(a, sc, pl, N)
    if a.json:
        print(json.dumps({"scenario": sc.name, "tugs": N, "objective": a.objective, "tolerate": k,
                          "length_m": L, "spacing_m": pl.spacing, "cone_deg": a.cone, "seed": a.seed,
                          "before": {"value": before_v, "tugs": sc.layout.n} | before_q.as_dict(),
                          "after": {"value": pl.value} | after_q.as_dict(),
                          "layout": pl.layout.as_dict(), "s_m": pl.s.tolist(), "out": out_path}))
        return 0
    print(f"scenario {sc.name}: {N} tugs, objective {a.objective}" + (f", tolerate {k}" if k else "") +
          f", moments scaled by L = {L:g} m, spacing {pl.spacing:.3g} m, cone {a.cone:g} deg, seed {a.seed}")
    for line in _quality_line("before", before_q, before_v, a.objective, k):
        print(line)
    print(f"        ({sc.layout.n} tugs, the scenario's layout)")
    for line in _quality_line("after", after_q, pl.value, a.objective, k):
        print(line)
    print("layout  tug  x (m)     y (m)     alpha (deg)  u_max (N)")
    for i, (p, al, um) in enumerate(zip(pl.layout.points, pl.layout.alpha, pl.layout.u_max)):
        print(f"        {i:3d}  {p[0]:8.4f}  {p[1]:8.4f}  {math.degrees(al):10.2f}  {um:9.3g}")
    if pl.value <= 0.0:
        print(f"note: no layout of {N} tugs found that keeps force closure" +
              (f" after every loss of {k}" if k else "") + f"; in general position that needs {min_tugs(k)} tugs")
    if out_path:
        print(f"scenario written to {out_path} (run it: tugswarm simulate --scenario {out_path})")
    return 0


def _write(a, sc, pl, N: int) -> str:

    data = _scenario_data(a.scenario)
    data["name"] = f"{sc.name}-placed-{N}" + (f"-tolerate{a.tolerate}" if a.tolerate else "")
    data["description"] = (f"{sc.description} -- layout designed by tugswarm place ({a.objective}, {N} tugs"
                           + (f", tolerate {a.tolerate}" if a.tolerate else "") + f", seed {a.seed})")
    sw = data.setdefault("swarm", {})
    sw.pop("u_max", None)
    sw["tugs"] = [{"x": float(p[0]), "y": float(p[1]), "alpha_deg": float(_m.degrees(al)), "u_max": float(um)}
                  for p, al, um in zip(pl.layout.points, pl.layout.alpha, pl.layout.u_max)]
    dropped = []
    f = data.get("faults")
    if sc.layout.n != N and f:
        lst = f.get("lost", []) if isinstance(f, dict) else f
        def index(x):   # id = 1..N, or the legacy 0-based tug = K (engine.scenario reads both)
            if not isinstance(x, dict):
                return None
            v = x.get("id") if "id" in x else (x["tug"] + 1 if isinstance(x.get("tug"), int) else None)
            return v - 1 if isinstance(v, int) and not isinstance(v, bool) else None
        keep = [x for x in lst if index(x) is not None and index(x) < N]
        dropped = [x for x in lst if x not in keep]
        if isinstance(f, dict):
            f["lost"] = keep
        else:
            data["faults"] = keep
    head = [f"# Scenario {sc.name} with a layout designed by: tugswarm place --scenario {a.scenario} --tugs {N}"
            + (f" --tolerate {a.tolerate}" if a.tolerate else "") + f" --objective {a.objective} --seed {a.seed}",
            f"# objective {pl.value:.6g} ({'N' if a.objective == 'capability' else 'factor'}), capability "
            f"{pl.quality.capability:.6g} N, eq (6) {pl.quality.eq6:.6g}"]
    if dropped:
        head.append(f"# faults dropped (their tug does not exist with {N} tugs): {dropped}")
    p = Path(a.out)
    try:
        p.write_text("\n".join(head) + "\n\n" + toml_dumps(data))
    except OSError as e:
        raise PlaceError(f"{p}: cannot write it ({e.strerror or e})") from None
    try:
        load_scenario(str(p))
    except ScenarioError as e:  # pragma: no cover - the layout has closure by construction
        raise PlaceError(f"{p}: the written scenario does not load: {e}") from None
    return str(p)
