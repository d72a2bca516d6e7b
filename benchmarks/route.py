"""`python -m benchmarks.route`: the route planner (engine.route_plan) and the route check (engine.zones) timed.
Reports, never asserts.

Figures: wall and CPU time (process time, which a busy shared machine inflates less) of
  * planning a route corner to corner across a 120 m x 120 m area with 5, 10, 20 (target <= 50 ms) and 40
    random no-go zones (rectangles and concave pentagons, margin 1 m) for an 8 m x 3 m barge,
  * checking the planned route whole (every leg planned on the straight track line, its swept hull against the
    area and every zone: what POST /api/route does before anything moves).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np

from engine import Hull
from engine.route_plan import plan_route
from engine.trajectory import Trajectory, Unreachable, straight_axes
from engine.zones import Chart, Zone, check_trajectory

AREA = ((-10.0, -10.0), (110.0, -10.0), (110.0, 110.0), (-10.0, 110.0))
HULL = Hull.rectangle(8.0, 3.0).vertices


def random_chart(seed: int, n: int, margin: float = 1.0) -> Chart:
    rng = np.random.default_rng(seed)
    zones = []
    for k in range(n):
        c = rng.uniform(10, 90, 2)
        w, h = rng.uniform(2, 10, 2)
        a = rng.uniform(0, math.pi)
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        pts = (np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2) @ R.T + c
        if rng.random() < 0.3:
            pts = np.vstack([pts[:2], (pts[2] + pts[3]) / 2 + 0.3 * (pts[0] - pts[3]), pts[3:]])
        zones.append(Zone(f"z{k}", tuple(map(tuple, pts)), margin))
    return Chart(AREA, tuple(zones))


def check_route(chart: Chart, points, psi: float = 0.0) -> int:
    """Plan and check every leg as the console does; the number of legs."""
    pose = (points[0][0], points[0][1], psi)
    for x, y in points[1:]:
        goal = (x, y, psi)
        tr = Trajectory(0.0, pose, goal, straight_axes(pose, goal, (1, 1, 0.1), (0.1, 0.1, 0.0175)))
        check_trajectory(chart, HULL, tr, "leg")
        pose = goal
    return len(points) - 1


def _time(f, reps: int) -> tuple[dict, Any]:
    wall, cpu, out = [], [], None
    for _ in range(reps):
        w0, c0 = time.perf_counter(), time.process_time()
        out = f()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    w, c = np.array(wall) * 1e3, np.array(cpu) * 1e3
    return {"wall_ms_median": float(np.median(w)), "wall_ms_min": float(w.min()),
            "cpu_ms_median": float(np.median(c)), "cpu_ms_min": float(c.min())}, out


def run(sizes=(5, 10, 20, 40), seeds: int = 5, reps: int = 3) -> list[dict]:
    rows = []
    for n in sizes:
        for seed in range(seeds):
            chart = random_chart(seed, n)
            try:
                plan_route(chart, HULL, (-4.0, -4.0), (104.0, 104.0))   # warm
                t_plan, r = _time(lambda c=chart: plan_route(c, HULL, (-4.0, -4.0), (104.0, 104.0)), reps)
            except Unreachable as e:
                rows.append({"zones": n, "seed": seed, "error": str(e)})
                continue
            t_check, legs = _time(lambda c=chart, pts=r.points: check_route(c, pts), reps)
            rows.append({"zones": n, "seed": seed, "legs": legs, "length_m": r.length_m,
                         "plan": t_plan, "check": t_check})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.route", description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--quick", action="store_true", help="20 zones, one seed, one repetition")
    a = ap.parse_args(argv)
    rows = run((20,), 1, 1) if a.quick else run()
    if a.json:
        print(json.dumps({"rows": rows}))
        return 0
    print("route planner and route check (wall / CPU ms, median over seeds of the median of 3 runs)")
    for n in sorted({r["zones"] for r in rows}):
        ok = [r for r in rows if r["zones"] == n and "plan" in r]
        if not ok:
            print(f"  {n:3d} zones: no route")
            continue
        med = {k: float(np.median([r[p]["wall_ms_median" if k.endswith("w") else "cpu_ms_median"]
                                  for r in ok])) for k, p in (("pw", "plan"), ("pc", "plan"),
                                                              ("cw", "check"), ("cc", "check"))}
        legs = np.median([r["legs"] for r in ok])
        target = "  (target <= 50 ms)" if n == 20 else ""
        print(f"  {n:3d} zones: plan {med['pw']:7.1f} / {med['pc']:7.1f} ms{target}; check of the route "
              f"({legs:.0f} legs) {med['cw']:7.1f} / {med['cc']:7.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
