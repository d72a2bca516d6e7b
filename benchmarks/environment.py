"""`python -m benchmarks.environment`: station keeping in current and wind, and the DP capability's cost.
Reports, never asserts.

Figures:
  * the final position and heading error of `tank-current` (paper-experiment in a current, camera noise) against
    the current speed (direction 031, toward (0.05, 0.03)), with the load estimate b_hat of (15b) on
    (gamma_bias 1) and off (gamma_bias 0, the paper's controller), all runs in one batch (engine.batch);
  * the capability table (engine.capability: 36 directions intact and after every single loss) compute time,
    wall and CPU, for the tank's six tugs and twelve (target: recomputed within 5 ms).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time

import numpy as np

from engine import load_scenario
from engine.batch import BatchSimulation
from engine.capability import current_capability
from engine.vessel import Vessel


def sweep(speeds) -> list[dict]:
    base = load_scenario("tank-current")
    d = np.array([0.05, 0.03]) / math.hypot(0.05, 0.03)
    scs, keys = [], []
    for s in speeds:
        for on in (True, False):
            v = Vessel(base.vessel.mass, base.vessel.drag, tuple(s * d), (0.0, 0.0, 0.0))
            c = dataclasses.replace(base.controller, gamma_bias=(1.0, 1.0, 1.0) if on else (0.0, 0.0, 0.0))
            scs.append(base.with_(vessel=v, controller=c))
            keys.append((s, on))
    res = BatchSimulation(scs).run()
    return [{"current_mps": s, "estimate": on, "final_position_error_m": r["final_position_error_m"],
             "final_heading_error_deg": r["final_heading_error_deg"], "success": r["success"],
             "peak_thrust_n": r["peak_thrust_n"]} for (s, on), r in zip(keys, res)]


def timing(B, u, drag, repeat: int) -> dict:
    current_capability(B, u, drag, 0.0)  # warm
    w, c = [], []
    for k in range(repeat):
        t0, p0 = time.perf_counter(), time.process_time()
        current_capability(B, u, drag, 10.0 * k)
        w.append(time.perf_counter() - t0)
        c.append(time.process_time() - p0)
    return {"tugs": int(B.shape[1]), "median_wall_ms": 1e3 * float(np.median(w)),
            "median_cpu_ms": 1e3 * float(np.median(c)), "p95_wall_ms": 1e3 * float(np.percentile(w, 95))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.environment", description=__doc__.split("\n")[0])
    ap.add_argument("--speeds", default="0,0.02,0.05,0.1,0.2,0.3,0.4", help="current speeds, m/s, comma-separated")
    ap.add_argument("--repeat", type=int, default=200, help="capability computations timed per layout")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    speeds = [float(x) for x in a.speeds.split(",")]
    t0 = time.perf_counter()
    rows = sweep(speeds)
    sweep_s = time.perf_counter() - t0
    sc = load_scenario("tank-current")
    B, u = sc.layout.B, sc.layout.u_max
    times = [timing(B, u, sc.vessel.drag, a.repeat), timing(np.hstack([B, B]), np.r_[u, u] / 2, sc.vessel.drag,
                                                           a.repeat)]
    if a.json:
        print(json.dumps({"sweep": rows, "sweep_wall_s": sweep_s, "capability": times}))
        return 0
    print("tank-current, current toward 031, 70 s regulation (batch of all runs, "
          f"{sweep_s:.1f} s wall)")
    print("current m/s   final error, estimate on   off          heading on / off deg   success on / off")
    for s in speeds:
        on = next(r for r in rows if r["current_mps"] == s and r["estimate"])
        off = next(r for r in rows if r["current_mps"] == s and not r["estimate"])
        print(f"  {s:8.3f}   {100 * on['final_position_error_m']:10.2f} cm   {100 * off['final_position_error_m']:8.2f} cm"
              f"   {on['final_heading_error_deg']:8.3f} / {off['final_heading_error_deg']:<8.3f}"
              f"     {on['success']!s:>5} / {off['success']!s}")
    print("capability table (36 directions, intact + every single loss):")
    for t in times:
        print(f"  {t['tugs']:2d} tugs: median {t['median_wall_ms']:.2f} ms wall ({t['median_cpu_ms']:.2f} ms CPU), "
              f"p95 {t['p95_wall_ms']:.2f} ms (target 5 ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
