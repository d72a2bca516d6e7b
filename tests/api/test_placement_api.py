"""Placement over REST (issue 14 item 4): the heat map, a suggested layout shown as ghosts and applied by the
station in command, against a real uvicorn server and control loop; objectives checked by LP."""

import itertools
import math
import time

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull
from serverutil import running_console, wait_until
from stationutil import station_headers

from engine import Hull, Layout
from engine.placement import heat_map

pytestmark = pytest.mark.process

L = 0.6  # half the paper hull's largest dimension: the moment scale of the capability


def lp_inradius(B, u):
    """Largest ball about 0 inside diag(1, 1, 1/L) B [0, u]^N: the zonotope's facets from qhull of its corners,
    each facet's support by LP (independent of engine.placement)."""
    S = B * np.array([[1.0], [1.0], [1.0 / L]])
    corners = np.array(list(itertools.product([0.0, 1.0], repeat=B.shape[1]))) * u
    normals = np.unique(np.round(ConvexHull(corners @ S.T).equations[:, :3], 12), axis=0)
    out = math.inf
    for n in normals:
        r = linprog(-(n @ S), bounds=[(0, u)] * B.shape[1], method="highs")
        out = min(out, -r.fun)
    return max(0.0, out)


def worst_loss(B, u):
    return min(lp_inradius(np.delete(B, i, axis=1), u) for i in range(B.shape[1]))


_stations: dict = {}


@pytest.fixture
def console(tmp_path):
    with running_console(tmp_path, rate_hz=50.0) as c:
        _stations.clear()
        _stations["base"] = c[2]
        yield c
    _stations.clear()


def st(name):
    """The headers of station `name` of this test's console: its own credential (signed in once)."""
    if name not in _stations:
        _stations[name] = station_headers(_stations["base"], name)
    return _stations[name]


def suggest(c, headers=None, **params) -> dict:
    """POST /api/placement/suggest, the suggestion it shows. The answer waits up to the API's 10 s for the design
    job; a loaded machine may take longer (504 "still being designed", the job goes on): then the proposal of GET
    /api/placement, once it is there. The time itself is a benchmark's figure (benchmarks/placement.py)."""
    r = c.post("/api/placement/suggest", params=params, headers=headers, timeout=120)
    assert r.status_code in (200, 504), r.text
    if r.status_code == 200:
        return r.json()
    assert "still being designed" in r.json()["error"], r.text
    return wait_until(lambda: c.get("/api/placement").json()["proposal"], timeout=120, what="the suggestion")


def test_heat_map_endpoint(console):
    _svc, c, _ = console
    d = c.get("/api/placement").json()
    assert d["proposal"] is None
    h = d["heat"]
    s = c.get("/api/state").json()
    lay = Layout(np.array([[t["x"], t["y"]] for t in s["tugs"]]), np.radians([t["alpha_deg"] for t in s["tugs"]]),
                 50.0)
    ref = heat_map(Hull(np.array(s["hull"]), recenter=False), lay, tolerate=1)
    assert h["tolerate"] == 1 and len(h["gain_n"]) == ref.s.size
    np.testing.assert_allclose(h["soft_gain_n"], ref.soft_gain, atol=1e-9)
    # the paper's layout: one more tug adds nothing exactly (point symmetry), so the soft gain is what is shown
    assert max(h["gain_n"]) < 1e-6 and h["shown"] == "soft_gain"


def test_suggest_apply_with_authority(console):
    _svc, c, _ = console
    assert c.post("/api/command/take", headers=st("a")).status_code == 200
    r = c.post("/api/placement/suggest", headers=st("b"))
    assert r.status_code == 409 and "station a is in command" in r.json()["error"]
    p = suggest(c, st("a"))
    shown = c.get("/api/state").json()["proposal"]
    assert shown["id"] == p["id"] and shown["tolerate"] == 1 and len(shown["tugs"]) == 6
    before = c.get("/api/state").json()["tugs"]
    B0 = Layout(np.array([[t["x"], t["y"]] for t in before]), np.radians([t["alpha_deg"] for t in before]), 50.0).B
    ghosts = Layout(np.array([[g["x"], g["y"]] for g in p["tugs"]]), np.radians([g["alpha_deg"] for g in p["tugs"]]),
                    50.0).B
    assert p["before"]["capability_n"] == pytest.approx(lp_inradius(B0, 50.0), abs=1e-6)
    assert p["before"]["objective_n"] == 0.0 and worst_loss(B0, 50.0) < 1e-9
    assert p["after"]["objective_n"] == pytest.approx(worst_loss(ghosts, 50.0), rel=1e-6)
    assert p["after"]["objective_n"] > 10.0           # the ghosts tolerate any single loss
    # only the station in command applies it, and only the suggestion on show
    r = c.post("/api/placement/apply", json={"proposal": p["id"]}, headers=st("b"))
    assert r.status_code == 409 and "in command" in r.json()["error"]
    r = c.post("/api/placement/apply", json={"proposal": p["id"] + 1}, headers=st("a"))
    assert r.status_code == 409 and f"no suggestion {p['id'] + 1}" in r.json()["error"]
    r = c.post("/api/placement/apply", json={"proposal": p["id"]}, headers=st("a"))
    assert r.status_code == 200, r.text
    s = wait_until(lambda: (lambda s: s if s["proposal"] is None else None)(c.get("/api/state").json()))
    for g, t in zip(p["tugs"], s["tugs"]):
        assert (t["id"], t["x"], t["y"]) == (g["id"], pytest.approx(g["x"]), pytest.approx(g["y"]))
    assert any("suggested layout" in e["message"] and "applied" in e["message"] for e in s["events"])
    # the heat map follows the new layout at once (well within 100 ms of computing)
    t0 = time.perf_counter()
    h = c.get("/api/placement").json()["heat"]
    assert time.perf_counter() - t0 < 0.5
    ref = heat_map(Hull(np.array(s["hull"]), recenter=False), Layout(
        np.array([[t["x"], t["y"]] for t in s["tugs"]]), np.radians([t["alpha_deg"] for t in s["tugs"]]), 50.0),
        tolerate=1)
    assert h["base_n"] == pytest.approx(ref.base) and h["base_n"] == pytest.approx(p["after"]["objective_n"], rel=1e-6)


def test_stale_suggestion_withdrawn(console):
    _svc, c, _ = console
    p = suggest(c, tolerate=0)
    assert p["tolerate"] == 0
    r = c.put("/api/tugs/2", json={"alpha_deg": 265.0})
    assert r.status_code == 200, r.text
    wait_until(lambda: c.get("/api/state").json()["proposal"] is None)
    r = c.post("/api/placement/apply", json={"proposal": p["id"]})
    assert r.status_code == 409
    r = c.post("/api/placement/suggest", params={"tolerate": 3})
    assert r.status_code == 422 and "tolerate" in r.json()["error"]


def test_suggest_for_the_estimated_environment(tmp_path):
    """objective=demand (issue 20 item 5): the layout is designed for the load estimate b_hat at every heading;
    its demand factor, recomputed here by LP, never gets worse; refused while the estimate is off."""
    from console.loop import WallClock

    # 4x real time (not lockstep: the design job is a thread of this same process and needs the CPU).
    with running_console(tmp_path, scenario="tank-current", rate_hz=50.0, record=False,
                         clock=WallClock(speed=4.0)) as (_svc, c, _):
        wait_until(lambda: math.hypot(*c.get("/api/state").json()["environment"]["force_n"]) > 0.15, timeout=60,
                   what="the load estimate grown")
        r = c.post("/api/placement/suggest", params={"objective": "demand", "tolerate": 0}, timeout=120)
        # The answer waits 10 s for the design job (a slow machine may take longer: 504, and the job goes on).
        assert r.status_code in (200, 504), r.text
        p = wait_until(lambda: c.get("/api/placement").json()["proposal"], timeout=120, what="the suggestion")
        assert p["objective"] == "demand"
        b, a = p["before"]["demand_factor"], p["after"]["demand_factor"]
        assert a >= b - 1e-9 and a > 0, (b, a)
        ev = [e["message"] for e in c.get("/api/state").json()["events"] if e["kind"] == "placement"]
        assert any("designed for the estimated environment" in m for m in ev), ev
        # The factor of the suggested layout, by LP: the largest lam with lam * w attainable for every w.
        from console.loop.placement import environment_demand
        assert len(p["design_load"]) == 3 and math.hypot(*p["design_load"][:2]) > 0.15
        W = environment_demand(p["design_load"])          # what it was designed for (b_hat then)
        tugs = {t["id"]: t for t in c.get("/api/state").json()["tugs"]}
        pts = [[g["x"], g["y"]] for g in p["tugs"]]
        al = np.radians([g["alpha_deg"] for g in p["tugs"]])
        u = np.array([tugs[g["id"]]["u_max"] for g in p["tugs"]])
        B = Layout(np.array(pts), al, u).B
        lam = math.inf
        for w in W:
            res = linprog(np.r_[np.zeros(len(u)), -1.0], A_eq=np.hstack([B, -w[:, None]]), b_eq=np.zeros(3),
                          bounds=[(0, x) for x in u] + [(0, None)], method="highs")
            lam = min(lam, -res.fun)
        assert a == pytest.approx(lam, rel=1e-4), (a, lam)
        assert c.post("/api/placement/suggest", params={"objective": "nonsense"}).status_code == 422
    with running_console(tmp_path / "off", rate_hz=50.0, record=False) as (_svc, c, _):
        r = c.post("/api/placement/suggest", params={"objective": "demand"})
        assert r.status_code == 409 and "load estimate is off" in r.json()["error"], r.text
