"""`python -m benchmarks.engine` (`./dev bench engine`): figures measured side by side in one run on this machine:
allocation median latency (daqp, osqp, scipy bvls) at several swarm sizes, one full control step, the headless
simulation's real-time factor with recording on; then placement (benchmarks/placement.py): N = 12 tolerating one
loss, a re-grasp plan, the heat map, and the layouts found on the paper's hull. Reports, never asserts.

Benchmarks measure wall time with perf_counter and report medians (the machines are shared and noisy: compare
the columns of one run, not runs on different days).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from console.machine import machine

__all__ = ["bench_control_step", "bench_simulate", "machine", "main", "run_bench"]


def bench_control_step(repeats: int = 20000) -> dict:
    """One full control step of paper-sim (sense, control (14), adapt (15), allocate (20), RK4), median us.

    Also with estimated velocities (backward difference + low-pass), the Section VI path."""
    from engine import Simulation, load_scenario

    out = {}
    for label, sc in (("paper-sim", load_scenario("paper-sim")),
                      ("paper-sim, estimated velocity",
                       load_scenario("paper-sim").with_(sensor=load_scenario("paper-experiment").sensor))):
        sim = Simulation(sc, duration=(repeats + 400) / sc.rate_hz)
        for _ in range(200):  # warm up caches and the allocator's active set
            sim.step()
        ts = np.empty(repeats)
        pc = time.perf_counter
        step = sim.step
        for i in range(repeats):
            t0 = pc()
            step()
            ts[i] = pc() - t0
        out[label] = float(np.median(ts) * 1e6)
    return out


def bench_simulate(scenario: str = "paper-sim", repeats: int = 3) -> dict:
    """Wall time of a whole `simulate` run with recording on (the best of `repeats`), and the real-time factor."""
    from console.recording import Recorder
    from engine import Simulation, load_scenario

    sc = load_scenario(scenario)
    walls = []
    with tempfile.TemporaryDirectory() as d:
        for i in range(repeats):
            t0 = time.perf_counter()
            sim = Simulation(sc)
            rec = Recorder(Path(d) / f"bench{i}.mcap", sc.to_dict())
            L = sim.log

            def on_block(a, b, rec=rec, L=L):
                rec.control_block(L.t[a:b], L.pose[a:b], L.pose_desired[a:b], L.velocity[a:b],
                                  L.wrench_command[a:b], L.wrench_allocated[a:b], L.thrust[a:b],
                                  L.drag_estimate[a:b])

            sim.run(on_block=on_block, block=200)
            rec.close()
            walls.append(time.perf_counter() - t0)
    wall = min(walls)
    return {"scenario": scenario, "sim_s": sim.duration, "rate_hz": sim.rate_hz, "wall_s": wall,
            "real_time_factor": sim.duration / wall}


def run_bench(sizes=(6, 24, 100, 1000), quick: bool = False, progress: bool = True) -> dict:
    from benchmarks.allocation import bench_allocators

    say = (lambda *a: print(*a, flush=True)) if progress else (lambda *a: None)
    say(f"machine: {machine()}")
    say("allocation: median latency per warm-started solve (us)")
    alloc = bench_allocators(sizes=tuple(sizes), repeats=100 if quick else 300)
    names = [k for k in alloc[0] if k != "N"]
    say(f"  {'N':>6} " + " ".join(f"{n.removesuffix('_us'):>12}" for n in names))
    for row in alloc:
        say(f"  {row['N']:>6} " + " ".join(f"{row[n]:>12.1f}" if row.get(n) is not None else f"{'-':>12}"
                                          for n in names))
    step = bench_control_step(2000 if quick else 20000)
    say("control step (sense, control, adapt, allocate, RK4), median us")
    for k, v in step.items():
        say(f"  {k:<34} {v:8.1f}")
    simr = bench_simulate(repeats=1 if quick else 3)
    say(f"simulate {simr['scenario']} ({simr['sim_s']:g} s at {simr['rate_hz']:g} Hz, recording on): "
        f"{simr['wall_s']:.3f} s wall, {simr['real_time_factor']:.0f}x real time")
    return {"machine": machine(), "allocation_us": alloc, "control_step_us": step, "simulate": simr}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.engine", description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="6,24,100,1000", help="swarm sizes for the allocation table")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions (for a smoke run)")
    ap.add_argument("--no-placement", action="store_true", help="skip the placement benchmark")
    a = ap.parse_args(argv)
    try:
        sizes = [int(x) for x in a.sizes.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--sizes must be comma-separated integers, got {a.sizes!r}")
    if not sizes or any(n < 4 for n in sizes):
        ap.error("--sizes: every swarm size must be at least 4")
    res = run_bench(sizes, quick=a.quick, progress=not a.json)
    if not a.no_placement:
        from benchmarks import placement as bp
        if a.json:
            res = res | {"placement": bp.run(1 if a.quick else 3, seeds=(0,) if a.quick else (0, 1, 2))}
        else:
            print()
            bp.main(["--reps", "1"] + (["--quick"] if a.quick else []))
    if a.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
