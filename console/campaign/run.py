"""Running a campaign: chunks of runs stepped together by `engine.batch` (here, in local processes, or on a
Dask cluster), the output directory (`Store`: fingerprint, one Parquet part per finished chunk, resumable) and
the results table."""

from __future__ import annotations

import json
import logging
import math
import multiprocessing as mp
import os
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from engine.batch import simulate_batch
from engine.metrics import RUN_METRICS, empty_metrics

from .plots import make_plots
from .spec import FORMAT_VERSION, PARAMETERS, Campaign, CampaignError
from .summary import summarize, write_summary

# --------------------------------------------------------------------------------------------------------------
# running a chunk (on a worker)


def _row(c: Campaign, i: int, params: dict, res: dict) -> dict:
    row = {"run": i}
    for n in c.param_names:
        row[n] = params[n]
    row["sensor.seed"] = params["sensor.seed"]
    row.update(res)
    return row


def run_chunk(c: Campaign, runs, progress=None) -> tuple[list[dict], dict]:
    """Simulate the runs `runs` of campaign c in one batch: (rows, {"wall_s", "worker"}). Never raises for a
    run's sake: a run whose scenario is invalid, whose goal is refused or that raises while stepping is a row
    with status "error" / "refused" and the message (a batch that raises is re-run one run at a time to find
    the run at fault). progress(fraction) is called as the batch steps (in this process only)."""

    t0 = time.perf_counter()
    runs = [int(i) for i in runs]
    rows: dict[int, dict] = {}
    ok, scs, prm = [], [], {}
    for i in runs:
        p = c.params(i)
        prm[i] = p
        try:
            scs.append(c.scenario(i, p))
            ok.append(i)
        except Exception as e:
            rows[i] = _row(c, i, p, dict(status="error", error=f"{type(e).__name__}: {e}", **empty_metrics()))
    if ok:
        try:
            cb = None if progress is None else (lambda k, n: progress(k / n))
            res = simulate_batch(scs, criteria=c.criteria, on_block=cb)
        except Exception:
            res = []
            for sc in scs:
                try:
                    res.append(simulate_batch([sc], criteria=c.criteria)[0])
                except Exception as e:
                    res.append(dict(status="error", error=f"{type(e).__name__}: {e}", **empty_metrics()))
        for i, r in zip(ok, res):
            rows[i] = _row(c, i, prm[i], r)
    info = {"wall_s": time.perf_counter() - t0, "worker": f"{os.uname().nodename}:{os.getpid()}"}
    return [rows[i] for i in runs], info


# --------------------------------------------------------------------------------------------------------------
# the output directory


def _schema(c: Campaign):
    import pyarrow as pa  # lazy: heavy, only this step needs it


    types = {"float": pa.float64(), "int": pa.int64(), "str": pa.string()}
    fields = [pa.field("run", pa.int64())]
    for n in c.param_names:
        fields.append(pa.field(n, types[PARAMETERS[n].kind]))
    if "sensor.seed" not in c.param_names:
        fields.append(pa.field("sensor.seed", pa.int64()))
    fields += [pa.field("status", pa.string()), pa.field("error", pa.string())]
    for m in RUN_METRICS:
        fields.append(pa.field(m, pa.bool_() if m in ("success", "reached", "closure_lost", "plan_slowed")
                               else pa.float64()))
    return pa.schema(fields)


class Store:
    """The output directory: manifest.json, parts/ (one Parquet file per finished chunk), progress.log, and at
    the end results.parquet, summary.json, summary.md and the plots."""

    def __init__(self, out: Path, c: Campaign, *, fresh: bool = False) -> None:
        self.out, self.c = Path(out), c
        self.parts = self.out / "parts"
        fp = c.fingerprint()
        man = self.out / "manifest.json"
        try:
            if fresh and self.out.exists():
                for p in list(self.parts.glob("*")) if self.parts.exists() else []:
                    p.unlink()
                for name in ("results.parquet", "manifest.json", "progress.log"):
                    (self.out / name).unlink(missing_ok=True)
            self.parts.mkdir(parents=True, exist_ok=True)
            if man.exists():
                try:
                    old = json.loads(man.read_text())
                except (OSError, ValueError):
                    old = {}
                if old.get("fingerprint") != fp:
                    raise CampaignError(
                        f"{self.out}: holds the results of another campaign or version of it ({old.get('name')!r}, "
                        f"fingerprint {old.get('fingerprint')}; this one is {fp}): choose another -o, or pass --fresh "
                        f"to discard them")
            else:
                man.write_text(json.dumps({"name": c.name, "fingerprint": fp, "runs": c.n_runs,
                                           "format": FORMAT_VERSION, "source": c.source,
                                           "columns": c.columns}, indent=1) + "\n")
                (self.out / "campaign.toml").write_text(c.text or "")
            gi = self.out / ".gitignore"
            if not gi.exists():
                gi.write_text("# campaign output: not for version control\n*\n")
            for p in self.parts.glob(".*.tmp"):
                p.unlink()
        except OSError as e:
            raise CampaignError(f"{self.out}: cannot use it as the output directory ({e.strerror or e})") from None
        self.schema = _schema(c)

    def finished(self) -> set[int]:
        import pyarrow.parquet as pq  # lazy: heavy, only this step needs it
        done: set[int] = set()
        for p in sorted(self.parts.glob("part-*.parquet")):
            try:
                done.update(pq.read_table(p, columns=["run"]).column("run").to_pylist())
            except Exception:
                p.unlink(missing_ok=True)
        return done

    def write(self, rows: list[dict]) -> Path:
        import pyarrow as pa  # lazy: heavy, only this step needs it
        import pyarrow.parquet as pq  # lazy: heavy, only this step needs it
        runs = [r["run"] for r in rows]
        name = f"part-{min(runs):08d}-{max(runs):08d}-{len(runs)}.parquet"
        tmp = self.parts / f".{name}.{os.getpid()}.tmp"
        pq.write_table(pa.Table.from_pylist(rows, schema=self.schema), tmp)
        os.replace(tmp, self.parts / name)
        return self.parts / name

    def log(self, line: str) -> None:
        with open(self.out / "progress.log", "a") as f:
            f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {line}\n")

    def assemble(self):
        import pyarrow as pa  # lazy: heavy, only this step needs it
        import pyarrow.compute as pc  # lazy: heavy, only this step needs it
        import pyarrow.parquet as pq  # lazy: heavy, only this step needs it
        tables = [pq.read_table(p, schema=self.schema) for p in sorted(self.parts.glob("part-*.parquet"))]
        t = pa.concat_tables(tables) if tables else self.schema.empty_table()
        t = t.take(pc.sort_indices(t, sort_keys=[("run", "ascending")]))
        runs = t.column("run").to_numpy()
        if runs.size and np.any(np.diff(runs) == 0):  # the same run in two parts (a chunk re-run): keep one
            keep = np.concatenate([[True], np.diff(runs) != 0])
            t = t.filter(pa.array(keep))
        pq.write_table(t, self.out / "results.parquet")
        return t


def read_results(path: str | Path):
    """The results table of a campaign output directory (or a results.parquet), as a pyarrow Table."""
    import pyarrow.parquet as pq  # lazy: heavy, only this step needs it
    p = Path(path)
    return pq.read_table(p / "results.parquet" if p.is_dir() else p)


# --------------------------------------------------------------------------------------------------------------
# running a campaign


def _chunks(todo: list[int], size: int) -> list[list[int]]:
    return [todo[a:a + size] for a in range(0, len(todo), size)]


def default_chunk_size(n_runs: int, workers: int) -> int:
    """Big enough for the batch to pay (a run costs about 6x less stepped among 1,000 than among 50), small
    enough for two chunks per worker (some load balance, progress, and at most one chunk per worker lost to an
    interruption). It decides nothing in the table."""
    return int(min(1000, max(16, math.ceil(n_runs / (2 * max(1, workers))))))


class _Serial:
    """The executor for --workers 1: runs chunks here, in order, when asked for their results."""

    def __init__(self):
        self.jobs = []

    def submit(self, fn, *args):
        self.jobs.append((fn, args))
        return len(self.jobs) - 1

    def results(self, handles):
        for h in handles:
            fn, args = self.jobs[h]
            try:
                yield h, fn(*args), None
            except Exception as e:
                yield h, None, e

    def close(self, cancel=False):
        pass


def _watch_parent(parent: int) -> None:
    """In a pool worker: exit when the campaign process is gone (killed), instead of computing for nobody."""

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


class _Pool:
    """--workers N: N local processes (spawned, so no state is inherited; they exit if this process dies)."""

    def __init__(self, n: int):
        self.ex = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"), initializer=_watch_parent,
                                      initargs=(os.getpid(),))

    def submit(self, fn, *args):
        return self.ex.submit(fn, *args)

    def results(self, handles):
        for f in as_completed(handles):
            e = f.exception()
            yield f, (None if e else f.result()), e

    def close(self, cancel=False):
        if cancel:
            for p in list(getattr(self.ex, "_processes", {}).values()):
                p.terminate()
        self.ex.shutdown(wait=not cancel, cancel_futures=cancel)


class _Dask:
    """--cluster ADDRESS (a running scheduler) or --cluster local (a LocalCluster of --workers processes)."""

    def __init__(self, address: str, workers: int):

        from distributed import Client, LocalCluster  # lazy: heavy, only this step needs it
        self.cluster = None
        try:
            if address == "local":
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.ERROR)
                self.client = Client(self.cluster)
            else:
                self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise CampaignError(f"--cluster {address}: cannot reach a Dask scheduler there ({e})") from None
        self.n_workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def results(self, handles):
        from distributed import as_completed  # lazy: heavy, only this step needs it
        for f in as_completed(handles):
            try:
                yield f, f.result(), None
            except Exception as e:
                yield f, None, e

    def close(self, cancel=False):
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def run_campaign(c: Campaign, out: str | Path, *, workers: int | None = None, cluster: str | None = None,
                 chunk_size: int | None = None, fresh: bool = False, progress: bool = True) -> dict:
    """Run (or resume) campaign c into the directory `out`; returns a report: runs, already_done, executed
    (runs simulated by this call), failed, refused, success_rate, wall_s, paths. Raises CampaignError for an
    unusable directory or cluster; KeyboardInterrupt leaves every finished chunk in place for a rerun."""
    t0 = time.perf_counter()
    store = Store(Path(out), c, fresh=fresh)
    done = store.finished()
    todo = [i for i in range(c.n_runs) if i not in done]
    nw = workers or os.cpu_count() or 1
    ex: _Dask | _Pool | _Serial | None = None
    if todo:
        if cluster:
            ex = _Dask(cluster, nw)
            nw = ex.n_workers
        elif nw > 1 and len(todo) > 1:
            ex = _Pool(nw)
        else:
            ex = _Serial()
    size = chunk_size or c.chunk_size or default_chunk_size(c.n_runs, nw)
    chunks = _chunks(todo, size)
    store.log(f"start: {c.n_runs} runs, {len(done)} already done, executing {len(todo)} in {len(chunks)} chunks "
              f"of up to {size} on {'cluster ' + cluster if cluster else f'{nw} local worker(s)'}")
    bar = None
    if progress:
        from tqdm import tqdm  # lazy: heavy, only this step needs it
        bar = tqdm(total=c.n_runs, initial=len(done), unit="run", desc=f"campaign {c.name}", file=sys.stderr,
                   dynamic_ncols=True, mininterval=0.5, smoothing=0.1, disable=None,
                   bar_format="{l_bar}{bar}| {n:.0f}/{total_fmt} runs [{elapsed}<{remaining}, {rate_fmt}]")
    executed = 0
    interrupted = False
    try:
        if chunks:
            assert ex is not None   # chunks come from todo
            credit = [0.0]  # runs' worth of progress shown for the chunk running in this process

            def tick(frac, n):
                if bar is not None:
                    step = frac * n - credit[0]
                    if step > 0:
                        bar.update(step)
                        credit[0] += step

            if isinstance(ex, _Serial):
                handles = {ex.submit(run_chunk, c, ch, (lambda f, n=len(ch): tick(f, n))): ch for ch in chunks}
            else:
                handles = {ex.submit(run_chunk, c, ch): ch for ch in chunks}
            for h, out_, err in ex.results(list(handles)):
                ch = handles[h]
                if err is not None:  # the whole task failed (a worker died): its runs are errors
                    rows = [_row(c, i, c.params(i), dict(status="error", error=f"task failed: "
                                                          f"{type(err).__name__}: {err}", **empty_metrics()))
                            for i in ch]
                    info = {"wall_s": float("nan"), "worker": "?"}
                else:
                    rows, info = out_
                store.write(rows)
                executed += len(rows)
                store.log(f"chunk runs {ch[0]}..{ch[-1]}: {len(rows)} runs in {info['wall_s']:.2f} s on {info['worker']}")
                if bar is not None:
                    bar.update(len(rows) - credit[0])
                    credit[0] = 0.0
    except KeyboardInterrupt:
        interrupted = True
        store.log(f"interrupted after executing {executed} runs")
        raise
    finally:
        if bar is not None:
            bar.close()
        if ex is not None:
            ex.close(cancel=interrupted)
    if todo:
        store.log(f"done: executed {executed} runs in {time.perf_counter() - t0:.1f} s")
    table = store.assemble()
    summ = summarize(table, c)
    write_summary(store.out, summ)
    plots = make_plots(table, c, store.out)
    return {"campaign": c.name, "runs": c.n_runs, "already_done": len(done), "executed": executed,
            "ok": summ["counts"]["ok"], "failed": summ["counts"]["error"], "refused": summ["counts"]["refused"],
            "success_rate": summ["success_rate"], "wall_s": time.perf_counter() - t0, "chunk_size": size,
            "workers": nw, "cluster": cluster, "out": str(store.out),
            "results": str(store.out / "results.parquet"), "summary": str(store.out / "summary.md"),
            "plots": [str(p) for p in plots]}
