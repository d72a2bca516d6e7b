"""The route planner (issue 21): the shortest way for the barge's centre from a start to a goal around the
no-go zones, on a visibility graph, then the route's waypoints (legs of straight track lines).

Each zone is inflated by the hull's reach (its half-diagonal, so any heading clears) plus the zone's margin;
the centre's path must then stay outside every inflated zone and inside the operating area shrunk by the reach.
The inflation's round corners are polygons *circumscribed* about the true arcs (radius r / cos(pi / 4q) with q
segments per quarter circle), so a path along their edges keeps at least the asked distance. In the plane, the
shortest path around polygonal obstacles runs along straight segments between their convex vertices: the
visibility graph over those vertices (plus start, goal and the area's reflex corners) with scipy's Dijkstra
gives it exactly for the inflated polygons. Pure numerics; shapely 2 does the geometry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry import Point

from .trajectory import Unreachable
from .zones import Chart, hull_reach

if TYPE_CHECKING:
    from shapely.geometry.base import BaseGeometry

__all__ = ["RoutePlan", "inflated_obstacles", "plan_route"]

#: segments per quarter circle of the inflated corners
QUAD_SEGS = 2
#: extra clearance (m) beyond reach + margin, against rounding
EPS = 0.02


@dataclass(frozen=True)
class RoutePlan:
    """The planner's answer: the centre's polyline from start to goal (m) and its length."""

    points: tuple[tuple[float, float], ...]   # start first, goal last
    length_m: float

    def waypoints(self, start_psi: float, goal_psi: float) -> list[tuple[float, float, float]]:
        """(x, y, psi) of each waypoint after the start: intermediate ones keep the start's heading (the
        inflation clears the hull at any heading), the last takes the goal's."""
        out = [(x, y, start_psi) for x, y in self.points[1:-1]]
        gx, gy = self.points[-1]
        return [*out, (gx, gy, goal_psi)]


def inflated_obstacles(chart: Chart, reach: float) -> list:
    """Each zone inflated by reach + margin + EPS (circumscribed corners), in the chart's order."""
    k = 1.0 / math.cos(math.pi / (4 * QUAD_SEGS))
    return [z.geom.buffer((reach + z.margin_m + EPS) * k, quad_segs=QUAD_SEGS) for z in chart.nogo]


def _vertices(geom: BaseGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The convex corners of a (multi)polygon's outer rings (only those can be on a shortest path around it),
    with their ring neighbours (previous, next): arrays (k, 2) each. Holes (free space enclosed by obstacles)
    give every corner, with itself as neighbours (no tangency test)."""
    pts, prv, nxt = [], [], []
    polys = getattr(geom, "geoms", [geom])
    for p in polys:
        for ring in p.interiors:
            c = np.asarray(ring.coords)[:-1]
            pts.append(c)
            prv.append(c)
            nxt.append(c)
        c = np.asarray(p.exterior.coords)[:-1]
        pr, nx = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
        cross = (c[:, 0] - pr[:, 0]) * (nx[:, 1] - c[:, 1]) - (c[:, 1] - pr[:, 1]) * (nx[:, 0] - c[:, 0])
        convex = (cross > 0) == p.exterior.is_ccw   # a left turn on a counter-clockwise ring
        pts.append(c[convex])
        prv.append(pr[convex])
        nxt.append(nx[convex])
    z = np.zeros((0, 2))
    return (np.concatenate(pts) if pts else z, np.concatenate(prv) if prv else z,
            np.concatenate(nxt) if nxt else z)


def _tangent(P: np.ndarray, prv: np.ndarray, nxt: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Whether the line P[i] -> P[j] leaves both of P[i]'s ring neighbours on one side (a shortest path bends
    round a corner only along such a line); nodes that are their own neighbours always pass."""
    d = P[j] - P[i]
    a, b = prv[i] - P[i], nxt[i] - P[i]
    ca = d[:, 0] * a[:, 1] - d[:, 1] * a[:, 0]
    cb = d[:, 0] * b[:, 1] - d[:, 1] * b[:, 0]
    return ca * cb >= -1e-12


def _area_corners(inner: BaseGeometry) -> list[tuple[float, float]]:
    """The reflex corners of the free area's boundary (where a path inside must bend), nudged inside."""
    c = np.asarray(inner.exterior.coords)[:-1]
    ccw = inner.exterior.is_ccw
    prev, nxt = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
    cross = (c[:, 0] - prev[:, 0]) * (nxt[:, 1] - c[:, 1]) - (c[:, 1] - prev[:, 1]) * (nxt[:, 0] - c[:, 0])
    reflex = (cross < 0) == ccw
    pts = []
    cen = np.asarray(inner.centroid.coords[0])
    for p in c[reflex]:
        d = cen - p
        n = float(np.hypot(*d))
        pts.append(tuple(p + (d / n) * 1e-3 if n > 0 else p))
    return pts


def _free(pts: ArrayLike, tree: shapely.STRtree | None, inner: BaseGeometry | None) -> np.ndarray:
    """Which points (k, 2) lie inside `inner` (None: anywhere) and in no blocking shape of `tree` (None: none)."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    geoms = shapely.points(pts)
    ok = np.ones(len(pts), dtype=bool) if inner is None else shapely.covers(inner, geoms)
    if tree is not None and len(pts):
        ok[tree.query(geoms, predicate="intersects")[0]] = False
    return ok


def plan_route(chart: Chart, hull_vertices: ArrayLike, start: Sequence[float] | np.ndarray,
               goal: Sequence[float] | np.ndarray) -> RoutePlan:
    """The shortest centre path start (x, y, ...) -> goal (x, y, ...) clear of every zone by the hull's reach plus
    its margin and inside the area (see the module); Unreachable when the start or goal is not clear or no way
    exists, naming why."""
    reach = hull_reach(hull_vertices)
    s = (float(start[0]), float(start[1]))
    g = (float(goal[0]), float(goal[1]))
    parts = inflated_obstacles(chart, reach)
    obst = shapely.union_all(parts) if parts else None
    inner = chart.inner(reach)
    # Touching an inflated edge is allowed: the blocking shapes are shrunk by a micrometre.
    blocked = [p.buffer(-1e-6) for p in parts]
    tree = shapely.STRtree(blocked) if blocked else None
    for name, p in (("start", s), ("goal", g)):
        if inner is not None and not inner.covers(Point(p)):
            raise Unreachable(f"the {name} ({p[0]:g}, {p[1]:g}) m is outside the operating area (the centre must "
                              f"stay {reach:.2f} m inside)")
        hit = [] if tree is None else tree.query(Point(p), predicate="intersects")
        if len(hit):
            z = chart.nogo[int(hit[0])]
            raise Unreachable(f"the {name} ({p[0]:g}, {p[1]:g}) m is within reach of no-go zone {z.name!r} (the "
                              f"hull's half-diagonal {reach:.2f} m plus its margin {z.margin_m:g} m)")
    P = np.array([s, g], dtype=float)
    prv, nxt = P.copy(), P.copy()
    if obst is not None:
        v, vp, vn = _vertices(obst)
        keep = _free(v, tree, inner)
        P, prv, nxt = (np.concatenate([A, B[keep]]) for A, B in ((P, v), (prv, vp), (nxt, vn)))
    if inner is not None:
        c = np.asarray(_area_corners(inner)).reshape(-1, 2)
        c = c[_free(c, tree, None)]
        P, prv, nxt = (np.concatenate([A, c]) for A in (P, prv, nxt))
    n = len(P)
    i, j = np.triu_indices(n, 1)
    t = _tangent(P, prv, nxt, i, j) & _tangent(P, prv, nxt, j, i)
    i, j = i[t], j[t]
    segs = shapely.linestrings(np.stack([P[i], P[j]], axis=1))
    ok = np.ones(len(segs), dtype=bool)
    if tree is not None:
        hit = tree.query(segs, predicate="intersects")[0]
        ok[hit] = False
    if inner is not None:
        shapely.prepare(inner)
        ok[ok] = shapely.covers(inner, segs[ok])
    W = np.zeros((n, n))
    L = np.hypot(*(P[j] - P[i]).T)
    W[i[ok], j[ok]] = np.maximum(L[ok], 1e-12)
    W = W + W.T
    from scipy.sparse.csgraph import dijkstra  # here: scipy.sparse is not paid for by every importer

    dist, pred = dijkstra(W, directed=False, indices=0, return_predecessors=True)
    if not math.isfinite(dist[1]):
        raise Unreachable("no way around the no-go zones from here to the goal inside the operating area")
    path = [1]
    while path[-1] != 0:
        path.append(int(pred[path[-1]]))
    pts = tuple((float(P[k, 0]), float(P[k, 1])) for k in reversed(path))
    return RoutePlan(pts, float(dist[1]))
