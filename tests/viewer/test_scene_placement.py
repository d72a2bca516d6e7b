"""The placement layer of the operator scene (issue 14 item 4): the heat map on the hull, recomputed within
100 ms of a layout change, the suggestion's ghost tugs (from the viewer's Suggest / Apply commands), and the
re-grasp plan (stations, transit paths along the hull, progress)."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest
from serverutil import wait_until
from viserclient import ViserTestClient

from console.loop import placement as placement_loop
from console.loop.commands import ApplyPlacement, SetTug
from console.loop.control import ControlLoop
from console.loop.placement import heat_of
from console.viewer.placement import heat_colors
from console.viewer.scene import TUG_Z, LiveScene
from engine import Hull, Layout, load_scenario
from engine.placement import Perimeter, heat_map

pytestmark = pytest.mark.process


@pytest.fixture
def live():
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50).start()
    scene = LiveScene(loop, port=0)
    client = None
    try:
        before = {v.client_id for v in scene.views()}
        client = ViserTestClient(f"ws://127.0.0.1:{scene.port}/?ticket={scene.issue_ticket('api')}").wait_connected()
        cv = wait_until(lambda: next((v for v in scene.views() if v.client_id not in before), None), timeout=20.0)
        yield loop, scene, cv
    finally:
        if client is not None:
            client.close()
        scene.stop()
        loop.stop()


def _layout(snap):
    return Layout(np.array([[t.x, t.y] for t in snap.tugs]), np.radians([t.alpha_deg for t in snap.tugs]),
                  np.array([t.u_max for t in snap.tugs]))


def test_heat_map_on_the_hull_follows_layout_changes(live):
    loop, _scene, cv = live
    v = cv.view
    snap = loop.snapshot
    v.draw(snap)
    pl = v.placement
    assert pl.heat.visible and pl.best.visible
    ref = heat_map(Hull(np.array(snap.hull), recenter=False), _layout(snap), tolerate=1)
    assert pl.heat.points.shape == (ref.s.size, 2, 3)
    np.testing.assert_allclose(pl.heat.points[:, 0, :2], ref.points * 1.06, atol=1e-5)   # just outside the hull
    g = ref.soft_gain          # the exact gain is flat for the paper's layout: the soft gain is drawn
    np.testing.assert_array_equal(pl.heat.colors[:, 0], heat_colors(0.5 * (g + np.roll(g, -1)) / g.max()))
    assert "adds nothing" in pl.text
    # a layout change: the next draw recomputes it, well within 100 ms
    loop.call(SetTug(id=2, alpha=math.radians(265.0), source="test"))
    snap = wait_until(lambda: (lambda s: s if abs(s.tugs[1].alpha_deg - 265.0) < 1e-9 else None)(loop.snapshot))
    t0 = time.perf_counter()
    v.draw(snap)
    dt = time.perf_counter() - t0
    assert dt < 0.1, dt
    ref2 = heat_of(snap.hull, snap.tugs)
    assert pl.heat_data["base_n"] == pytest.approx(ref2["base_n"]) and pl.heat_data is not ref
    # one tug out of the allocation: the map shows where one more tug would restore the most
    tugs = list(snap.tugs)
    tugs[3] = replace(tugs[3], available=False)
    v.draw(replace(snap, tugs=tuple(tugs), seq=snap.seq + 1000))
    assert pl.heat_data["shown"] == "gain" and max(pl.heat_data["gain_n"]) > 10.0
    assert "adds up to" in pl.text


def test_suggestion_ghosts_then_applied(live):
    loop, _scene, cv = live
    v = cv.view
    fut = cv.suggest_placement()   # what the Suggest placement button does
    fut.result(5).result(20)
    snap = wait_until(lambda: loop.snapshot if loop.snapshot.proposal is not None else None)
    p = snap.proposal
    v.draw(snap)
    pl = v.placement
    for g in p["tugs"]:
        node = pl._ghosts[g["id"]]["node"]
        assert node.visible and np.allclose(node.position, (g["x"], g["y"], TUG_Z), atol=1e-6)
    assert pl.ghost_links.visible and pl.ghost_links.points.shape == (6, 2, 3)
    assert f"Suggested layout {p['id']}" in pl.text and f"{p['after']['objective_n']:.1f} N" in pl.text
    cv._submit(cv._cmd(ApplyPlacement, proposal=p["id"]), "placement", None, "Apply").result(5)
    snap = wait_until(lambda: loop.snapshot if loop.snapshot.proposal is None else None)
    v.draw(snap)
    assert not any(g["node"].visible for g in pl._ghosts.values()) and not pl.ghost_links.visible
    for g in p["tugs"]:
        assert np.allclose(v.tug_node(g["id"]).position, (g["x"], g["y"], TUG_Z), atol=1e-5)


def test_a_suggestion_that_fails_is_told_to_the_operator(live, monkeypatch):
    loop, scene, cv = live

    def fails(*a, **k):
        raise ValueError("no layout found in the budget")
    monkeypatch.setattr(placement_loop, "suggest_layout", fails)
    fut = cv.suggest_placement()
    with pytest.raises(Exception, match="no suggestion: no layout found"):
        fut.result(5).result(20)

    def told():
        scene.update_once()
        return next((n for n in cv.notices if n[0] == "Suggest placement: refused (422)"), None)
    _title, body = wait_until(told, timeout=10.0, what="the failure notice")
    assert body == "no suggestion: no layout found in the budget"
    assert loop.snapshot.proposal is None


def test_regrasp_plan_drawn_while_it_runs(live):
    loop, _scene, cv = live
    v = cv.view
    snap = loop.snapshot
    per = Perimeter(Hull(np.array(snap.hull), recenter=False))
    t3 = snap.tugs[2]
    s0 = float(per.project([[t3.x, t3.y]])[0])
    d = -0.3
    st = per.point(np.array([s0 + d]))[0]
    at = per.point(np.array([s0 + 0.4 * d]))[0]
    rg = {"id": 1, "state": "moving", "why": "no force closure", "capability_before_n": 0.0,
          "capability_after_n": 43.2,
          "tugs": [{"id": 3, "moving": True, "arrived": False, "x": float(st[0]), "y": float(st[1]), "alpha_deg": 270.0,
                    "s0_m": s0, "d_m": d, "at_x": float(at[0]), "at_y": float(at[1]), "progress": 0.4,
                    "from_x": t3.x, "from_y": t3.y},
                   {"id": 1, "moving": False, "arrived": True, "x": snap.tugs[0].x, "y": snap.tugs[0].y,
                    "alpha_deg": 180.0, "s0_m": 0.0, "d_m": 0.0, "at_x": 0.0, "at_y": 0.0, "progress": 1.0,
                    "from_x": 0.0, "from_y": 0.0}]}
    v.draw(replace(snap, regrasp=rg, seq=snap.seq + 1))
    pl = v.placement
    m = pl._rg_marks[3]
    assert set(pl._rg_marks) == {3} and m["station"].visible and m["at"].visible
    assert np.allclose(m["station"].position[:2], st, atol=1e-6) and np.allclose(m["at"].position[:2], at, atol=1e-6)
    assert m["label"].text == "T3 40 %"
    P = pl.rg_paths.points
    assert pl.rg_paths.visible and np.allclose(P[0, 0, :2], [t3.x, t3.y], atol=1e-6)
    assert np.allclose(P[-1, 1, :2], st, atol=1e-6)
    # every point of the transit lies on the hull boundary
    pts = P[:, 0, :2].astype(float)
    assert np.allclose(per.point(per.project(pts)), pts, atol=1e-5)
    assert "Re-grasp 1 moving" in pl.text and "T3 40 %" in pl.text
    v.draw(replace(snap, regrasp=rg | {"state": "done"}, seq=snap.seq + 2))
    assert not m["station"].visible and not pl.rg_paths.visible
