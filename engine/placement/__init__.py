"""Placement design and re-grasp: where the swarm should push, and how it re-forms after losing a tug.

Pure numerics (no I/O, threads or clocks). Geometry is in the body frame; perimeter positions `s` are arc
lengths (m) along the hull boundary, counter-clockwise from vertex 0.

The quality of a layout is measured on the attainable set Z = B [0, u_max]^N in the scaled wrench space
(Fx, Fy, Mz / L), L a length (default half the hull's largest dimension):

* `capability`: the radius (N) of the largest ball about 0 inside Z, Ferrari and Canny's quality for bounded
  one-way pushes. Z is a zonotope whose facet normals are among the unit cross products of column pairs, its
  support is h(n) = sum_i u_i max(0, n . b_i), and the radius is min over those normals of h(n).
* `demand`: the largest factor lam with lam * W inside Z for a design set W of wrenches; it equals
  min_n h(n) / omega(n), omega the support function of W (a tiny ball is added to W so that a layout without
  force closure scores 0). lam >= 1 means the set is covered, with relative margin 1 - 1/lam.
* `tolerate = k`: the quality after the worst loss of up to k tugs. The intact normals describe every
  remainder exactly (each facet of a remainder is spanned by two surviving columns), so the worst loss is
  closed form per normal: h(n) minus the sum of its k largest per-tug shares u_i max(0, n . b_i).

The search (`place`) is global over the perimeter: every start (random feasible layouts, plus given ones)
runs coordinate ascent where each move puts one tug at its best station among all candidate stations on the
whole perimeter (every station's objective computed at once, exactly), then refines around the result on
finer grids. It is deterministic for a given seed. `plan_regrasp` designs a new layout for the tugs that
survive a loss and moves them there along the perimeter with no tug passing another.

    perimeter.py  Perimeter (stations by arc length), PlacementError, default sizes
    quality.py    the exact objective (capability, demand, tolerate k), layout_quality
    search.py     place (check_swarm_size: whether N tugs can tolerate K losses, before a search)
    heatmap.py    heat_map: what one more tug would add
    regrasp.py    plan_regrasp, transit_target, transit_done, ordered_transit
"""

from .heatmap import HeatMap, heat_map
from .perimeter import Perimeter, PlacementError, default_length, default_spacing, min_tugs
from .quality import LayoutQuality, demand_factor, design_wrenches, inradius, layout_quality
from .regrasp import RegraspPlan, ordered_transit, plan_regrasp, transit_done, transit_target
from .search import Placement, check_swarm_size, place

__all__ = [
           "HeatMap",
           "LayoutQuality",
           "Perimeter",
           "Placement",
           "PlacementError",
           "RegraspPlan",
           "check_swarm_size",
           "default_length",
           "default_spacing",
           "demand_factor",
           "design_wrenches",
           "heat_map",
           "inradius",
           "layout_quality",
           "min_tugs",
           "ordered_transit",
           "place",
           "plan_regrasp",
           "transit_done",
           "transit_target",
]
