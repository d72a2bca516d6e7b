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

import argparse
import copy
import hashlib
import json
import logging
import math
import multiprocessing as mp
import os
import re
import sys
import threading
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, cast

import numpy as np

from console import data_dir
from console.machine import machine
from engine import ScenarioError, Simulation, list_scenarios, parse_scenario
from engine.batch import BatchSimulation, simulate_batch
from engine.fields import FieldReader, read_toml_file
from engine.heading import compass_deg, math_to_compass
from engine.metrics import RUN_METRICS, SuccessCriteria, empty_metrics
from engine.placement import PlacementError, default_length, layout_quality, place

__all__ = ["Campaign", "CampaignError", "load_campaign", "run_campaign", "run_chunk", "export_row", "read_results",
           "summarize", "add_campaign_parser", "run_campaign_command", "main", "PARAMETERS"]

FORMAT_VERSION = 1  # of the output directory and of the row definitions (part of the fingerprint)


class CampaignError(ValueError):
    """A campaign that cannot be used, or an output directory that cannot be; the message names the file and
    the field ("file: field: reason"), like engine.scenario.ScenarioError."""


# --------------------------------------------------------------------------------------------------------------
# parameters


@dataclass(frozen=True)
class Param:
    name: str
    kind: str               # "float", "int" or "str"
    doc: str
    lo: float | None = None  # inclusive bounds (None: none)
    hi: float | None = None
    lo_open: bool = False   # lo excluded
    choices: tuple = ()


def _p(name, kind, doc, lo=None, hi=None, lo_open=False, choices=()):
    return Param(name, kind, doc, lo, hi, lo_open, choices)


#: What a campaign can vary, in the order they are applied to the base scenario.
PARAMETERS: dict[str, Param] = {p.name: p for p in (
    _p("swarm.layout", "str", "tug layout by name: 'base' (the base scenario's), 'paper' (the paper's layout (23) on "
       "its hull), 'place:N' / 'place:N:tolerateK' (N tugs designed by engine.placement on the base's hull, once per "
       "campaign, seeded by the campaign seed) or a [layouts.NAME] table"),
    _p("swarm.u_max", "float", "every tug's thrust limit (N)", 0.0, lo_open=True),
    _p("vessel.mass_factor", "float", "true mass and inertia = factor x the base's (the controller keeps the base's "
       "model)", 0.0, lo_open=True),
    _p("vessel.drag_factor", "float", "true drag = factor x the base's (the controller is not told)", 0.0),
    _p("current.speed", "float", "water current speed (m/s)", 0.0),
    _p("current.heading_deg", "float", "direction the current flows toward (deg, world frame, from +x ccw)"),
    _p("wind.force_n", "float", "wind force on the barge (N)", 0.0),
    _p("wind.heading_deg", "float", "direction the wind pushes toward (deg, world frame)"),
    _p("sensor.noise_std_m", "float", "pose noise, each of x and y (m, 1 sigma)", 0.0),
    _p("sensor.noise_std_deg", "float", "heading noise (deg, 1 sigma)", 0.0),
    _p("sensor.latency_s", "float", "measurement latency (s, rounded to whole ticks)", 0.0),
    _p("sensor.quantization_m", "float", "position quantization (m per pixel)", 0.0),
    _p("sensor.velocity", "str", "velocities measured ('true') or estimated from poses", choices=("true", "estimated")),
    _p("sensor.seed", "int", "noise seed (default: drawn per run from the campaign seed)", 0),
    _p("controller.kp", "float", "gain k_p of (8)", 0.0, lo_open=True),
    _p("controller.kr", "float", "gain k_r of (14)", 0.0, lo_open=True),
    _p("controller.gamma", "float", "adaptation gain of (15), all three axes", 0.0),
    _p("controller.gamma_bias", "float", "gain of the load estimate (15b), all three axes (0: off)", 0.0),
    _p("mission.goal_x", "float", "goal x (m)"),
    _p("mission.goal_y", "float", "goal y (m)"),
    _p("mission.goal_heading_deg", "float", "goal heading (deg)"),
    _p("mission.duration", "float", "simulated time (s)", 0.0, lo_open=True),
    _p("mission.margin", "float", "capability margin of the planner", 0.0, 0.999),
    _p("fault.id", "int", "the tug lost, by id (1..N, the scenario's order; 0: none)", 0),
    _p("fault.tug", "int", "the tug lost, by 0-based index (-1: none; the older form of fault.id)", -1),
    _p("fault.at_s", "float", "when it is lost (s)", 0.0),
)}

_DIST_KINDS = {"float": ("uniform", "normal", "loguniform", "choice"), "int": ("integers", "choice"),
               "str": ("choice",)}


class _Reader(FieldReader):
    """A campaign table: engine.fields.FieldReader raising CampaignError (sub-tables optional by default)."""

    def __init__(self, data, path: str, where: str, error: type[Exception] | None = None) -> None:
        super().__init__(data, path, where, CampaignError)

    def table(self, key, optional=True) -> "_Reader | None":
        return super().table(key, optional=optional)


def _check_value(p: Param, v, where: str):
    """A parameter value, type-checked and range-checked (CampaignError naming `where`)."""
    if p.kind == "str":
        if not isinstance(v, str):
            raise CampaignError(f"{where}: must be a string, got {v!r}")
        if p.choices and v not in p.choices:
            raise CampaignError(f"{where}: must be one of {', '.join(p.choices)}; got {v!r}")
        return v
    if p.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise CampaignError(f"{where}: must be an integer, got {v!r}")
    elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CampaignError(f"{where}: must be a finite number, got {v!r}")
    if p.lo is not None and (v <= p.lo if p.lo_open else v < p.lo):
        raise CampaignError(f"{where}: must be {'>' if p.lo_open else '>='} {p.lo:g}, got {v!r}")
    if p.hi is not None and v > p.hi:
        raise CampaignError(f"{where}: must be <= {p.hi:g}, got {v!r}")
    return int(v) if p.kind == "int" else float(v)


def _flatten(r: _Reader, skip=()) -> list[tuple[str, object, str]]:
    """(parameter name, raw value, field path) of a [grid] / [fixed] / [random] table; parameters may be written
    as quoted dotted keys ("current.speed" = ...) or as sub-tables ([grid.current] speed = ...)."""
    out = []

    def walk(data: dict, prefix: str, path: str):
        for k, v in data.items():
            name = f"{prefix}.{k}" if prefix else k
            fpath = f"{path}.{k}" if "." not in k else f'{path}."{k}"'
            if not prefix and k in skip:
                continue
            if name in PARAMETERS:
                out.append((name, v, fpath))
            elif isinstance(v, dict) and any(n.startswith(name + ".") for n in PARAMETERS):
                walk(v, name, fpath)
            else:
                raise CampaignError(f"{r.where}: {fpath}: unknown parameter {name!r}; campaigns vary: "
                                    f"{', '.join(PARAMETERS)}")

    walk(r.data, "", r.path)
    r.used.update(r.data)
    return out


def _grid_values(p: Param, raw, where: str) -> list:
    if isinstance(raw, dict):
        t = _Reader(raw, where.split(": ", 1)[1], where.split(": ", 1)[0])
        if p.kind != "float":
            raise t.err("start", f"a range needs a number parameter; give {p.name} as a list")
        start = t.num("start")
        count = t.int("count", lo=1)
        if "stop" in raw and "step" in raw:
            raise t.err("stop", "give either stop or step, not both")
        if "stop" in raw:
            stop = t.num("stop")
            vals = np.linspace(start, stop, count).tolist() if count > 1 else [start]
        else:
            step = t.num("step")
            vals = [start + i * step for i in range(count)]
        t.done()
    elif isinstance(raw, list):
        if not raw:
            raise CampaignError(f"{where}: empty list of values")
        vals = raw
    else:
        raise CampaignError(f"{where}: expected a list of values or a range {{ start, stop | step, count }}, "
                            f"got {raw!r}")
    out = [_check_value(p, v, f"{where}[{i}]") for i, v in enumerate(vals)]
    if len(set(map(repr, out))) != len(out):
        raise CampaignError(f"{where}: repeated values")
    return out


def _dist(p: Param, raw, where: str) -> tuple:
    """A random distribution spec: (kind, args, (min, max))."""
    file, path = where.split(": ", 1)
    t = _Reader(raw, path, file)
    kinds = [k for k in _DIST_KINDS[p.kind] if k in raw]
    if len(kinds) != 1:
        raise CampaignError(f"{where}: expected exactly one of {', '.join(_DIST_KINDS[p.kind])} "
                            f"(for a {p.kind} parameter), got {raw!r}")
    kind = kinds[0]
    v = t.get(kind)
    if kind == "choice":
        if not isinstance(v, list) or not v:
            raise t.err(kind, "expected a non-empty list")
        args = tuple(_check_value(p, x, f"{where}.choice[{i}]") for i, x in enumerate(v))
    else:
        if not isinstance(v, list) or len(v) != 2:
            raise t.err(kind, "expected [a, b]")
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise t.err(f"{kind}[{i}]", f"must be a finite number, got {x!r}")
        a, b = v
        if kind == "integers":
            if not all(isinstance(x, int) for x in v) or a > b:
                raise t.err(kind, f"expected integers [lo, hi] with lo <= hi, got {v!r}")
            _check_value(p, a, f"{where}.integers[0]")
            _check_value(p, b, f"{where}.integers[1]")
        elif kind == "normal":
            if b < 0:
                raise t.err(f"{kind}[1]", f"the standard deviation must be >= 0, got {b!r}")
        else:
            if not a < b:
                raise t.err(kind, f"expected [lo, hi] with lo < hi, got {v!r}")
            if kind == "loguniform" and a <= 0:
                raise t.err(kind, f"loguniform needs lo > 0, got {v!r}")
            if kind == "uniform":
                _check_value(p, a, f"{where}.uniform[0]")
                _check_value(p, b, f"{where}.uniform[1]")
        args = (a, b)
    lo = t.num("min") if "min" in raw else None
    hi = t.num("max") if "max" in raw else None
    if (lo is not None or hi is not None) and kind in ("choice", "integers"):
        raise t.err("min" if lo is not None else "max", f"min/max clip a continuous distribution, not {kind}")
    t.done()
    return kind, args, (lo, hi)


def _draw(rng: np.random.Generator, p: Param, spec: tuple):
    kind, args, (lo, hi) = spec
    if kind == "choice":
        return args[int(rng.integers(len(args)))]
    if kind == "integers":
        return int(rng.integers(args[0], args[1] + 1))
    if kind == "uniform":
        v = float(rng.uniform(*args))
    elif kind == "normal":
        v = float(rng.normal(*args))
    else:
        v = float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
    if lo is not None:
        v = max(v, lo)
    if hi is not None:
        v = min(v, hi)
    return v


# --------------------------------------------------------------------------------------------------------------
# the campaign


@dataclass
class Campaign:
    name: str
    description: str
    source: str                        # the file (for messages)
    base: str                          # as written in the file
    base_data: dict                    # the base scenario's TOML data
    seed: int
    grid: list                         # [(name, [values])]
    fixed: dict                        # {name: value}
    random: list                       # [(name, spec)]
    samples: int
    layouts: dict                      # {name: {"swarm": {...}, "hull": {...}?}}
    criteria: SuccessCriteria
    chunk_size: int | None = None
    text: str = ""                     # the file as read
    _shape: tuple = field(default=(), repr=False)

    def __post_init__(self) -> None:
        self._shape = tuple(len(v) for _, v in self.grid)

    # Runs -----------------------------------------------------------------------------------------------------
    @property
    def n_runs(self) -> int:
        return int(np.prod(self._shape, dtype=np.int64)) * self.samples if self._shape else self.samples

    @property
    def param_names(self) -> list[str]:
        return [n for n, _ in self.grid] + list(self.fixed) + [n for n, _ in self.random]

    @property
    def columns(self) -> list[str]:
        seed = [] if "sensor.seed" in self.param_names else ["sensor.seed"]
        return ["run", *self.param_names, *seed, "status", "error", *RUN_METRICS]

    def params(self, i: int) -> dict:
        """Run i's parameters: grid values, fixed values, random draws, and its sensor seed."""
        if not 0 <= i < self.n_runs:
            raise IndexError(f"run {i}: the campaign has runs 0..{self.n_runs - 1}")
        g, _ = divmod(i, self.samples)
        out = {}
        if self._shape:
            for (name, vals), j in zip(self.grid, np.unravel_index(g, self._shape)):
                out[name] = vals[int(j)]
        out.update(self.fixed)
        rng = np.random.default_rng([self.seed, i])
        for name, spec in self.random:
            out[name] = _draw(rng, PARAMETERS[name], spec)
        if "sensor.seed" not in out:
            out["sensor.seed"] = int(rng.integers(0, 2**31 - 1))
        return out

    def scenario_data(self, i: int, params: dict | None = None) -> dict:
        """Run i's scenario as TOML data (the base with the run's parameters applied)."""
        p = self.params(i) if params is None else params
        return _apply(self.base_data, p, self.layouts, f"{self.name}-run{i:05d}",
                      f"Run {i} of campaign {self.name}: " + ", ".join(f"{k} = {v}" for k, v in p.items()))

    def scenario(self, i: int, params: dict | None = None):
        return parse_scenario(self.scenario_data(i, params), where=f"{Path(self.source).name} run {i}")

    # Identity -----------------------------------------------------------------------------------------------
    def fingerprint(self) -> str:
        """A hash of everything that decides the table (not the chunk size, nor the file's comments)."""
        c = self.criteria
        doc = {"v": FORMAT_VERSION, "name": self.name, "base": self.base_data, "seed": self.seed,
               "grid": self.grid, "fixed": self.fixed, "random": [(n, list(map(list, [s[1], s[2]])) + [s[0]])
                                                                  for n, s in self.random],
               "samples": self.samples, "layouts": self.layouts, "metrics": list(RUN_METRICS),
               "success": [c.goal_tolerance_m, c.goal_tolerance_deg, c.max_tracking_error_m]}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=repr).encode()).hexdigest()[:16]


def _apply(base: dict, p: dict, layouts: dict, name: str, description: str) -> dict:
    d = copy.deepcopy(base)
    d["name"] = name
    d["description"] = description
    lay = p.get("swarm.layout", "base")
    if lay != "base":
        d["swarm"] = copy.deepcopy(layouts[lay]["swarm"])
        if "hull" in layouts[lay]:
            d["hull"] = copy.deepcopy(layouts[lay]["hull"])
    if "swarm.u_max" in p:
        d["swarm"]["u_max"] = p["swarm.u_max"]
        for t in d["swarm"].get("tugs", []):
            if isinstance(t, dict):
                t.pop("u_max", None)
    v = d.setdefault("vessel", {})
    if "vessel.mass_factor" in p:
        c = d.setdefault("controller", {})
        c.setdefault("mass", list(v["mass"]))  # the controller keeps the base model
        v["mass"] = [float(m) * p["vessel.mass_factor"] for m in v["mass"]]
    if "vessel.drag_factor" in p:
        v["drag"] = [float(x) * p["vessel.drag_factor"] for x in v["drag"]]
    if "current.speed" in p or "current.heading_deg" in p:
        cx, cy = (float(a) for a in v.get("current", [0.0, 0.0]))
        s = p.get("current.speed", math.hypot(cx, cy))
        h = math.radians(p.get("current.heading_deg", math.degrees(math.atan2(cy, cx))))
        v["current"] = [s * math.cos(h), s * math.sin(h)]
    if "wind.force_n" in p or "wind.heading_deg" in p:
        wx, wy, wn = (float(a) for a in v.get("wind", [0.0, 0.0, 0.0]))
        f = p.get("wind.force_n", math.hypot(wx, wy))
        h = math.radians(p.get("wind.heading_deg", math.degrees(math.atan2(wy, wx))))
        v["wind"] = [f * math.cos(h), f * math.sin(h), wn]
    s = d.setdefault("sensor", {})
    if "sensor.noise_std_m" in p or "sensor.noise_std_deg" in p:
        ns = [float(a) for a in s.get("noise_std", [0.0, 0.0, 0.0])]
        if "sensor.noise_std_m" in p:
            ns[0] = ns[1] = p["sensor.noise_std_m"]
        if "sensor.noise_std_deg" in p:
            ns[2] = p["sensor.noise_std_deg"]
        s["noise_std"] = ns
    for key, field_ in (("sensor.latency_s", "latency_s"), ("sensor.quantization_m", "quantization"),
                        ("sensor.velocity", "velocity"), ("sensor.seed", "seed")):
        if key in p:
            s[field_] = p[key]
    c = d.setdefault("controller", {})
    for key in ("kp", "kr"):
        if f"controller.{key}" in p:
            c[key] = p[f"controller.{key}"]
    if "controller.gamma" in p:
        c["gamma"] = [p["controller.gamma"]] * 3
    if "controller.gamma_bias" in p:
        c["gamma_bias"] = [p["controller.gamma_bias"]] * 3
    m = d.setdefault("mission", {})
    if any(k in p for k in ("mission.goal_x", "mission.goal_y", "mission.goal_heading_deg")):
        g = [float(a) for a in m.get("goal", [0.0, 0.0, 0.0])]
        for j, key in enumerate(("mission.goal_x", "mission.goal_y", "mission.goal_heading_deg")):
            if key in p:
                g[j] = p[key]
        m["goal"] = g
    for key in ("duration", "margin"):
        if f"mission.{key}" in p:
            m[key] = p[f"mission.{key}"]
    # Faults: the base's [[faults]] list, or its [faults] table (regrasp settings and a `lost` list) kept as is.
    f = d.get("faults")
    lost = f.setdefault("lost", []) if isinstance(f, dict) else (f if isinstance(f, list) else [])
    if "fault.id" in p or "fault.tug" in p:
        tid = p["fault.id"] if "fault.id" in p else p["fault.tug"] + 1
        lost[:] = [] if tid <= 0 else [{"id": tid, "at_s": p["fault.at_s"]}]
        if not isinstance(f, dict):
            d["faults"] = lost
    elif "fault.at_s" in p:
        for x in lost:
            if isinstance(x, dict):
                x["at_s"] = p["fault.at_s"]
    return d


#: layouts computed once per process: (hull, u_max, N, tolerate, seed) -> the [swarm] table of the design
_PLACED: dict = {}


def _named_layout(name: str, base_sc, seed: int, where: str) -> dict | None:
    """A layout by name: 'paper' (the built-in paper-sim's [swarm] and [hull]: the paper's layout (23)) or
    'place:N[:tolerateK]' (designed on the base scenario's hull by engine.placement, capability objective, each
    tug with the base's mean u_max, seeded by the campaign seed); None for other names."""
    if name == "paper":
        d = tomllib.loads((resources.files("engine") / "scenarios" / "paper-sim.toml").read_text())
        return {"swarm": d["swarm"], "hull": d["hull"], "generated": {"name": "paper", "source": "paper-sim"}}
    if not name.startswith("place:"):
        return None
    bad = CampaignError(f"{where}: layout {name!r}: expected place:N or place:N:tolerateK (N tugs designed on the base "
                        f"scenario's hull, e.g. place:8:tolerate1)")
    parts = name.split(":")
    if len(parts) not in (2, 3) or not parts[1].isdigit():
        raise bad
    n = int(parts[1])
    k = 0
    if len(parts) == 3:
        if not (parts[2].startswith("tolerate") and parts[2][8:].isdigit()):
            raise bad
        k = int(parts[2][8:])
    u = float(np.mean(base_sc.layout.u_max))
    key = (tuple(map(tuple, base_sc.hull.vertices.round(12).tolist())), u, n, k, int(seed))
    if key not in _PLACED:
        try:
            pl = place(base_sc.hull, [u] * n, tolerate=k, seed=int(seed))
        except PlacementError as e:
            raise CampaignError(f"{where}: layout {name!r}: {e}") from None
        q = pl.quality
        _PLACED[key] = {"swarm": {"tugs": [{"x": float(p[0]), "y": float(p[1]), "alpha_deg": math.degrees(float(a)),
                                            "u_max": u} for p, a in zip(pl.layout.points, pl.layout.alpha)]},
                        "generated": {"name": name, "tugs": n, "tolerate": k, "seed": int(seed),
                                      "capability_n": q.capability, "eq6": q.eq6, "objective_n": pl.value,
                                      "worst_loss_capability_n": min(q.loss_capability, default=0.0),
                                      "redundant": q.redundant}}
    return copy.deepcopy(_PLACED[key])


def _builtin_or_file(base: str, rel_to: Path, where: str) -> tuple[dict, str]:
    if base in list_scenarios():
        return tomllib.loads((resources.files("engine") / "scenarios" / f"{base}.toml").read_text()), base
    p = Path(base)
    if not p.is_absolute():
        p = rel_to / p
    if not p.is_file():
        raise CampaignError(f"{where}: base: {base!r} is neither a built-in scenario ({', '.join(list_scenarios())}) "
                            f"nor a file")
    try:
        return tomllib.loads(p.read_text()), str(p)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise CampaignError(f"{where}: base: cannot read {p}: {e}") from None


def parse_campaign(data: dict, where: str = "campaign", *, rel_to: Path = Path("."), text: str = "") -> Campaign:
    """A Campaign from parsed TOML (`where` names the source in errors; `rel_to` resolves a base file path)."""

    r = _Reader(data, "", where)
    name = r.text("name")
    if not name or any(ch in name for ch in "/\\") or name.startswith("."):
        raise r.err("name", f"must be a plain name (it names the output folder), got {name!r}")
    description = r.text("description", "")
    base = r.text("base")
    base_data, base_src = _builtin_or_file(base, rel_to, where)
    try:
        base_sc = parse_scenario(base_data, where=base_src)
    except ScenarioError as e:
        raise CampaignError(f"{where}: base: {e}") from None
    seed = r.int("seed", 0, lo=0)

    layouts = {}
    layout_list = None
    if isinstance(data.get("layouts"), list):
        # layouts = ["paper", "place:8:tolerate1", ...]: a grid over swarm.layout (first), by name
        r.used.add("layouts")
        layout_list = data["layouts"]
        if not layout_list or not all(isinstance(x, str) and x for x in layout_list):
            raise r.err("layouts", f"expected a list of layout names, got {layout_list!r}")
        if len(set(layout_list)) != len(layout_list):
            raise r.err("layouts", f"a layout is named twice in {layout_list!r}")
    lt = None if layout_list is not None else r.table("layouts")
    if lt is not None:
        for lname, raw in lt.data.items():
            lt.used.add(lname)
            if lname in ("base", "paper") or lname.startswith("place:"):
                raise lt.err(lname, f"{lname!r} is a layout name the campaign defines itself ('base', 'paper', "
                                    f"'place:N[:tolerateK]'); choose another name")
            if not isinstance(raw, dict):
                raise lt.err(lname, "expected a table with the fields of a scenario's [swarm] (u_max, tugs) "
                                    "and optionally hull")
            sw = {k: v for k, v in raw.items() if k != "hull"}
            entry: dict[str, Any] = {"swarm": sw}
            if "hull" in raw:
                entry["hull"] = raw["hull"]
            trial = copy.deepcopy(base_data)
            trial["swarm"] = copy.deepcopy(sw)
            if "hull" in raw:
                trial["hull"] = copy.deepcopy(raw["hull"])
            try:
                lsc = parse_scenario(trial, where=f"{where}: layouts.{lname}")
            except ScenarioError as e:
                raise CampaignError(str(e)) from None
            entry["n"] = lsc.layout.n
            layouts[lname] = entry
        lt.done()

    sections = {}
    for sec in ("grid", "fixed", "random"):
        t = r.table(sec)
        sections[sec] = t
    seen: dict[str, str] = {}
    grid, fixed, rand = [], {}, []
    samples = 1
    if sections["random"] is not None and "samples" in sections["random"].data:
        samples = sections["random"].int("samples", lo=1)
    for sec in ("grid", "fixed", "random"):
        t = sections[sec]
        if t is None:
            continue
        for pname, raw, fpath in _flatten(t, skip=("samples",) if sec == "random" else ()):
            if pname in seen:
                raise CampaignError(f"{where}: {fpath}: {pname} is already given in [{seen[pname]}]")
            seen[pname] = sec
            p = PARAMETERS[pname]
            loc = f"{where}: {fpath}"
            if sec == "grid":
                grid.append((pname, _grid_values(p, raw, loc)))
            elif sec == "fixed":
                fixed[pname] = _check_value(p, raw, loc)
            else:
                if not isinstance(raw, dict):
                    raise CampaignError(f"{loc}: expected a distribution such as {{ uniform = [lo, hi] }}, got {raw!r}")
                rand.append((pname, _dist(p, raw, loc)))

    if layout_list is not None:
        if "swarm.layout" in seen:
            raise CampaignError(f"{where}: {seen['swarm.layout']}.swarm.layout: the layouts are given by the top-level "
                                f"list layouts = [...] already; give one or the other")
        grid.insert(0, ("swarm.layout", list(layout_list)))
        seen["swarm.layout"] = "grid"
    if "fault.id" in seen and "fault.tug" in seen:
        raise CampaignError(f"{where}: {seen['fault.tug']}.fault.tug: give the lost tug by id (fault.id) or by "
                            f"0-based index (fault.tug), not both")
    if base_sc.regrasp is not None:
        raise CampaignError(f"{where}: base: {base_src} has [faults] regrasp = true; campaigns run on the batch "
                            f"simulator, which has no re-grasp (simulate one run with it: --export-row, then simulate)")

    # Cross-checks: layouts named, fault tugs that exist, a fault time with a fault tug.
    def values(pname):
        if pname in fixed:
            return [fixed[pname]]
        for n, vals in grid:
            if n == pname:
                return vals
        for n, spec in rand:
            if n == pname:
                k, a, _ = spec
                return list(a) if k == "choice" else ([a[0], a[1]] if k == "integers" else None)
        return None

    lay_vals = values("swarm.layout") or ["base"]
    lay_where = f"{where}: {'layouts' if layout_list is not None else seen.get('swarm.layout', 'fixed') + '.swarm.layout'}"
    for v in lay_vals:
        if v != "base" and v not in layouts:
            gen = _named_layout(v, base_sc, seed, lay_where)
            if gen is None:
                raise CampaignError(f"{lay_where}: no layout {v!r} (define it as [layouts.{v}], or use 'base', 'paper' "
                                    f"or 'place:N[:tolerateK]'; defined: {', '.join(['base', *layouts])})")
            trial = copy.deepcopy(base_data)
            trial["swarm"] = copy.deepcopy(gen["swarm"])
            if "hull" in gen:
                trial["hull"] = copy.deepcopy(gen["hull"])
            trial.pop("faults", None)   # the layout alone (the runs' faults are checked below)
            try:
                gen["n"] = parse_scenario(trial, where=f"{lay_where}: {v}").layout.n
            except ScenarioError as e:
                raise CampaignError(str(e)) from None
            layouts[v] = gen
    n_min = min(base_sc.layout.n if v == "base" else layouts[v]["n"] for v in lay_vals)
    fkey = "fault.id" if "fault.id" in seen else "fault.tug"
    tugs = values(fkey)
    if tugs is not None:
        ids = [t if fkey == "fault.id" else t + 1 for t in tugs]
        bad = [t for t, i in zip(tugs, ids) if i > n_min]
        if bad:
            rng_ = f"1..{n_min}" if fkey == "fault.id" else f"0..{n_min - 1}"
            raise CampaignError(f"{where}: {seen[fkey]}.{fkey}: tug {bad[0]} does not exist in every layout "
                                f"(the smallest has {n_min} tugs: {rng_})")
        if "fault.at_s" not in seen and any(i > 0 for i in ids):
            raise CampaignError(f"{where}: fault.at_s: missing ({fkey} needs the time the tug is lost; "
                                f"give it in [fixed], [grid] or [random])")
    elif "fault.at_s" in seen and not base_sc.faults:
        raise CampaignError(f"{where}: {seen['fault.at_s']}.fault.at_s: the base scenario has no fault to time; "
                            f"vary fault.id too")

    st = r.table("success")
    try:
        if st is None:
            criteria = SuccessCriteria()
        else:
            kw = {}
            for k in ("goal_tolerance_m", "goal_tolerance_deg", "max_tracking_error_m"):
                if k in st.data:
                    kw[k] = st.num(k, positive=True)
            st.done()
            criteria = SuccessCriteria(**kw)
    except ValueError as e:
        if isinstance(e, CampaignError):
            raise
        raise CampaignError(f"{where}: {e}") from None
    rt = r.table("run")
    chunk = None
    if rt is not None:
        if "chunk_size" in rt.data:
            chunk = rt.int("chunk_size", lo=1)
        rt.done()
    r.done()
    c = Campaign(name, description, where, base, base_data, seed, grid, fixed, rand, samples, layouts, criteria,
                 chunk, text)
    if c.n_runs > 10_000_000:
        raise CampaignError(f"{where}: the campaign has {c.n_runs} runs; split it (at most 10,000,000)")
    return c


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file (CampaignError names the file and the field)."""
    p = Path(path)
    if not p.is_file():
        raise CampaignError(f"{p}: no such campaign file")
    data, text = read_toml_file(p, CampaignError, str(p))
    return parse_campaign(data, str(p), rel_to=p.parent, text=text)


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
        except Exception as e:  # noqa: BLE001 - any failure to build the run is that run's error
            rows[i] = _row(c, i, p, dict(status="error", error=f"{type(e).__name__}: {e}", **empty_metrics()))
    if ok:
        try:
            cb = None if progress is None else (lambda k, n: progress(k / n))
            res = simulate_batch(scs, criteria=c.criteria, on_block=cb)
        except Exception:  # noqa: BLE001 - isolate the run at fault
            res = []
            for sc in scs:
                try:
                    res.append(simulate_batch([sc], criteria=c.criteria)[0])
                except Exception as e:  # noqa: BLE001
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
            except Exception:  # noqa: BLE001 - an unreadable part is redone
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
            except Exception as e:  # noqa: BLE001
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
            except Exception as e:  # noqa: BLE001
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


# --------------------------------------------------------------------------------------------------------------
# summary and plots


def _finite(a):
    a = np.asarray(a, dtype=float)
    return a[np.isfinite(a)]


#: The floor of `min_capability_margin`: 1 - engine.grasp.UTILIZATION_CAP (a command at or beyond the cap, e.g.
#: a direction the tugs cannot push at all). A sentinel, not a measurement: left out of the quantiles, counted.
MARGIN_FLOOR = -99.0


def summarize(table, c: Campaign, worst: int = 10) -> dict:
    """Counts, success rate overall and per parameter value (continuous values in quantile bins), metric
    quantiles, the worst runs, and the errors."""
    d = table.to_pydict()
    n = len(d["run"])
    status = np.array(d["status"], dtype=object)
    succ = np.array(d["success"], dtype=bool)
    out: dict[str, Any] = {
        "campaign": c.name, "runs": n, "counts": {s: int(np.sum(status == s)) for s in ("ok", "refused", "error")},
        "success_rate": float(succ.mean()) if n else 0.0,
        "closure_lost": int(np.sum(np.array(d["closure_lost"], dtype=bool))), "by_parameter": {}, "metrics": {}}
    for name in c.param_names:
        col = d[name]
        vals = sorted(set(col), key=lambda x: (isinstance(x, str), x))
        rows = []
        if len(vals) <= 40:
            arr = np.array(col, dtype=object)
            for v in vals:
                m = arr == v
                rows.append({"value": v, "runs": int(m.sum()), "success_rate": float(succ[m].mean())})
        else:
            x = np.array(col, dtype=float)
            edges = np.unique(np.quantile(x, np.linspace(0, 1, 9)))
            idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
            for b in range(len(edges) - 1):
                m = idx == b
                if m.any():
                    rows.append({"value": f"[{edges[b]:.4g}, {edges[b + 1]:.4g}]", "runs": int(m.sum()),
                                 "success_rate": float(succ[m].mean())})
        out["by_parameter"][name] = rows
    out["metrics_at_floor"] = {}
    for m in ("peak_tracking_error_m", "rms_tracking_error_m", "final_position_error_m", "time_to_goal_s",
              "saturation_time_s", "effort_ns", "min_capability_margin"):
        x = _finite(d[m])
        if m == "min_capability_margin":
            floor = x <= MARGIN_FLOOR + 1e-9
            out["metrics_at_floor"][m] = {"floor": MARGIN_FLOOR, "runs": int(floor.sum())}
            x = x[~floor]
        out["metrics"][m] = ({"min": float(x.min()), "p50": float(np.median(x)), "p90": float(np.quantile(x, 0.9)),
                              "max": float(x.max()), "runs": int(x.size)} if x.size else None)
    pk = np.array(d["peak_tracking_error_m"], dtype=float)
    order = sorted(range(n), key=lambda i: (status[i] == "ok", bool(succ[i]), -(pk[i] if np.isfinite(pk[i]) else 0)))
    out["worst"] = [{"run": d["run"][i], "status": d["status"][i], "success": bool(succ[i]),
                     "peak_tracking_error_m": float(pk[i]), "final_position_error_m": float(d["final_position_error_m"][i]),
                     **{k: d[k][i] for k in c.param_names}, "error": d["error"][i]} for i in order[:worst]]
    errs = [(d["run"][i], d["error"][i]) for i in range(n) if status[i] != "ok"]
    out["errors"] = [{"run": r, "error": e} for r, e in errs[:20]]
    if "swarm.layout" in c.param_names:
        col = np.array(d["swarm.layout"], dtype=object)
        figs = layout_figures(c)
        out["layouts"] = {v: figs.get(v, {}) | {"runs": int((col == v).sum()),
                                                "success_rate": float(succ[col == v].mean()) if (col == v).any() else 0.0}
                          for v in sorted(set(col))}
    return out


def layout_figures(c: Campaign) -> dict:
    """What each layout the campaign varies can do, for the summary: tugs, capability (N, moments / half the
    hull's largest dimension), eq (6), the capability after the worst single loss, redundancy; generated layouts
    also say how they were designed."""
    out = {}
    vals = next((v for n, v in c.grid if n == "swarm.layout"), None) or (
        [c.fixed["swarm.layout"]] if "swarm.layout" in c.fixed else [])
    for v in vals:
        d = copy.deepcopy(c.base_data)
        d.pop("faults", None)
        if v != "base":
            d["swarm"] = copy.deepcopy(c.layouts[v]["swarm"])
            if "hull" in c.layouts[v]:
                d["hull"] = copy.deepcopy(c.layouts[v]["hull"])
        sc = parse_scenario(d, where=f"layout {v}")
        q = layout_quality(sc.layout, default_length(sc.hull))
        out[v] = {"tugs": sc.layout.n, "capability_n": q.capability, "eq6": q.eq6,
                  "worst_loss_capability_n": min(q.loss_capability, default=0.0), "redundant": q.redundant}
        g = (c.layouts.get(v) or {}).get("generated")
        if g:
            out[v]["generated"] = g
    return out


def _facet_label(c: Campaign, facet: str, v) -> str:
    """A polar panel's title: "tug 3 lost" (by id), "no fault", "place:8:tolerate1 (8 tugs, 88.1 N)", ..."""
    if facet in ("fault.id", "fault.tug"):
        tid = v if facet == "fault.id" else v + 1
        return f"tug {tid} lost" if tid > 0 else "no fault"
    if facet == "swarm.layout":
        g = (c.layouts.get(v) or {}).get("generated") or {}
        if "capability_n" in g:
            return f"{v} ({g['tugs']} tugs, {g['capability_n']:.0f} N)"
        return str(v)
    return f"{facet} = {v}"


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def summary_text(s: dict) -> str:
    k = s["counts"]
    lines = [f"# Campaign {s['campaign']}", "",
             f"{s['runs']} runs: {k['ok']} ran, {k['refused']} refused, {k['error']} failed; "
             f"success {s['success_rate']:.1%}; force closure lost in {s['closure_lost']}.", ""]
    for name, rows in s["by_parameter"].items():
        lines.append(f"## success by {name}")
        lines.append("| value | runs | success |")
        lines.append("| --- | --- | --- |")
        lines += [f"| {_fmt(r['value'])} | {r['runs']} | {r['success_rate']:.0%} |" for r in rows]
        lines.append("")
    if s.get("layouts"):
        lines.append("## layouts compared")
        lines.append("| layout | tugs | capability (N) | eq (6) | after the worst single loss (N) | runs | success |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- |")
        for v, f in s["layouts"].items():
            cap = f"{f['capability_n']:.1f}" if "capability_n" in f else "-"
            eq6 = f"{f['eq6']:.2f}" if "eq6" in f else "-"
            wl = f"{f['worst_loss_capability_n']:.1f}" if "worst_loss_capability_n" in f else "-"
            lines.append(f"| {v} | {f.get('tugs', '-')} | {cap} | {eq6} | {wl} | {f['runs']} | {f['success_rate']:.0%} |")
        lines.append("")
    lines.append("## metrics (runs that ran)")
    lines.append("| metric | min | median | p90 | max |")
    lines.append("| --- | --- | --- | --- | --- |")
    for m, q in s["metrics"].items():
        if q:
            lines.append(f"| {m} | {q['min']:.4g} | {q['p50']:.4g} | {q['p90']:.4g} | {q['max']:.4g} |")
    for m, f in (s.get("metrics_at_floor") or {}).items():
        if f["runs"]:
            lines.append("")
            lines.append(f"{m}: {f['runs']} runs at its floor ({f['floor']:g}: asked for a wrench at or beyond "
                         f"{1 - f['floor']:g} x what the tugs could give) left out of the quantiles.")
    lines.append("")
    lines.append("## worst runs")
    for w in s["worst"]:
        ps = ", ".join(f"{k} = {_fmt(v)}" for k, v in w.items()
                       if k not in ("run", "status", "success", "peak_tracking_error_m", "final_position_error_m",
                                    "error"))
        what = (f"peak tracking error {w['peak_tracking_error_m']:.3g} m, final error "
                f"{w['final_position_error_m']:.3g} m" if w["status"] == "ok" else f"{w['status']}: {w['error']}")
        lines.append(f"- run {w['run']} ({'success' if w['success'] else 'failure'}): {what}; {ps}")
    if s["errors"]:
        lines += ["", "## errors"] + [f"- run {e['run']}: {e['error']}" for e in s["errors"]]
    return "\n".join(lines) + "\n"


def write_summary(out: Path, s: dict) -> None:
    (out / "summary.json").write_text(json.dumps(s, indent=1, default=str) + "\n")
    (out / "summary.md").write_text(summary_text(s))


def speed_rings(speeds, bins=None) -> tuple[np.ndarray, np.ndarray]:
    """Ring edges and tick radii (m/s) of a polar success chart, the radius being the current's speed: a ring per
    speed from half way to the next slower speed to half way to the next faster one (the slowest from the same
    distance below it, not below 0), ticks at the speeds. With `bins` (speed bin edges, m/s; the speeds are then
    bin indices): the bins' edges, ticks at their middles."""
    if bins is not None:
        q = np.asarray(bins, dtype=float)
        return q, 0.5 * (q[:-1] + q[1:])
    S = np.unique(np.asarray(speeds, dtype=float))
    if S.size == 1:
        return (np.array([0.0, 2.0 * S[0]]) if S[0] > 0 else np.array([0.0, 1.0])), S
    mid = 0.5 * (S[:-1] + S[1:])
    first = max(0.0, S[0] - (mid[0] - S[0]))
    last = S[-1] + (S[-1] - mid[-1])
    return np.concatenate([[first], mid, [last]]), S


def _polar(ax, hd, sp, ok, title=None, cmap=None, labels=None, bins=None):
    """Success rate per (heading, speed) cell on a polar axes; returns the mesh. Radius: speed (m/s), see
    `speed_rings`. `labels` names the speed rings ({value: text}) when the speeds are bin indices of `bins`.
    `hd`: the current's direction as the parameter gives it (math angle, deg); drawn as a compass (north up,
    clockwise), as an operator reads a heading."""
    hd = np.asarray(math_to_compass(np.radians(np.asarray(hd, dtype=float))))
    H = np.unique(hd)
    S = np.unique(sp) if bins is None else np.arange(len(bins) - 1, dtype=float)
    rate = np.full((S.size, H.size), np.nan)
    for a, h in enumerate(H):
        for b, s in enumerate(S):
            m = (hd == h) & (sp == s)
            if m.any():
                rate[b, a] = ok[m].mean()
    if H.size > 1:
        dh = np.diff(np.concatenate([H, [H[0] + 360.0]]))
        th_edges = np.radians(np.concatenate([[H[0] - dh[-1] / 2], H + dh / 2]))
    else:
        th_edges = np.radians([H[0] - 180.0, H[0] + 180.0])
    # Radius proportional to speed (a ring twice as far out is twice as fast), the slowest innermost.
    r_edges, ticks = speed_rings(S, bins)
    mesh = ax.pcolormesh(th_edges, r_edges, rate, cmap=cmap, vmin=0.0, vmax=1.0, shading="flat")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_rlim(0, r_edges[-1])
    ax.set_rticks(ticks)
    ax.set_yticklabels([labels.get(float(s), f"{s:g}") if labels else f"{s:g}" for s in S], fontsize=6)
    ax.set_rlabel_position(112.5)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    return mesh


def _over(names: list[str]) -> str:
    s = "all values of " + ", ".join(names)
    return s if len(s) <= 90 else f"all values of the other {len(names)} parameters"


def make_plots(table, c: Campaign, out: Path) -> list[Path]:
    """polar_success.png (success over current heading and speed, if both vary), polar_success_by_<param>.png
    (one polar chart per value of the fault / layout), tracking_error.png (distributions). Agg backend."""
    import matplotlib  # lazy: heavy, only this step needs it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: heavy, only this step needs it
    from matplotlib.projections.polar import PolarAxes  # lazy: as pyplot

    d = table.to_pydict()
    ok = np.array(d["success"], dtype=bool)
    made = []
    cmap = plt.get_cmap("RdYlGn")
    names = c.param_names
    if "current.heading_deg" in names and "current.speed" in names and ok.size:
        hd = np.mod(np.array(d["current.heading_deg"], dtype=float), 360.0)
        sp = np.array(d["current.speed"], dtype=float)
        labels = bins = None
        if np.unique(hd).size > 72:  # random headings: 30 degree sectors
            hd = np.floor(hd / 30.0) * 30.0 + 15.0
        if np.unique(sp).size > 12:  # random speeds: four quantile bins
            q = np.unique(np.quantile(sp, np.linspace(0, 1, 5)))
            j = np.clip(np.searchsorted(q, sp, side="right") - 1, 0, q.size - 2)
            sp = j.astype(float)
            labels = {float(b): f"{q[b]:.2g}-{q[b + 1]:.2g}" for b in range(q.size - 1)}
            bins = q
        course = None
        try:
            m = c.base_data["mission"]
            start = m.get("start", [0, 0])
            course = compass_deg(math.atan2(m["goal"][1] - start[1], m["goal"][0] - start[0]))   # as drawn
        except (KeyError, TypeError, IndexError):
            pass
        others = [n for n in names if n not in ("current.heading_deg", "current.speed")]
        fig = plt.figure(figsize=(7, 6.2))
        ax = cast(PolarAxes, fig.add_subplot(projection="polar"))  # matplotlib types it Axes (all but "3d")
        mesh = _polar(ax, hd, sp, ok, cmap=cmap, labels=labels, bins=bins)
        if course is not None and "mission.goal_x" not in names and "mission.goal_y" not in names:
            ax.annotate("", xy=(math.radians(course), ax.get_rmax() * 0.95), xytext=(math.radians(course), 0.0),
                        arrowprops=dict(arrowstyle="->", color="k", lw=1.2))
            ax.text(math.radians(course), ax.get_rmax() * 1.02, "course", fontsize=7, ha="center")
        fig.colorbar(mesh, ax=ax, pad=0.1, shrink=0.8, label="success rate")
        ax.set_title(f"{c.name}: success rate over the current ({int(ok.size)} runs)\nangle: direction the water "
                     f"flows toward (world frame); radius: speed (m/s, to scale){chr(10) + _over(others) if others else ''}",
                     fontsize=9)
        p = out / "polar_success.png"
        fig.savefig(p, dpi=120, bbox_inches="tight")
        plt.close(fig)
        made.append(p)
        for facet in ("fault.id", "fault.tug", "swarm.layout", "vessel.drag_factor", "sensor.latency_s"):
            if facet not in others:
                continue
            vals = sorted(set(d[facet]), key=lambda x: (isinstance(x, str), x))
            if not 1 < len(vals) <= 16:
                continue
            fv = np.array(d[facet], dtype=object)
            ncol = min(len(vals), 4 if len(vals) > 6 else 3)
            nrow = math.ceil(len(vals) / ncol)
            fig = plt.figure(figsize=(3.6 * ncol, 3.6 * nrow + 0.6))
            for k, v in enumerate(vals):
                m = fv == v
                ax = cast(PolarAxes, fig.add_subplot(nrow, ncol, k + 1, projection="polar"))
                rate = ok[m].mean()
                label = _facet_label(c, facet, v)
                mesh = _polar(ax, hd[m], sp[m], ok[m], cmap=cmap, title=f"{label}: {rate:.0%}", labels=labels,
                              bins=bins)
            fig.subplots_adjust(wspace=0.45, hspace=0.45)
            fig.suptitle(f"{c.name}: success rate over the current, by {facet}\nangle: direction the water flows "
                         f"toward (world frame); radius: speed (m/s, to scale)", fontsize=10)
            fig.colorbar(mesh, ax=fig.axes, shrink=0.6, label="success rate")
            p = out / f"polar_success_by_{facet}.png"
            fig.savefig(p, dpi=110, bbox_inches="tight")
            plt.close(fig)
            made.append(p)
    status = np.array(d["status"], dtype=object)
    ran = status == "ok"
    if ran.any():
        fig, axs = plt.subplots(1, 2, figsize=(11, 4))
        for ax, m, label in ((axs[0], "peak_tracking_error_m", "peak tracking error (m)"),
                             (axs[1], "rms_tracking_error_m", "RMS tracking error (m)")):
            x = np.array(d[m], dtype=float)
            lo = max(np.nanmin(x[ran]), 1e-6)
            hi = max(np.nanmax(x[ran]), lo * 10)
            bins = np.logspace(np.log10(lo), np.log10(hi), 40)
            ax.hist([np.clip(x[ran & ok], lo, hi), np.clip(x[ran & ~ok], lo, hi)], bins=bins, stacked=True,
                    color=["tab:green", "tab:red"], label=[f"success ({int((ran & ok).sum())})",
                                                          f"failure ({int((ran & ~ok).sum())})"])
            ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("runs")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        fig.suptitle(f"{c.name}: tracking error distributions ({int(ran.sum())} runs that ran)", fontsize=10)
        p = out / "tracking_error.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        made.append(p)
    return made


# --------------------------------------------------------------------------------------------------------------
# export a row as a scenario file


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_val(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def toml_dumps(d: dict) -> str:
    """TOML for scenario-like data (tables, arrays of inline tables, numbers, strings); floats round-trip."""
    lines: list[str] = []

    def table(t: dict, path: str):
        scal = [(k, v) for k, v in t.items() if not isinstance(v, dict)]
        subs = [(k, v) for k, v in t.items() if isinstance(v, dict)]
        if path and (scal or not subs):
            lines.append(f"\n[{path}]")
        for k, v in scal:
            if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                lines.append(f"{_key(k)} = [")
                lines.extend(f"  {_val(x)}," for x in v)
                lines.append("]")
            else:
                lines.append(f"{_key(k)} = {_val(v)}")
        for k, v in subs:
            table(v, f"{path}.{_key(k)}" if path else _key(k))

    table(d, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def export_row(c: Campaign, i: int, path: str | Path) -> Path:
    """Write run i's scenario as a TOML file that `tugswarm simulate --scenario FILE` runs (and records)."""
    p = Path(path)
    params = c.params(i)
    data = c.scenario_data(i, params)
    c.scenario(i, params)  # it must be valid (raises ScenarioError otherwise)
    head = [f"# Run {i} of campaign {c.name} ({c.source}), exported for replay:",
            f"#   tugswarm simulate --scenario {p}",
            "# Its parameters: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in params.items()),
            "# (the campaign's batch engine and `simulate` agree on its trajectory to rounding; see tests)", ""]
    try:
        p.write_text("\n".join(head) + toml_dumps(data))
    except OSError as e:
        raise CampaignError(f"{p}: cannot write it ({e.strerror or e})") from None
    return p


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
