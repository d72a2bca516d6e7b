"""The route planner (issue 21 item 3): the route clears every zone by its margin (the swept hull, checked with
shapely, independently of the planner's inflation) and is no longer than 1.2x the shortest collision-free path
on a grid (an independent Dijkstra on a 16-connected grid)."""

import math

import numpy as np
import pytest
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Point, Polygon

from engine import Hull
from engine.route_plan import plan_route
from engine.trajectory import Trajectory, Unreachable, straight_axes
from engine.zones import Chart, Zone, hull_polygons, hull_reach

pytestmark = pytest.mark.unit

AREA = ((-10.0, -10.0), (110.0, -10.0), (110.0, 110.0), (-10.0, 110.0))
HULL = Hull.rectangle(8.0, 3.0).vertices     # a barge 8 m x 3 m: reach 4.27 m


def random_chart(seed, n=20, margin=1.0):
    rng = np.random.default_rng(seed)
    zones = []
    while len(zones) < n:
        c = rng.uniform(10, 90, 2)
        w, h = rng.uniform(2, 10, 2)
        a = rng.uniform(0, math.pi)
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        pts = (np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2) @ R.T + c
        if rng.random() < 0.3:   # some triangles and L-ish concave shapes too
            pts = np.vstack([pts[:2], (pts[2] + pts[3]) / 2 + 0.3 * (pts[0] - pts[3]), pts[3:]])
        zones.append(Zone(f"z{len(zones)}", tuple(map(tuple, pts)), margin))
    return Chart(AREA, tuple(zones))


def swept_clearance(chart, hull, route_pts, psi0, psif):
    """Independent: plan each leg with the straight law, place the hull at 800 instants per leg, union, and
    measure the distance to each zone; also the centre's distance inside the area."""
    out = {z.name: math.inf for z in chart.nogo}
    pose = (route_pts[0][0], route_pts[0][1], psi0)
    for k, (x, y) in enumerate(route_pts[1:]):
        goal = (x, y, psif if k == len(route_pts) - 2 else psi0)
        tr = Trajectory(0.0, pose, goal, straight_axes(pose, goal, (1, 1, 0.1), (0.1, 0.1, 0.0175)))
        P, _, _ = tr.sample_array(np.linspace(0, tr.duration, 800))
        swept = shapely.union_all(hull_polygons(hull, P))
        for z in chart.nogo:
            out[z.name] = min(out[z.name], swept.distance(z.geom))
        pose = goal
    return out


def grid_shortest(chart, reach, start, goal, h=0.5):
    """Dijkstra on a 16-connected grid of spacing h over the area: nodes where the centre keeps reach + margin
    from every zone and reach inside the area; edges whose midpoint is free too."""
    xs = np.arange(AREA[0][0], AREA[1][0] + h / 2, h)
    ys = np.arange(AREA[0][1], AREA[2][1] + h / 2, h)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = shapely.points(np.column_stack([X.ravel(), Y.ravel()]))

    # Fresh geometries from the coordinates, prepared: GEOS's indexed `dwithin` finds the points within d, and
    # only those get their distance measured (distance >= d is free, exactly as a distance to every point says).
    area = Polygon(AREA)
    edge = area.exterior
    zones = [(Polygon(z.geom.exterior.coords), reach + z.margin_m) for z in chart.nogo]
    shapely.prepare([area, edge, *(g for g, _ in zones)])

    def at_least(geom, g, d):
        near = shapely.dwithin(geom, g, d)
        k = np.flatnonzero(near)
        near[k] = shapely.distance(geom, g[k]) < d
        return ~near

    def free(g):
        ok = at_least(edge, g, reach) & shapely.contains(area, g)
        for zg, d in zones:
            ok &= at_least(zg, g, d)
        return ok

    F = free(pts).reshape(X.shape)
    nx, ny = X.shape
    idx = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, w = [], [], []
    steps = [(1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2), (2, -1), (1, -2)]
    for dx, dy in steps:
        a = idx[max(0, -dx):nx - max(0, dx), max(0, -dy):ny - max(0, dy)]
        b = idx[max(0, dx):nx - max(0, -dx) or None, max(0, dy):ny - max(0, -dy) or None]
        a, b = a.ravel(), b.ravel()
        m = F.ravel()[a] & F.ravel()[b]
        a, b = a[m], b[m]
        mid = shapely.points(np.column_stack([(X.ravel()[a] + X.ravel()[b]) / 2, (Y.ravel()[a] + Y.ravel()[b]) / 2]))
        m = free(mid)
        rows.append(a[m])
        cols.append(b[m])
        w.append(np.full(m.sum(), h * math.hypot(dx, dy)))
    G = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny,) * 2).tocsr()
    flat = np.column_stack([X.ravel(), Y.ravel()])

    def snap(p):
        d = np.hypot(*(flat - p).T)
        d[~F.ravel()] = np.inf
        k = int(np.argmin(d))
        return k, d[k]

    (s, ds), (g, dg) = snap(start), snap(goal)
    dist = dijkstra(G, directed=False, indices=s)[g]
    return dist + ds + dg


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_route_clears_every_zone_and_is_near_the_grid_shortest(seed):
    chart = random_chart(seed)
    reach = hull_reach(HULL)
    start, goal = (-4.0, -4.0), (104.0, 104.0)
    r = plan_route(chart, HULL, start, goal)
    assert r.points[0] == pytest.approx(start) and r.points[-1] == pytest.approx(goal)
    assert r.length_m == pytest.approx(sum(math.dist(a, b) for a, b in zip(r.points, r.points[1:])))
    clear = swept_clearance(chart, HULL, r.points, 0.0, math.radians(90))
    for z in chart.nogo:
        assert clear[z.name] >= z.margin_m, (z.name, clear[z.name])
    inner = Polygon(AREA).buffer(-reach)
    assert all(inner.covers(Point(p)) for p in r.points)
    grid = grid_shortest(chart, reach, start, goal)
    assert r.length_m <= 1.2 * grid, (r.length_m, grid)
    assert r.length_m >= math.dist(start, goal) - 1e-9
    # Waypoints: intermediate ones keep the start's heading, the last takes the goal's.
    wps = r.waypoints(0.1, 0.7)
    assert len(wps) == len(r.points) - 1 and wps[-1] == (*r.points[-1], 0.7)
    assert all(w[2] == 0.1 for w in wps[:-1])


def test_a_clear_line_is_one_leg_and_blocked_ends_are_refused_naming_the_zone():
    quay = Zone("quay", ((40, 40), (60, 40), (60, 60), (40, 60)), 2.0)
    chart = Chart(AREA, (quay,))
    r = plan_route(chart, HULL, (0, 0), (100, 10))
    assert len(r.points) == 2 and r.length_m == pytest.approx(math.hypot(100, 10))
    r = plan_route(chart, HULL, (0, 0), (100, 100))         # around the quay: two bends at most
    assert 3 <= len(r.points) <= 4 and r.length_m > math.hypot(100, 100)
    with pytest.raises(Unreachable, match=r"goal .* no-go zone 'quay'"):
        plan_route(chart, HULL, (0, 0), (50, 50))
    with pytest.raises(Unreachable, match=r"start .* outside the operating area"):
        plan_route(chart, HULL, (-9, 0), (50, 0))
    # Walled off: a zone across the whole area.
    wall = Zone("wall", ((-20, 45), (120, 45), (120, 55), (-20, 55)), 0.0)
    with pytest.raises(Unreachable, match="no way around"):
        plan_route(Chart(AREA, (wall,)), HULL, (0, 0), (0, 100))


def test_the_benchmark_runs_and_reports_20_zones(capsys):
    import json

    from benchmarks.route import main
    assert main(["--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert rows[0]["zones"] == 20 and rows[0]["legs"] >= 1 and rows[0]["plan"]["wall_ms_min"] > 0
    assert rows[0]["check"]["cpu_ms_median"] >= 0
