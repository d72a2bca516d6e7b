"""`tugswarm campaign` / `python -m console.campaign`: the command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from engine import ScenarioError

from .bench import run_bench
from .export import export_row
from .run import run_campaign
from .spec import CampaignError, load_campaign

# --------------------------------------------------------------------------------------------------------------
# command line


def add_campaign_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `campaign` command to an argparse subparsers object (as console.cli does)."""
    s = subparsers.add_parser(
        "campaign", help="run thousands of simulated runs with parameters varied (batched, parallel, resumable)",
        description="Run a campaign file: every run of a base scenario with its parameters varied, stepped in "
                    "batches, on local processes or a Dask cluster, with a progress bar; writes one results table "
                    "(Parquet, one row a run), a summary and plots to the output directory. Rerunning the same "
                    "command resumes an interrupted campaign without redoing finished runs.")
    s.add_argument("file", nargs="?", metavar="FILE", help="campaign file (TOML; see campaigns/*.toml)")
    s.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: all cores; 1 runs in this process)")
    s.add_argument("--cluster", metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://host:8786), or 'local' for a local Dask cluster of --workers")
    s.add_argument("-o", "--out", metavar="DIR|FILE",
                   help="output directory (default: campaign-results/<name>); with --export-row, the scenario file")
    s.add_argument("--chunk-size", type=int, metavar="N", help="runs per batch/task (default: automatic)")
    s.add_argument("--fresh", action="store_true", help="discard the results already in the output directory")
    s.add_argument("--export-row", type=int, metavar="K",
                   help="write run K's scenario to -o FILE.toml, for `tugswarm simulate --scenario FILE.toml`")
    s.add_argument("--json", action="store_true", help="print the report as one JSON object on stdout")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--bench", action="store_true",
                   help="measure batched vs single-run throughput and scaling with Dask workers")
    s.add_argument("--quick", action="store_true", help="with --bench: a smaller benchmark")
    return s


def run_campaign_command(a) -> int:
    """The `campaign` command: 0 done, 2 bad input (one line on stderr), 130 interrupted."""

    def fail(msg: str) -> int:
        print(f"tugswarm: error: {msg}", file=sys.stderr)
        return 2

    try:
        if a.bench:
            res = run_bench(quick=a.quick, out=(lambda *_: None) if a.json else print)
            if a.json:
                print(json.dumps(res))
            return 0
        if not a.file:
            return fail("campaign: give a campaign FILE (or --bench)")
        if a.workers is not None and a.workers < 1:
            return fail("--workers must be at least 1")
        if a.chunk_size is not None and a.chunk_size < 1:
            return fail("--chunk-size must be at least 1")
        c = load_campaign(a.file)
        if a.export_row is not None:
            if not a.out:
                return fail("--export-row needs -o FILE.toml")
            if not 0 <= a.export_row < c.n_runs:
                return fail(f"--export-row: the campaign has runs 0..{c.n_runs - 1}, not {a.export_row}")
            p = export_row(c, a.export_row, a.out)
            if a.json:
                print(json.dumps({"run": a.export_row, "scenario": str(p)}))
            else:
                print(f"run {a.export_row} written to {p}; replay it with: tugswarm simulate --scenario {p}")
            return 0
        out = Path(a.out) if a.out else Path("campaign-results") / c.name
        rep = run_campaign(c, out, workers=a.workers, cluster=a.cluster, chunk_size=a.chunk_size, fresh=a.fresh,
                           progress=not a.quiet)
    except (CampaignError, ScenarioError) as e:
        return fail(str(e))
    except KeyboardInterrupt:
        print("tugswarm: interrupted; finished chunks are kept: rerun the same command to resume", file=sys.stderr)
        return 130
    if a.json:
        print(json.dumps(rep))
    else:
        print(f"campaign {rep['campaign']}: {rep['runs']} runs ({rep['already_done']} already done, {rep['executed']} "
              f"executed now) in {rep['wall_s']:.1f} s; {rep['ok']} ran, {rep['refused']} refused, {rep['failed']} "
              f"failed; success {rep['success_rate']:.1%}")
        print(f"results  {rep['results']}")
        print(f"summary  {rep['summary']}")
        for p in rep["plots"]:
            print(f"plot     {p}")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m console.campaign")
    sub = p.add_subparsers(dest="command")
    add_campaign_parser(sub)
    args = list(sys.argv[1:] if argv is None else argv)
    return run_campaign_command(p.parse_args(["campaign", *args]))


if __name__ == "__main__":
    sys.exit(main())
