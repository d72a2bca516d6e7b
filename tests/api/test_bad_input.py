"""Bad input stays out (issue 18, item 8), against a real `tugswarm serve`: a tug contact given as x, y must lie
on the hull within 1 cm (else 422 naming the distance, state unchanged) for PUT /api/tugs/{id} and POST
/api/tugs; POST /api/replay/{name} on a file that is not a readable MCAP (garbage, empty, truncated, a sparse
20 GB file) answers 422 JSON with the reason and logs no traceback."""

import math
import os

import numpy as np
import pytest

pytestmark = pytest.mark.process


def _hull(c) -> np.ndarray:
    return np.array(c.get("/api/state").json()["hull"], dtype=float)


def _distance_to_boundary(hull: np.ndarray, p) -> float:
    """An independent check: the shortest distance to any edge, by sampling each edge finely."""
    best = math.inf
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        t = np.linspace(0.0, 1.0, 20001)[:, None]
        q = a + t * (b - a)
        best = min(best, float(np.min(np.hypot(q[:, 0] - p[0], q[:, 1] - p[1]))))
    return best


def test_off_hull_contacts_are_refused_with_the_distance(serve):
    srv = serve()
    srv.wait_ready()
    c = srv.client
    hull = _hull(c)
    before = c.get("/api/tugs").json()
    for x, y in ((100.0, 100.0), (0.0, 0.0)):
        r = c.put("/api/tugs/1", json={"x": x, "y": y})
        assert r.status_code == 422, r.text
        detail = r.json()["error"]
        d = float(detail.split(" m off the hull")[0].rsplit(" ", 1)[1])
        assert d == pytest.approx(_distance_to_boundary(hull, (x, y)), abs=2e-3), detail
        assert "x, y" in detail and "within 1 cm" in detail
        r = c.post("/api/tugs", json={"x": x, "y": y, "u_max": 5.0, "alpha_deg": 0.0})
        assert r.status_code == 422 and "off the hull" in r.json()["error"], r.text
    assert c.get("/api/tugs").json() == before              # nothing changed
    # On the hull (the middle of an edge, and 5 mm off it): accepted.
    a, b = hull[0], hull[1]
    mid = (a + b) / 2
    n = np.array([-(b - a)[1], (b - a)[0]]) / np.hypot(*(b - a))
    for p in (mid, mid + 0.005 * n):
        r = c.put("/api/tugs/1", json={"x": float(p[0]), "y": float(p[1]), "force": True})
        assert r.status_code == 200, r.text
        t = c.get("/api/tugs/1").json()
        assert (t["x"], t["y"]) == pytest.approx((float(p[0]), float(p[1])), abs=1e-9)


def test_replay_of_unreadable_files_is_422_json_without_a_traceback(serve):
    srv = serve(viewer=True)
    srv.wait_ready()
    c = srv.client
    rec = srv.recordings
    own = sorted(rec.glob("*.mcap"))[0]                      # the recording being written: a real MCAP's prefix
    with open(own, "rb") as f:
        head = f.read(300)
    (rec / "garbage.mcap").write_bytes(os.urandom(5000))
    (rec / "empty.mcap").write_bytes(b"")
    (rec / "truncated.mcap").write_bytes(head)
    with open(rec / "sparse.mcap", "wb") as f:
        f.truncate(20 << 30)                                 # 20 GB of nothing, no disk used
    try:
        for name in ("garbage", "empty", "truncated", "sparse"):
            r = c.post(f"/api/replay/{name}.mcap")
            assert r.status_code == 422, (name, r.status_code, r.text)
            assert r.headers["content-type"].startswith("application/json")
            assert "not a readable recording" in r.json()["error"], r.text
        assert "Traceback" not in srv.stderr(), srv.stderr()[-3000:]
        assert c.get("/api/state").status_code == 200
    finally:
        (rec / "sparse.mcap").unlink()
