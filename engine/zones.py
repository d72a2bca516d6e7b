"""The harbour's chart: an operating area and no-go zones, and the check of a path against them (shapely 2).

A scenario (or fleet) file may give

    [area]
    polygon = [[x, y], ...]          # m, world frame: the barge's centre must stay inside, the hull's reach
                                     # (its half-diagonal: the largest distance of a hull vertex from the centre)
                                     # inside the boundary
    [[nogo]]
    name = "quay"
    polygon = [[x, y], ...]          # the hull's swept area must stay margin_m clear of it
    margin_m = 2.0                   # default 0

`check_path` tests poses sampled along a path (K, 3): the centre against the area shrunk by the reach, and the
hull's swept area (the convex hull of the hull at each pair of consecutive samples, exact for a translating
convex hull, conservative for a non-convex one) against every zone, and raises `Unreachable` naming the zone
(or the area) and where. `check_transits` tests a re-grasp's transits: each moving tug's path along the hull's
outline, at the barge's pose, swept by the tug's reach beyond the outline (`tug_reach`), against every zone.
Nothing here does I/O or keeps state beyond the frozen Chart.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry import Polygon

from .fields import FieldReader
from .trajectory import Trajectory, Unreachable

if TYPE_CHECKING:
    from shapely.geometry.base import BaseGeometry

__all__ = [
    "TUG_REACH_FRACTION",
    "Chart",
    "Zone",
    "area_violation",
    "check_path",
    "check_trajectory",
    "check_transits",
    "hull_polygons",
    "hull_reach",
    "parse_chart",
    "path_samples",
    "swept_pairs",
    "tug_reach",
]

#: How far a tug reaches beyond the hull's outline on a transit, as a fraction of the hull's half-diagonal: the
#: fleets and scenarios give no tug size (a tank's pump is a few cm, a harbour tug as long as a third of the
#: barge); a quarter of the half-diagonal is the tank's tug (0.16 m on the 1.2 m yard patrol model).
TUG_REACH_FRACTION = 0.25


def _polygon(points: object, what: str, error: type[Exception]) -> Polygon:
    """A valid simple polygon of at least 3 finite [x, y] points, else `error` naming `what`."""
    if not isinstance(points, list) or len(points) < 3:
        raise error(f"{what}: expected a list of at least 3 [x, y] points")
    pts = []
    for i, p in enumerate(points):
        if (not isinstance(p, (list, tuple)) or len(p) != 2
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in p)):
            raise error(f"{what}[{i}]: expected [x, y], two finite numbers (m), got {p!r}")
        pts.append((float(p[0]), float(p[1])))
    poly = Polygon(pts)
    if not poly.is_valid or poly.area <= 0.0:
        raise error(f"{what}: not a simple polygon of positive area ({shapely.is_valid_reason(poly)}): "
                    f"its edges must not cross")
    return poly


@dataclass(frozen=True)
class Zone:
    """A no-go zone: the hull's swept area must stay `margin_m` (m) clear of `polygon` (world frame, m)."""

    name: str
    polygon: tuple[tuple[float, float], ...]
    margin_m: float = 0.0
    geom: Polygon = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "geom", _polygon([list(p) for p in self.polygon], f"nogo {self.name!r}.polygon",
                                                  ValueError))
        shapely.prepare(self.geom)

    def as_dict(self) -> dict:
        return {"name": self.name, "polygon": [list(p) for p in self.polygon], "margin_m": self.margin_m}


@dataclass(frozen=True)
class Chart:
    """The operating area (None: unbounded) and the no-go zones."""

    area: tuple[tuple[float, float], ...] | None = None
    nogo: tuple[Zone, ...] = ()
    area_geom: Polygon | None = field(init=False, repr=False, compare=False)
    _inner: dict = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        g = None if self.area is None else _polygon([list(p) for p in self.area], "area.polygon", ValueError)
        object.__setattr__(self, "area_geom", g)

    def inner(self, reach: float) -> BaseGeometry | None:
        """Where the centre may be: the area shrunk by `reach` (m), prepared and kept per reach; None: no area."""
        if self.area_geom is None:
            return None
        g = self._inner.get(reach)
        if g is None:
            g = self.area_geom.buffer(-reach)
            shapely.prepare(g)
            if len(self._inner) > 8:
                self._inner.clear()
            self._inner[reach] = g
        return g

    @property
    def empty(self) -> bool:
        return self.area is None and not self.nogo

    def as_dict(self) -> dict:
        return {"area": None if self.area is None else [list(p) for p in self.area],
                "nogo": [z.as_dict() for z in self.nogo]}


def parse_chart(area: object, nogo: object, where: str, error: type[Exception]) -> Chart:
    """The chart of a file's `[area]` table and `[[nogo]]` list (None when absent); `error` names the field."""
    area_pts = None
    if area is not None:
        t = FieldReader(area, "area", where, error)
        raw = t.get("polygon")
        area_pts = tuple(_polygon(raw, f"{where}: area.polygon", error).exterior.coords[:-1])
        t.done("[area] takes polygon = [[x, y], ...] only")
    zones: list[Zone] = []
    if nogo is not None:
        if not isinstance(nogo, list):
            raise error(f"{where}: nogo: expected a list of [[nogo]] tables (name, polygon, margin_m)")
        for i, raw in enumerate(nogo):
            t = FieldReader(raw, f"nogo[{i}]", where, error)
            name = t.text("name")
            if not name.strip():
                raise t.err("name", "must not be empty")
            if any(z.name == name for z in zones):
                raise t.err("name", f"{name!r} names two zones: names must be unique")
            poly = _polygon(t.get("polygon"), f"{where}: nogo[{i}] ({name!r}).polygon", error)
            margin = t.num("margin_m", 0.0, nonneg=True)
            t.done("[[nogo]] takes name, polygon and margin_m")
            zones.append(Zone(name, tuple(poly.exterior.coords[:-1]), margin))
    return Chart(area_pts, tuple(zones))


def hull_reach(hull_vertices: ArrayLike) -> float:
    """The hull's half-diagonal: the largest distance (m) of a vertex from the body origin (the centre)."""
    v = np.asarray(hull_vertices, dtype=float).reshape(-1, 2)
    return float(np.max(np.hypot(v[:, 0], v[:, 1])))


def hull_polygons(hull_vertices: ArrayLike, poses: ArrayLike) -> np.ndarray:
    """The hull (body-frame vertices (n, 2)) placed at each pose (K, 3): an array of K shapely Polygons."""
    v = np.asarray(hull_vertices, dtype=float).reshape(-1, 2)
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    c, s = np.cos(P[:, 2])[:, None], np.sin(P[:, 2])[:, None]
    x = P[:, 0:1] + c * v[:, 0] - s * v[:, 1]
    y = P[:, 1:2] + s * v[:, 0] + c * v[:, 1]
    return shapely.polygons(np.stack([x, y], axis=-1))


def swept_pairs(hull_vertices: ArrayLike, poses: ArrayLike) -> np.ndarray:
    """The swept area between consecutive poses: the convex hull of the hull at poses k and k+1, (K-1,) (one
    pose: the hull there)."""
    polys = hull_polygons(hull_vertices, poses)
    if len(polys) < 2:
        return polys
    return shapely.convex_hull(shapely.union(polys[:-1], polys[1:]))


def path_samples(length_m: float, turn_rad: float, reach: float) -> int:
    """How many poses to sample a path with: a step of at most a quarter of the reach along it, and of at most
    5 degrees of turn (the convex hull of two placements then covers the sweep to a few cm), 2..4000."""
    n = max(length_m / max(0.25 * reach, 1e-6), abs(turn_rad) / math.radians(5.0))
    return int(min(max(math.ceil(n) + 1, 2), 4000))


def area_violation(chart: Chart, reach: float, xy: Sequence[float] | np.ndarray) -> float:
    """How far (m) the centre at xy (x, y) is beyond the area shrunk by the reach: 0 inside or without an area."""
    inner = chart.inner(reach)
    if inner is None:
        return 0.0
    p = shapely.Point(float(xy[0]), float(xy[1]))
    if inner.is_empty:
        return math.inf
    return 0.0 if inner.covers(p) else float(inner.distance(p))


def check_path(chart: Chart, hull_vertices: ArrayLike, poses: ArrayLike, what: str = "the path") -> None:
    """Raise Unreachable if poses (K, 3) leave the operating area (the centre within the hull's reach of its
    edge, or outside) or the swept hull comes within a zone's margin: the message names the zone and where."""
    if chart.empty:
        return
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    reach = hull_reach(hull_vertices)
    if chart.area_geom is not None:
        inner = cast("BaseGeometry", chart.inner(reach))  # not None: the chart has an area
        ok = shapely.covers(inner, shapely.points(P[:, :2])) if not inner.is_empty else np.zeros(len(P), dtype=bool)
        if not np.all(ok):
            k = int(np.argmin(ok))
            raise Unreachable(f"{what} leaves the operating area at ({P[k, 0]:.1f}, {P[k, 1]:.1f}) m: the barge's "
                              f"centre must stay {reach:.2f} m (the hull's half-diagonal) inside the area")
    if not chart.nogo:
        return
    swept = swept_pairs(hull_vertices, P)
    for z in chart.nogo:
        d = shapely.distance(swept, z.geom)
        bad = d < z.margin_m - 1e-9 if z.margin_m > 0 else shapely.intersects(swept, z.geom)
        if np.any(bad):
            k = int(np.argmax(bad))
            how = "crosses" if d[k] <= 0.0 else f"comes {d[k]:.2f} m from"
            raise Unreachable(f"{what} {how} no-go zone {z.name!r} near ({P[k, 0]:.1f}, {P[k, 1]:.1f}) m (the hull "
                              f"must stay {z.margin_m:g} m clear)")


def check_trajectory(chart: Chart, hull_vertices: ArrayLike, trajectory: Trajectory, what: str = "the path", *,
                     bent: bool = False) -> None:
    """`check_path` on poses sampled along a planned trajectory (`path_samples`; four times finer for a `bent`
    per-axis plan); a hold is checked at its goal. Nothing without a chart."""
    if chart.empty:
        return
    tr = trajectory
    if tr.axes is None:
        check_path(chart, hull_vertices, np.array([tr.goal], dtype=float), what)
        return
    length = float(np.hypot(tr.goal[0] - tr.start[0], tr.goal[1] - tr.start[1]))
    n = path_samples(length, tr.goal[2] - tr.start[2], hull_reach(hull_vertices))
    if bent:
        n = min(4 * n, 4000)
    P, _, _ = tr.sample_array(tr.t0 + np.linspace(0.0, tr.duration, n))
    check_path(chart, hull_vertices, P, what)


def tug_reach(hull_vertices: ArrayLike) -> float:
    """A tug's reach beyond the hull's outline (m): TUG_REACH_FRACTION of the hull's half-diagonal."""
    return TUG_REACH_FRACTION * hull_reach(hull_vertices)


def check_transits(chart: Chart, pose: Iterable[float], transits: Iterable[tuple[object, ArrayLike]], reach_m: float,
                   what: str = "the re-grasp") -> None:
    """Raise Unreachable if a tug's transit comes within a zone's margin: `transits` [(tug label, (k, 2) body-frame
    points of its path along the hull's outline)], the barge at `pose` (x, y, psi) holding while they move, each
    path swept by the tug's reach `reach_m` beyond the outline. The message names the tug and the zone."""
    if not chart.nogo:
        return
    x, y, psi = (float(a) for a in pose)
    c, s = math.cos(psi), math.sin(psi)
    for label, pts in transits:
        b = np.asarray(pts, dtype=float).reshape(-1, 2)
        if not len(b):
            continue
        w = np.column_stack([x + c * b[:, 0] - s * b[:, 1], y + s * b[:, 0] + c * b[:, 1]])
        path = shapely.LineString(w) if len(w) > 1 else shapely.Point(w[0])
        for z in chart.nogo:
            d = float(shapely.distance(path, z.geom))
            if d < reach_m + z.margin_m - 1e-9 or d <= 0.0:
                k = int(np.argmin(shapely.distance(shapely.points(w), z.geom)))
                raise Unreachable(f"{what}: tug {label}'s transit along the hull passes {d:.2f} m from no-go zone "
                                  f"{z.name!r} near ({w[k, 0]:.1f}, {w[k, 1]:.1f}) m (a tug reaches {reach_m:.2f} m "
                                  f"beyond the hull, which must stay {z.margin_m:g} m clear)")
