"""The campaign file: its parameters (`PARAMETERS`, with their types, ranges and distributions), the
`Campaign` it parses into (validated field by field, errors naming the file and the field), and each run's
scenario (the base scenario's data with the run's parameters and named layouts applied)."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from engine import ScenarioError, list_scenarios, parse_scenario
from engine.fields import FieldReader, read_toml_file
from engine.metrics import RUN_METRICS, SuccessCriteria
from engine.placement import PlacementError, check_swarm_size, place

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

    def table(self, key, optional=True) -> _Reader | None:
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
               "grid": self.grid, "fixed": self.fixed, "random": [(n, [*list(map(list, [s[1], s[2]])), s[0]])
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


def _layout_size(name: str, where: str) -> tuple[int, int] | None:
    """(N tugs, tolerate K) of a generated layout's name ('paper' or 'place:N[:tolerateK]', read without designing
    it: a design can take minutes, and the campaign's other fields are checked first); None for other names."""
    if name == "paper":
        return len(_paper()["swarm"]["tugs"]), 0
    if not name.startswith("place:"):
        return None
    bad = CampaignError(f"{where}: layout {name!r}: expected place:N or place:N:tolerateK (N tugs designed on the base "
                        f"scenario's hull, e.g. place:8:tolerate1)")
    parts = name.split(":")
    if len(parts) not in (2, 3) or not parts[1].isdigit():
        raise bad
    k = 0
    if len(parts) == 3:
        if not (parts[2].startswith("tolerate") and parts[2][8:].isdigit()):
            raise bad
        k = int(parts[2][8:])
    n = int(parts[1])
    try:
        check_swarm_size(n, k)
    except PlacementError as e:
        raise CampaignError(f"{where}: layout {name!r}: {e}") from None
    return n, k


def _paper() -> dict:
    return tomllib.loads((resources.files("engine") / "scenarios" / "paper-sim.toml").read_text())


def _named_layout(name: str, base_sc, seed: int, where: str) -> dict | None:
    """A layout by name: 'paper' (the built-in paper-sim's [swarm] and [hull]: the paper's layout (23)) or
    'place:N[:tolerateK]' (designed on the base scenario's hull by engine.placement, capability objective, each
    tug with the base's mean u_max, seeded by the campaign seed); None for other names."""
    size = _layout_size(name, where)
    if size is None:
        return None
    if name == "paper":
        d = _paper()
        return {"swarm": d["swarm"], "hull": d["hull"], "generated": {"name": "paper", "source": "paper-sim"}}
    n, k = size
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
    sizes = {}          # generated layouts' tug counts, read from their names: designed once all else is checked
    for v in lay_vals:
        if v != "base" and v not in layouts:
            size = _layout_size(v, lay_where)
            if size is None:
                raise CampaignError(f"{lay_where}: no layout {v!r} (define it as [layouts.{v}], or use 'base', 'paper' "
                                    f"or 'place:N[:tolerateK]'; defined: {', '.join(['base', *layouts])})")
            sizes[v] = size[0]
    n_min = min(base_sc.layout.n if v == "base" else sizes[v] if v in sizes else layouts[v]["n"] for v in lay_vals)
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
    for v in sizes:     # every field is checked: now the designs
        gen = _named_layout(v, base_sc, seed, lay_where)
        assert gen is not None
        trial = copy.deepcopy(base_data)
        trial["swarm"] = copy.deepcopy(gen["swarm"])
        if "hull" in gen:
            trial["hull"] = copy.deepcopy(gen["hull"])
        trial.pop("faults", None)   # the layout alone (the runs' faults are checked above)
        try:
            gen["n"] = parse_scenario(trial, where=f"{lay_where}: {v}").layout.n
        except ScenarioError as e:
            raise CampaignError(str(e)) from None
        layouts[v] = gen
    return c


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file (CampaignError names the file and the field)."""
    p = Path(path)
    if not p.is_file():
        raise CampaignError(f"{p}: no such campaign file")
    data, text = read_toml_file(p, CampaignError, str(p))
    return parse_campaign(data, str(p), rel_to=p.parent, text=text)
