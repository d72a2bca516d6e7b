"""Scenarios as data: TOML files, validated with errors that name the field.

Built-in scenarios live in `engine/scenarios/*.toml` (`paper-sim`, `paper-experiment`); users write their own
in the same format (see the built-ins, which document every field). Angles in files are in degrees (fields
ending in `_deg`, and the heading of `start` / `goal`); in the engine they are radians.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .fields import FieldReader, parse_toml, read_toml_file
from .grasp import force_closure
from .hull import Hull, Layout, default_bias_max
from .vessel import Vessel
from .zones import Chart, parse_chart

__all__ = [
    "DEFAULT_GAMMA_BIAS",
    "ControllerConfig",
    "Fault",
    "MissionConfig",
    "RegraspConfig",
    "Scenario",
    "ScenarioError",
    "SensorConfig",
    "default_bias_max",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
]


#: The load estimate's gain (15b) where a scenario does not set `controller.gamma_bias` (kg/s^2 per axis).
DEFAULT_GAMMA_BIAS = (1.0, 1.0, 1.0)


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class ControllerConfig:
    kp: float
    kr: float
    gamma: tuple[float, float, float]
    drag_initial: tuple[float, float, float]
    drag_max: tuple[float, float, float]
    mass: tuple[float, float, float]  # the controller's model of M (defaults to the vessel's)
    gamma_bias: tuple[float, float, float] = (1.0, 1.0, 1.0)  # gain of the load estimate (15b); 0: off
    bias_max: tuple[float, float, float] | None = None  # its projection bound, N, N, N m (None: from the layout)


@dataclass(frozen=True)
class MissionConfig:
    mode: str                     # "track" (trapezoid of (24)) or "regulate" (Section VI)
    start: tuple[float, float, float]  # x m, y m, psi rad
    goal: tuple[float, float, float]
    max_velocity: tuple[float, float, float]
    max_acceleration: tuple[float, float, float]
    duration: float
    margin: float = 0.2
    sync: bool = True             # a straight track line (engine.trajectory); False: eq (24) per axis


@dataclass(frozen=True)
class SensorConfig:
    velocity: str = "true"        # "true" or "estimated" (backward difference + low-pass)
    quantization: float = 0.0     # m
    noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, m, rad
    latency_s: float = 0.0
    filter_tau: float = 0.5       # s
    seed: int = 0


@dataclass(frozen=True)
class Fault:
    """A tug lost at a sim time. Files name the tug by its id (`id = 1..N`, the scenario's order, as every
    event, alarm and recording does); `tug` is the 0-based layout index the engine masks by."""

    tug: int      # 0-based layout index (= id - 1)
    at_s: float   # sim time the tug is lost

    @property
    def id(self) -> int:
        return self.tug + 1


@dataclass(frozen=True)
class RegraspConfig:
    """`[faults] regrasp = true`: after a loss that breaks force closure the survivors move to a new layout."""

    speed: float = 0.5            # m/s, a tug's transit speed along the hull
    quality: float = 0.5          # accept the least-transit layout within this fraction of the best capability
    spacing: float | None = None  # m between contacts (None: engine.placement.default_spacing)
    cone_deg: float = 0.0         # allowed push angle from the inward normal


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    vessel: Vessel
    hull: Hull
    layout: Layout
    controller: ControllerConfig
    mission: MissionConfig
    sensor: SensorConfig
    rate_hz: float
    allocator: str
    workspace: tuple[float, float, float, float] | None = None
    faults: tuple[Fault, ...] = ()
    source: str = "built-in"
    regrasp: RegraspConfig | None = None
    chart: Chart = Chart()         # [area] and [[nogo]] (engine.zones): empty when the file gives neither

    @property
    def bias_max(self) -> tuple[float, float, float]:
        """The load estimate's projection bound in force: `controller.bias_max`, else `default_bias_max` of the
        layout (so a fleet's own tugs set it when the scenario does not)."""
        b = self.controller.bias_max
        return default_bias_max(self.layout) if b is None else b

    def with_(self, **changes: Any) -> Scenario:  # each a field's new value, of that field's type
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-ready description (the recording's /config)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "vessel": {"mass": list(self.vessel.mass), "drag": list(self.vessel.drag),
                       "current": list(self.vessel.current), "wind": list(self.vessel.wind)},
            "hull": {"name": self.hull.name, "polygon": self.hull.vertices.tolist()},
            "tugs": self.layout.as_dict(),
            "controller": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.controller).items()},
            "mission": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.mission).items()},
            "sensor": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.sensor).items()},
            "rate_hz": self.rate_hz,
            "allocator": self.allocator,
            "workspace": None if self.workspace is None else list(self.workspace),
            "faults": [{"id": f.id, "at_s": f.at_s} for f in self.faults],
            "regrasp": None if self.regrasp is None else asdict(self.regrasp),
            **({} if self.chart.empty else self.chart.as_dict()),
        }


class _Table(FieldReader):
    """A scenario table: FieldReader raising ScenarioError."""

    def __init__(self, data: object, path: str, where: str, error: type[Exception] | None = None) -> None:
        super().__init__(data, path, where, ScenarioError)

    _name = FieldReader.name

    def done(self, hint: str = "check the spelling against the built-in scenarios") -> None:
        super().done(hint)


def _flag(t: _Table, key: str, default: bool) -> bool:
    v = t.get(key, default)
    if not isinstance(v, bool):
        raise t.err(key, f"must be true or false, got {v!r}")
    return v


def _hull(t: _Table) -> Hull:
    kind = t.text("kind", choices=("paper-sim", "yard-patrol", "rectangle", "polygon"))
    try:
        if kind == "paper-sim":
            h = Hull.paper_sim()
        elif kind == "yard-patrol":
            h = Hull.yard_patrol()
        elif kind == "rectangle":
            h = Hull.rectangle(t.num("length", positive=True), t.num("width", positive=True))
        else:
            v = t.get("vertices")
            if not isinstance(v, list) or len(v) < 3:
                raise t.err("vertices", "expected a list of at least 3 [x, y] points")
            h = Hull([list(_Table({"p": p}, t._name(f"vertices[{i}]"), t.where).vec("p", 2)) for i, p in enumerate(v)])
    except ValueError as e:
        if isinstance(e, ScenarioError):
            raise
        raise ScenarioError(f"{t.where}: hull: {e}") from None
    t.done()
    return h


def _layout(t: _Table, hull: Hull) -> Layout:
    u_default = t.num("u_max", positive=True) if t.has("u_max") else None
    tugs = t.get("tugs")
    if not isinstance(tugs, list):
        raise t.err("tugs", "expected a list of tug tables")
    if len(tugs) < 4:
        raise t.err("tugs", f"force closure needs at least 4 tugs (the paper's N >= 4), got {len(tugs)}")
    pts, al, um = [], [], []
    for i, raw in enumerate(tugs):
        g = _Table(raw, f"{t._name('tugs')}[{i}]", t.where)
        if g.has("x") or g.has("y"):
            p, th = hull.contact(x=g.num("x"), y=g.num("y"))
        else:
            p, th = hull.contact(theta=math.radians(g.num("theta_deg")),
                                 r=g.num("r", positive=True) if g.has("r") else None)
        a = math.radians(g.num("alpha_deg")) if g.has("alpha_deg") else hull.inward_normal(th)
        if g.has("u_max"):
            u = g.num("u_max", positive=True)
        elif u_default is not None:
            u = u_default
        else:
            raise g.err("u_max", "missing (set it per tug or as swarm.u_max)")
        g.done()
        pts.append(p)
        al.append(a)
        um.append(u)
    t.done()
    layout = Layout(np.array(pts), np.array(al), np.array(um))
    if not force_closure(layout.B):
        raise ScenarioError(f"{t.where}: swarm.tugs: the layout has no force closure (its pushes do not positively span "
                            f"every wrench direction)")
    return layout


def parse_scenario(data: dict, where: str = "scenario") -> Scenario:
    """Build a Scenario from parsed TOML (`where` names the source in error messages)."""
    root = _Table(data, "", where)
    name = root.text("name")
    description = root.text("description", "")
    v = root.table("vessel")
    try:
        vessel = Vessel(v.vec("mass", 3, positive=True), v.vec("drag", 3, nonneg=True),
                        v.vec("current", 2, (0.0, 0.0)), v.vec("wind", 3, (0.0, 0.0, 0.0)))
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None
    v.done()
    hull = _hull(root.table("hull"))
    layout = _layout(root.table("swarm"), hull)

    c = root.table("controller")
    dmax = c.vec("drag_max", 3, nonneg=True)
    dinit = c.vec("drag_initial", 3, nonneg=True)
    for i in range(3):
        if dinit[i] > dmax[i]:
            raise c.err(f"drag_initial[{i}]", f"{dinit[i]:g} exceeds drag_max[{i}] = {dmax[i]:g}")
    ctl = ControllerConfig(c.num("kp", positive=True), c.num("kr", positive=True),
                           c.vec("gamma", 3, (1.0, 1.0, 1.0), nonneg=True), dinit, dmax,
                           c.vec("mass", 3, vessel.mass, positive=True),
                           c.vec("gamma_bias", 3, DEFAULT_GAMMA_BIAS, nonneg=True),
                           c.vec("bias_max", 3, nonneg=True) if c.has("bias_max") else None)
    c.done()

    m = root.table("mission")
    st = m.vec("start", 3, (0.0, 0.0, 0.0))
    gl = m.vec("goal", 3)
    margin = m.num("margin", 0.2, nonneg=True)
    if margin >= 1:
        raise m.err("margin", f"must be below 1, got {margin:g}")
    mission = MissionConfig(
        m.text("mode", "track", choices=("track", "regulate")),
        (st[0], st[1], math.radians(st[2])), (gl[0], gl[1], math.radians(gl[2])),
        m.vec("max_velocity", 3, positive=True), m.vec("max_acceleration", 3, positive=True),
        m.num("duration", positive=True), margin, _flag(m, "sync", True),
    )
    m.done()

    s = root.table("sensor", optional=True)
    if s is None:
        sensor = SensorConfig()
    else:
        ns = s.vec("noise_std", 3, (0.0, 0.0, 0.0), nonneg=True)
        seed = s.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise s.err("seed", f"must be a non-negative integer, got {seed!r}")
        sensor = SensorConfig(s.text("velocity", "true", choices=("true", "estimated")),
                              s.num("quantization", 0.0, nonneg=True), (ns[0], ns[1], math.radians(ns[2])),
                              s.num("latency_s", 0.0, nonneg=True), s.num("filter_tau", 0.5, nonneg=True), seed)
        s.done()

    sim = root.table("sim", optional=True)
    rate, alloc = 100.0, "daqp"
    if sim is not None:
        rate = sim.num("rate_hz", 100.0, positive=True)
        alloc = sim.text("allocator", "daqp")
        sim.done()
    from .allocation import ALLOCATORS
    if alloc not in ALLOCATORS:
        raise ScenarioError(f"{where}: sim.allocator: unknown allocator {alloc!r}; choose from {', '.join(ALLOCATORS)}")

    ws = root.table("workspace", optional=True)
    workspace = None
    if ws is not None:
        wx, wy = ws.vec("x", 2), ws.vec("y", 2)
        if wx[0] >= wx[1] or wy[0] >= wy[1]:
            raise ScenarioError(f"{where}: workspace: need x = [min, max] and y = [min, max] with min < max")
        workspace = (wx[0], wx[1], wy[0], wy[1])
        ws.done()

    chart = parse_chart(root.get("area", None), root.get("nogo", None), where, ScenarioError)

    faults = []
    regrasp = None
    raw_faults = root.get("faults", [])
    fpath = "faults"
    if isinstance(raw_faults, dict):
        # The table form: [faults] regrasp = true, tug_speed, regrasp_quality, spacing, cone_deg, lost = [...]
        ftab = _Table(raw_faults, "faults", where)
        rg = ftab.get("regrasp", False)
        if not isinstance(rg, bool):
            raise ftab.err("regrasp", f"must be true or false, got {rg!r}")
        speed = ftab.num("tug_speed", 0.5, positive=True)
        quality = ftab.num("regrasp_quality", 0.5, positive=True, hi=1.0)
        spacing = ftab.num("spacing", nonneg=True) if ftab.has("spacing") else None
        cone = ftab.num("cone_deg", 0.0, nonneg=True)
        if cone >= 90.0:
            raise ftab.err("cone_deg", f"must be below 90, got {cone:g}")
        raw_faults = ftab.get("lost", [])
        fpath = "faults.lost"
        ftab.done()
        if rg:
            regrasp = RegraspConfig(speed, quality, spacing, cone)
    if not isinstance(raw_faults, list):
        raise root.err("faults", "expected a list of {id, at_s} tables (or a [faults] table with lost = [...])")
    for i, f in enumerate(raw_faults):
        ft = _Table(f, f"{fpath}[{i}]", where)
        faults.append(Fault(_fault_index(ft, layout.n), ft.num("at_s", nonneg=True)))
        ft.done()
    root.done()
    return Scenario(name, description, vessel, hull, layout, ctl, mission, sensor, rate, alloc, workspace,
                    tuple(faults), where, regrasp, chart)


def _fault_index(ft: _Table, n: int) -> int:
    """The 0-based layout index of a fault entry's tug: `id = 1..n` (the tug's id), or the legacy `tug = 0..n-1`
    (a 0-based index, what files written before tug ids used; still read, never both)."""
    if ft.has("id") and ft.has("tug"):
        raise ft.err("id", "give the tug's id (id = 1..N) or the legacy 0-based index (tug = 0..N-1), not both")
    if ft.has("id"):
        v = ft.get("id")
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= n:
            raise ft.err("id", f"must be a tug id 1..{n} (the scenario's order), got {v!r}")
        return v - 1
    v = ft.get("tug", None)
    if v is None:
        raise ft.err("id", f"missing: the tug lost, by id 1..{n}")
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < n:
        raise ft.err("tug", f"must be a legacy 0-based tug index 0..{n - 1} (or give id = 1..{n}), got {v!r}")
    return v


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios."""
    d = resources.files("engine") / "scenarios"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a TOML file by path."""
    s = str(name_or_path)
    if s in list_scenarios():
        text = (resources.files("engine") / "scenarios" / f"{s}.toml").read_text()
        where = f"{s}.toml"
    else:
        p = Path(s)
        if not p.is_file():
            raise ScenarioError(f"scenario {s!r}: no such built-in scenario ({', '.join(list_scenarios())}) or file")
        data, _ = read_toml_file(p, ScenarioError, f"scenario {s}")
        return parse_scenario(data, str(p))
    return parse_scenario(parse_toml(text, where, ScenarioError), where)
