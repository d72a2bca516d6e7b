"""Tugswarm's numerical engine: pure numerics, importable in a notebook (numpy, scipy, osqp, daqp only).

    from engine import allocate, force_closure, wrench_bound, load_scenario, Simulation

Modules: vessel (eq 1-3), hull (contacts and B, eq 4-5), grasp (force closure, eq 6, attainable set and
capability), allocation (eq 20-21, one class per method), controller (eq 7-16), trajectory (eq 24 and the
capability check of Remark 3.2), estimation (Section VI), scenario (TOML scenarios), autopilot (one control
step), sim (headless runs, with re-grasp after a loss), placement (layout design and re-grasp plans), heading
(the compass convention people read, beside the math angle the engine computes in).
"""

import importlib
from typing import TYPE_CHECKING

# The names below load their module on first use (PEP 562), so `import engine.heading` (the console's client,
# `ctl`) costs no scipy, osqp or shapely; `from engine import allocate` works as before.
if TYPE_CHECKING:
    from .allocation import ALLOCATORS, AllocationError, Allocator, allocate, make_allocator
    from .autopilot import Autopilot, ClosureLost, Tick
    from .controller import AdaptiveController, feedforward_wrench
    from .estimation import PoseSensor, VelocityEstimator
    from .grasp import (
        AttainableSet,
        CapabilityCurve,
        ConsequenceAnalysis,
        capability_curve,
        closure_margin,
        consequence_analysis,
        force_closure,
        wrench_bound,
    )
    from .hull import PAPER_LAYOUT, Hull, Layout, effectiveness_matrix
    from .placement import (
        HeatMap,
        LayoutQuality,
        Perimeter,
        Placement,
        PlacementError,
        RegraspPlan,
        design_wrenches,
        heat_map,
        layout_quality,
        place,
        plan_regrasp,
    )
    from .scenario import Scenario, ScenarioError, list_scenarios, load_scenario, parse_scenario
    from .sim import Simulation, build_autopilot
    from .trajectory import Plan, Trajectory, Trapezoid, Unreachable, plan_trajectory
    from .vessel import Vessel, rotation, wrap_angle

_LAZY = {
    **dict.fromkeys(("ALLOCATORS", "AllocationError", "Allocator", "allocate", "make_allocator"), "allocation"),
    **dict.fromkeys(("Autopilot", "ClosureLost", "Tick"), "autopilot"),
    **dict.fromkeys(("AdaptiveController", "feedforward_wrench"), "controller"),
    **dict.fromkeys(("PoseSensor", "VelocityEstimator"), "estimation"),
    **dict.fromkeys((
        "AttainableSet", "CapabilityCurve", "ConsequenceAnalysis", "capability_curve", "closure_margin",
        "consequence_analysis", "force_closure", "wrench_bound"
    ), "grasp"),
    **dict.fromkeys(("PAPER_LAYOUT", "Hull", "Layout", "effectiveness_matrix"), "hull"),
    **dict.fromkeys((
        "HeatMap", "LayoutQuality", "Perimeter", "Placement", "PlacementError", "RegraspPlan", "design_wrenches",
        "heat_map", "layout_quality", "place", "plan_regrasp"
    ), "placement"),
    **dict.fromkeys(("Scenario", "ScenarioError", "list_scenarios", "load_scenario", "parse_scenario"), "scenario"),
    **dict.fromkeys(("Simulation", "build_autopilot"), "sim"),
    **dict.fromkeys(("Plan", "Trajectory", "Trapezoid", "Unreachable", "plan_trajectory"), "trajectory"),
    **dict.fromkeys(("Vessel", "rotation", "wrap_angle"), "vessel"),
}


def __getattr__(name: str) -> object:  # the named class, function or table of its module
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'engine' has no attribute {name!r}")
    value = getattr(importlib.import_module("." + mod, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "ALLOCATORS",
    "PAPER_LAYOUT",
    "AdaptiveController",
    "AllocationError",
    "Allocator",
    "AttainableSet",
    "Autopilot",
    "CapabilityCurve",
    "ClosureLost",
    "ConsequenceAnalysis",
    "HeatMap",
    "Hull",
    "Layout",
    "LayoutQuality",
    "Perimeter",
    "Placement",
    "PlacementError",
    "Plan",
    "PoseSensor",
    "RegraspPlan",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "Tick",
    "Trajectory",
    "Trapezoid",
    "Unreachable",
    "VelocityEstimator",
    "Vessel",
    "allocate",
    "build_autopilot",
    "capability_curve",
    "closure_margin",
    "consequence_analysis",
    "design_wrenches",
    "effectiveness_matrix",
    "feedforward_wrench",
    "force_closure",
    "heat_map",
    "layout_quality",
    "list_scenarios",
    "load_scenario",
    "make_allocator",
    "parse_scenario",
    "place",
    "plan_regrasp",
    "plan_trajectory",
    "rotation",
    "wrap_angle",
    "wrench_bound",
]
assert set(__all__) <= set(_LAZY), "every exported name has a module to load it from"
