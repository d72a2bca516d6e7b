"""`python -m benchmarks.placement`: placement design and re-grasp planning, timed; the layouts found on the
paper's hull beside the paper's layout (23). Reports, never asserts.

Figures: wall and CPU time (process time, which is what a busy shared machine does not inflate) of
  * placement for N = 12 with tolerate = 1 (target <= 2 s),
  * a re-grasp plan: the paper layout with tug 4 (index 3) lost, five survivors (target <= 100 ms),
  * the heat map (engine.placement.heat_map: what one more tug at each station adds, exact, tolerate 0 and 1)
    for the paper layout, its five survivors and the designed 12-tug layout (target <= 100 ms),
and, on the paper-sim hull (capability objective, moments / 0.6 m, 50 N tugs, default spacing), the layouts for
N = 6, 8, 12 intact and with tolerate = 1 (capability, eq (6), worst single loss), over several seeds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from engine import PAPER_LAYOUT, Hull, Layout
from engine.placement import default_length, heat_map, layout_quality, place, plan_regrasp


def _machine() -> dict:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": cpu, "loadavg": list(os.getloadavg()), "python": platform.python_version(),
            "numpy": np.__version__}


def _timed(fn, reps: int):
    wall, cpu, out = [], [], None
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return out, float(np.median(wall)), float(np.median(cpu))


def paper_layout() -> Layout:
    r, th, al = np.array(PAPER_LAYOUT).T
    return Layout.polar(r, np.radians(th), np.radians(al), 50.0)


def run(reps: int = 3, seeds=(0, 1, 2)) -> dict:
    hull = Hull.paper_sim()
    L = default_length(hull)
    res: dict = {"machine": _machine()}
    pl, w, c = _timed(lambda: place(hull, [50.0] * 12, tolerate=1, seed=0), reps)
    res["place_n12_tolerate1"] = {"wall_s": w, "cpu_s": c, "value_n": pl.value, "target_s": 2.0}
    mask = np.ones(6, bool)
    mask[3] = False
    rg, w, c = _timed(lambda: plan_regrasp(hull, paper_layout(), mask, speed=0.5), max(reps, 5))
    res["regrasp_plan"] = {"wall_ms": 1e3 * w, "cpu_ms": 1e3 * c, "target_ms": 100.0,
                           "capability_after_n": rg.capability_after, "transit_m": rg.transit_m,
                           "duration_s_at_0.5_m_s": rg.duration}
    hm = []
    for label, lay, av in (("paper N=6", paper_layout(), None), ("paper, tug 4 lost", paper_layout(), mask),
                           ("designed N=12", pl.layout, None)):
        for k in (0, 1):
            h, w, c = _timed(lambda lay=lay, av=av, k=k: heat_map(hull, lay, av, tolerate=k), max(reps, 10))
            hm.append({"layout": label, "tolerate": k, "wall_ms": 1e3 * w, "cpu_ms": 1e3 * c, "stations": int(h.s.size),
                       "base_n": h.base, "max_gain_n": float(h.gain.max()), "max_soft_gain_n": float(h.soft_gain.max()),
                       "best_point": h.points[h.best].round(3).tolist(), "target_ms": 100.0})
    res["heat_map"] = hm
    q = layout_quality(paper_layout(), L)
    res["paper"] = {"n": 6, "capability_n": q.capability, "eq6": q.eq6,
                    "worst_loss_capability_n": min(q.loss_capability)}
    rows = []
    for n in (5, 6, 8, 12):
        for k in (0, 1):
            if n == 5 and k == 0:
                continue
            vals, best = [], None
            for s in seeds:
                p = place(hull, [50.0] * n, tolerate=k, seed=s)
                vals.append(p.value)
                if best is None or p.value > best.value:
                    best = p
            assert best is not None
            bq = best.quality
            rows.append({"n": n, "tolerate": k, "values_by_seed": vals, "best": best.value, "seed": best.seed,
                         "points": best.layout.points.round(4).tolist(),
                         "capability_n": bq.capability, "eq6": bq.eq6,
                         "worst_loss_capability_n": min(bq.loss_capability), "worst_tug": bq.worst,
                         "theta_deg": np.degrees(best.layout.theta).round(2).tolist(),
                         "alpha_deg": np.degrees(best.layout.alpha).round(2).tolist(), "spacing_m": best.spacing})
    res["layouts"] = rows
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.placement", description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one seed for the layouts table (a smoke run)")
    a = ap.parse_args(argv)
    r = run(a.reps, seeds=(0,) if a.quick else (0, 1, 2))
    if a.json:
        print(json.dumps(r))
        return 0
    m = r["machine"]
    print(f"machine: {m['nproc']} x {m['cpu']}, load average {', '.join(f'{x:.2f}' for x in m['loadavg'])}")
    p = r["place_n12_tolerate1"]
    print(f"place N=12 tolerate=1     wall {p['wall_s']:.2f} s  cpu {p['cpu_s']:.2f} s  (target <= 2 s)  "
          f"objective {p['value_n']:.2f} N")
    g = r["regrasp_plan"]
    print(f"re-grasp plan (5 of 6)    wall {g['wall_ms']:.0f} ms  cpu {g['cpu_ms']:.0f} ms  (target <= 100 ms)  "
          f"capability 0 -> {g['capability_after_n']:.1f} N, transit {g['transit_m']:.2f} m")
    for h in r["heat_map"]:
        print(f"heat map {h['layout']:<18} tolerate {h['tolerate']}  wall {h['wall_ms']:5.1f} ms  cpu {h['cpu_ms']:5.1f} ms"
              f"  (target <= 100 ms)  {h['stations']} stations, base {h['base_n']:.1f} N, one more tug adds up to "
              f"{h['max_gain_n']:.1f} N (soft {h['max_soft_gain_n']:.1f})")
    pp = r["paper"]
    print(f"paper layout (23), N=6    capability {pp['capability_n']:.2f} N  eq (6) {pp['eq6']:.2f}  "
          f"worst single loss {pp['worst_loss_capability_n']:.2f} N")
    print("N  tolerate  objective (N) by seed          capability  eq (6)  worst loss (N)")
    for row in r["layouts"]:
        print(f"{row['n']:<3d}{row['tolerate']:<10d}{' '.join(f'{v:7.2f}' for v in row['values_by_seed']):32}"
              f"{row['capability_n']:9.2f}  {row['eq6']:6.2f}  {row['worst_loss_capability_n']:8.2f}")
    print("layouts found (best seed), contacts (x, y) m / push direction deg:")
    for row in r["layouts"]:
        if row["n"] in (6, 8, 12):
            pts = "  ".join(f"({x:+.3f}, {y:+.3f}) {a:.0f}" for (x, y), a in zip(row["points"], row["alpha_deg"]))
            print(f"  N={row['n']} tolerate={row['tolerate']} seed {row['seed']}: {pts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
