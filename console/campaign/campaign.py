"""Campaigns: thousands of simulated runs of one scenario with its parameters varied, to plan a tow before anyone
gets wet (the time-domain counterpart of a DP capability study, DNV-ST-0111 level 3).

    tugswarm campaign FILE [--workers N] [--cluster ADDRESS|local] [-o DIR] [--chunk-size N] [--fresh]
    tugswarm campaign FILE --export-row K -o run.toml      # then: tugswarm simulate --scenario run.toml
    tugswarm campaign --bench [--quick]
    python -m console.campaign ...                          # the same, without the tugswarm entry point

The campaign file (TOML; see `campaigns/*.toml`, which document every field) names a base scenario (built-in name
or a path relative to the file), parameters to vary as grids (every combination, the last varying fastest) or as
seeded random distributions, parameters fixed for every run, named alternative tug layouts, and what counts as
success. Every run is one scenario: the base scenario's data with the run's parameters applied, validated by
`engine.scenario.parse_scenario`, so any row can be exported as a scenario file and replayed by `simulate`.

Design choices
--------------
- Numerics: `engine.batch` steps a whole chunk of runs at once with numpy (a batch axis through the vessel
  model, the controller, the reference and the allocation); each run's numbers do not depend on which runs share
  its batch, so chunking, worker count and resuming never change the table.
- Parallel and distributed: Dask (`distributed`), not Ray and not a home-made scheduler. Dask is pure-Python
  wheels (a few MB; Ray is a ~70 MB binary with its own object store, dashboard and raylet processes), its
  `LocalCluster` starts in about a second (tests start a real two-worker cluster), and `Client(address)` talks
  to any running scheduler (`dask scheduler` / `dask worker tcp://host:8786` on the machines; they need
  tugswarm installed). `--cluster local` starts a LocalCluster of `--workers` processes. Without `--cluster`,
  `--workers N` uses N local processes (concurrent.futures, spawn), 1 runs in this process. Tasks are chunks of
  consecutive runs; the client writes each finished chunk itself, so workers need no shared disk.
- Results: one Parquet table (pyarrow). Typed columns (bool, int, float, string) survive exactly, float64 bit
  for bit (CSV would need repr care and loses the types), it is columnar and compressed, and pandas, polars,
  DuckDB and Arrow read it directly. Parquet files cannot be appended to, which suits resuming: each finished
  chunk is written as its own part file (written to a temporary name, then renamed, so a kill never leaves a
  torn part), and `results.parquet` is assembled from the parts, one row a run in run order.
- Resumable: the output directory holds the campaign's fingerprint (a hash of everything that decides the
  results); a rerun on the same directory skips the runs already in parts/ and runs only the rest
  (`progress.log` records what each invocation executed). A run that raises is a row with status "error" and
  its message (a goal the planner refuses is status "refused"); the campaign goes on.
- Reproducible: random parameters and sensor-noise seeds come from numpy's SeedSequence of (campaign seed, run
  index), never from a worker or an order of completion.
"""

from __future__ import annotations

from .bench import run_bench
from .cli import add_campaign_parser, main, run_campaign_command
from .export import export_row, toml_dumps
from .plots import _polar, make_plots, speed_rings
from .run import Store, default_chunk_size, read_results, run_campaign, run_chunk
from .spec import FORMAT_VERSION, PARAMETERS, Campaign, CampaignError, Param, load_campaign, parse_campaign
from .summary import MARGIN_FLOOR, layout_figures, summarize, summary_text, write_summary

__all__ = [
           "FORMAT_VERSION",
           "MARGIN_FLOOR",
           "PARAMETERS",
           "Campaign",
           "CampaignError",
           "Param",
           "Store",
           "_polar",
           "add_campaign_parser",
           "default_chunk_size",
           "export_row",
           "layout_figures",
           "load_campaign",
           "main",
           "make_plots",
           "parse_campaign",
           "read_results",
           "run_bench",
           "run_campaign",
           "run_campaign_command",
           "run_chunk",
           "speed_rings",
           "summarize",
           "summary_text",
           "toml_dumps",
           "write_summary",
]
