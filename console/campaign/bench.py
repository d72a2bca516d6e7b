"""The campaign benchmark (`tugswarm campaign --bench`): batched against one-at-a-time runs."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

import numpy as np

from console import data_dir
from console.machine import machine
from engine import Simulation
from engine.batch import BatchSimulation

from .run import _chunks, run_chunk
from .spec import CampaignError, load_campaign

# --------------------------------------------------------------------------------------------------------------
# benchmark


def _bench_scenarios(n: int):
    c = load_campaign(_builtin_campaign("paper-sim-current"))
    return c, [c.scenario(i) for i in range(min(n, c.n_runs))]


def _builtin_campaign(name: str) -> Path:
    p = data_dir("campaigns") / f"{name}.toml"
    if not p.is_file():
        raise CampaignError(f"{p}: the example campaign is missing")
    return p


def run_bench(quick: bool = False, out=print) -> dict:
    """Batched vs single-run throughput, and scaling with Dask workers, measured side by side in one run."""

    n_batch = 200 if quick else 1000
    n_single = 3 if quick else 10
    c, scs = _bench_scenarios(n_batch)
    out(f"machine: {machine()}; load average {os.getloadavg()[0]:.1f} (other processes share the cores)")
    out(f"scenarios: the first {len(scs)} runs of campaign {c.name} (paper-sim path, {scs[0].mission.duration:g} s at "
        f"{scs[0].rate_hz:g} Hz, current and a tug loss varied)")
    pick = np.linspace(0, len(scs) - 1, n_single).round().astype(int)
    t = time.perf_counter()
    for i in pick:
        Simulation(scs[i]).run()
    single = (time.perf_counter() - t) / n_single
    out(f"single runs (engine.sim.Simulation, one after another): {single:.3f} s/run over {n_single} runs spread over "
        f"the set; {len(scs)} runs would take {single * len(scs):.0f} s (extrapolated)")
    t = time.perf_counter()
    BatchSimulation(scs).run()
    batch = time.perf_counter() - t
    ratio = single * len(scs) / batch
    out(f"batched ({len(scs)} runs stepped at once): {batch:.1f} s = {len(scs) / batch:.1f} runs/s "
        f"-> {ratio:.1f}x the throughput of single runs")
    res = {"machine": machine(), "runs_batched": len(scs), "single_s_per_run": single, "single_runs_timed": n_single,
           "batch_wall_s": batch, "batch_runs_per_s": len(scs) / batch, "speedup": ratio}
    # Scaling on a real local Dask cluster: the same chunks with 1 and 2 workers.

    from distributed import Client, LocalCluster  # lazy: heavy, only this step needs it
    n_chunks, size = (4, 50) if quick else (4, 250)
    chunks = _chunks(list(range(n_chunks * size)), size)
    scal = {}
    for nw in (1, 2):
        with LocalCluster(n_workers=nw, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=logging.ERROR) as cl, Client(cl) as client:
            client.submit(run_chunk, c, [0]).result()  # warm the workers (imports)
            t = time.perf_counter()
            futs = [client.submit(run_chunk, c, ch, pure=False) for ch in chunks]
            client.gather(futs)
            wall = time.perf_counter() - t
        scal[nw] = wall
        out(f"local Dask cluster, {nw} worker(s): {n_chunks} chunks of {size} runs in {wall:.1f} s = "
            f"{n_chunks * size / wall:.1f} runs/s")
    res["cluster"] = {"chunks": n_chunks, "chunk_size": size, "wall_s": scal, "scaling_2_vs_1": scal[1] / scal[2]}
    out(f"scaling 1 -> 2 workers: {scal[1] / scal[2]:.2f}x (the machine has {os.cpu_count()} cores; load average "
        f"now {os.getloadavg()[0]:.1f})")
    return res
