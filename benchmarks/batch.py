"""`python -m benchmarks.batch` (`./dev bench batch`): the batched engine's cost per tick, beside the single run.

For batches of 1, 8, 64 and 512 runs of paper-sim (each run with its own current, so no two runs share their
numbers): microseconds per tick of the whole batch and per run-tick, and the single-run engine's step
(`engine.sim.Simulation.step`) for scale. The campaign runner and the suite's engine tests pay the narrow
batches' figure (a batch of one is the per-tick overhead of NumPy's small-array calls). Reports, never asserts:
medians of `--repeats` timings of `--ticks` ticks after a warm-up (compare the columns of one run; to compare two
trees, run each one's copy alternately).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from console.machine import machine

__all__ = ["bench_batch", "main"]


def _scenarios(width: int, duration: float) -> list:
    from engine import load_scenario
    from engine.scenario import MissionConfig
    from engine.vessel import Vessel

    ps = load_scenario("paper-sim")
    ps = ps.with_(mission=MissionConfig(**{**ps.mission.__dict__, "duration": duration}))
    out = []
    for i in range(width):
        h = 2.0 * math.pi * i / max(width, 1)
        out.append(ps.with_(vessel=Vessel(ps.vessel.mass, ps.vessel.drag, (0.05 * math.cos(h), 0.05 * math.sin(h)))))
    return out


def bench_batch(widths: tuple[int, ...] = (1, 8, 64, 512), ticks: int = 400, repeats: int = 5) -> dict:
    """{"single_step_us", "batch": [{"runs", "tick_us", "run_tick_us"}]}: medians."""
    from engine import Simulation, load_scenario
    from engine.batch import BatchSimulation

    def per_tick(step) -> float:
        """Median seconds per call of step over `repeats` timings of `ticks` calls, after 200 to warm up."""
        for _ in range(200):
            step()
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(ticks):
                step()
            ts.append((time.perf_counter() - t0) / ticks)
        return float(np.median(ts))

    single = per_tick(Simulation(load_scenario("paper-sim")).step)
    rows = []
    for w in widths:
        dur = (200 + ticks * repeats + 10) / 100.0  # paper-sim steps at 100 Hz
        m = per_tick(BatchSimulation(_scenarios(w, dur)).step)
        rows.append({"runs": w, "tick_us": m * 1e6, "run_tick_us": m * 1e6 / w})
    return {"single_step_us": single * 1e6, "batch": rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.batch", description=__doc__.split("\n\n")[0])
    ap.add_argument("--widths", default="1,8,64,512", help="batch widths (runs side by side), comma-separated")
    ap.add_argument("--ticks", type=int, default=400, help="ticks per timing")
    ap.add_argument("--repeats", type=int, default=5, help="timings per width (the median is reported)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    a = ap.parse_args(argv)
    try:
        widths = tuple(int(x) for x in a.widths.split(",") if x.strip())
    except ValueError:
        ap.error(f"--widths must be comma-separated integers, got {a.widths!r}")
    if not widths or min(widths) < 1:
        ap.error("--widths: every width must be at least 1")
    res = bench_batch(widths, a.ticks, a.repeats) | {"machine": machine()}
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"machine: {res['machine']}")
    print(f"single run (Simulation.step): {res['single_step_us']:8.1f} us per tick")
    print(f"  {'runs':>6} {'us/tick':>10} {'us/run-tick':>12}")
    for r in res["batch"]:
        print(f"  {r['runs']:>6} {r['tick_us']:>10.1f} {r['run_tick_us']:>12.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
