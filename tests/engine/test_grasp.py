"""engine.grasp against independent computations: LPs (scipy linprog), brute-force loops and hand-derived values."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from scipy.optimize import linprog

from engine.grasp import (
    AttainableSet,
    CapabilityCurve,
    ConsequenceAnalysis,
    capability_curve,
    closure_margin,
    consequence_analysis,
    force_closure,
    wrench_bound,
)

pytestmark = pytest.mark.unit

PAPER = np.array([[-1, 0, 0, 1, 0, 0], [0, -1, -1, 0, 1, 1], [0, -0.1909, 0, 0, 0.1909, 0]], float)
# Two tugs per push direction of the paper layout, the second one's contact shifted so its moment differs.
REDUNDANT = np.hstack([PAPER, PAPER + np.array([[0.0], [0.0], [0.03]])])
LP_OPTS = dict(primal_feasibility_tolerance=1e-10, dual_feasibility_tolerance=1e-10)


def columns(points, alpha) -> np.ndarray:
    p = np.asarray(points, float).reshape(-1, 2)
    a = np.asarray(alpha, float)
    c, s = np.cos(a), np.sin(a)
    return np.vstack([c, s, -p[:, 1] * c + p[:, 0] * s])


def random_layout(rng, n: int, kind: str = "free") -> np.ndarray:
    pts = rng.uniform([-2.0, -0.6], [2.0, 0.6], size=(n, 2))
    if kind == "free":
        a = rng.uniform(0, 2 * np.pi, n)
    elif kind == "halfplane":  # every push within 90 deg of one direction: no closure
        a = rng.uniform(-0.49 * np.pi, 0.49 * np.pi, n) + rng.uniform(0, 2 * np.pi)
    elif kind == "centroid":  # every push through the origin: zero moments, rank 2
        a = rng.uniform(0, 2 * np.pi, n)
        pts = np.c_[np.cos(a), np.sin(a)] * rng.uniform(0.5, 2.0, (n, 1))
    elif kind == "parallel":  # two opposite push directions only: rank <= 2
        a = rng.choice([0.3, 0.3 + np.pi], n)
    else:
        raise ValueError(kind)
    return columns(pts, a)


def lp_closure(B) -> bool:
    if np.linalg.matrix_rank(B) < 3:
        return False
    r = linprog(np.zeros(B.shape[1]), A_eq=B, b_eq=np.zeros(3), bounds=(1, None), method="highs")
    assert r.status in (0, 2), r.message
    return r.status == 0


def lp_max_along(B, u_max, d) -> float:
    n = B.shape[1]
    u = np.broadcast_to(np.asarray(u_max, float), (n,))
    r = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([B, -np.asarray(d, float)[:, None]]), b_eq=np.zeros(3),
                bounds=[(0, ui) for ui in u] + [(0, None)], method="highs", options=LP_OPTS)
    assert r.status == 0, r.message
    return float(r.x[-1])


def lp_support(B, u_max, d) -> float:
    n = B.shape[1]
    u = np.broadcast_to(np.asarray(u_max, float), (n,))
    r = linprog(-(np.asarray(d, float) @ B), bounds=[(0, ui) for ui in u], method="highs", options=LP_OPTS)
    assert r.status == 0, r.message
    return float(-r.fun)


def unit_rows(rng, k: int) -> np.ndarray:
    v = rng.normal(size=(k, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


# ---------------------------------------------------------------------------------------------------- closure


def test_force_closure_matches_lp_on_random_layouts():
    rng = np.random.default_rng(1)
    kinds = ["free"] * 6 + ["halfplane", "centroid", "parallel"]
    seen = {True: 0, False: 0}
    for t in range(270):
        B = random_layout(rng, int(rng.integers(3, 11)), kinds[t % len(kinds)])
        expect = lp_closure(B)
        assert force_closure(B) == expect, (t, B)
        assert (closure_margin(B) > 0.0) == expect
        seen[expect] += 1
    assert seen[True] > 40 and seen[False] > 40  # both outcomes exercised


def test_supports_in_blocks_are_the_whole_computation(monkeypatch):
    """The margin's (K, N) supports are computed in blocks of rows (engine.grasp._SUPPORT_BLOCK): any block size
    gives the same number, bit for bit, and larger fleets (many blocks) agree with the LP on closure."""
    import engine.grasp as g

    rng = np.random.default_rng(7)
    layouts = [random_layout(rng, int(rng.integers(3, 60)), k) for k in ("free", "halfplane", "parallel") * 4]
    whole = [closure_margin(B) for B in layouts]
    for block in (1, 7, 100):
        monkeypatch.setattr(g, "_SUPPORT_BLOCK", block)
        assert [closure_margin(B) for B in layouts] == whole, block
    for B, m in zip(layouts, whole):
        assert (m > 0.0) == lp_closure(B)


def test_closure_named_layouts():
    assert force_closure(PAPER) and lp_closure(PAPER)
    # Rectangle 2a x 2b, one tug at the middle of each side pushing inward: every push passes through the
    # centroid, so no moment at all.
    a, b = 3.0, 1.0
    rect = columns([(a, 0), (-a, 0), (0, b), (0, -b)], [np.pi, 0.0, -np.pi / 2, np.pi / 2])
    assert not force_closure(rect) and not lp_closure(rect)
    assert closure_margin(rect) == 0.0
    # docs/paper-notes.md: the paper layout has no redundancy.
    for i in range(6):
        Bi = np.delete(PAPER, i, axis=1)
        assert not force_closure(Bi) and not lp_closure(Bi)
    # Fewer than two independent columns, or none.
    assert not force_closure(PAPER[:, [0, 3]])
    assert not force_closure(np.zeros((3, 0)))


def test_wrench_bound_paper_and_eq6_loop():
    assert round(wrench_bound(PAPER, 50.0), 2) == 9.38
    rng = np.random.default_rng(2)
    for _ in range(25):
        B = random_layout(rng, int(rng.integers(4, 8)))
        if not force_closure(B):
            continue
        u = rng.uniform(1, 60, B.shape[1])
        best = math.inf
        for j, k in itertools.product(range(B.shape[1]), repeat=2):  # eq (6) literally: ordered pairs
            c = np.cross(B[:, j], B[:, k])
            if np.linalg.norm(c) < 1e-9:
                continue
            n = c / np.linalg.norm(c)
            best = min(best, sum(u[i] * max(0.0, n @ B[:, i]) for i in range(B.shape[1])))
        assert wrench_bound(B, u) == pytest.approx(best, rel=1e-12)
        # Conservative: the ball of that radius (mixed units) is attainable in every direction.
        d = unit_rows(rng, 5)
        for di in d:
            assert lp_max_along(B, u, di) >= wrench_bound(B, u) * (1 - 1e-8)


# ---------------------------------------------------------------------------------------------- attainable set


def closure_layouts(rng, count: int):
    out = []
    while len(out) < count:
        B = random_layout(rng, int(rng.integers(4, 11)))
        if force_closure(B):
            out.append(B)
    return out


def test_max_along_matches_lp():
    rng = np.random.default_rng(3)
    for B in closure_layouts(rng, 12):
        n = B.shape[1]
        u = rng.uniform(1, 60, n)
        mask = rng.random(n) > 0.25
        for uu, mk in ((50.0, None), (u, None), (u, mask)):
            z = AttainableSet(B, uu, mk)
            ueff = np.broadcast_to(uu, (n,)) * (np.ones(n, bool) if mk is None else mk)
            d = unit_rows(rng, 4) * rng.uniform(0.2, 5.0, (4, 1))  # max_along need not take unit d
            got = z.max_along(d)
            assert got.shape == (4,)
            for di, g in zip(d, got):
                assert g == pytest.approx(lp_max_along(B, ueff, di), rel=1e-7, abs=1e-9)
            assert z.max_along(d[0]) == pytest.approx(got[0], rel=1e-15)
            assert isinstance(z.max_along(d[0]), float)


def test_support_closed_form_and_lp():
    rng = np.random.default_rng(4)
    for B in closure_layouts(rng, 8):
        n = B.shape[1]
        u = rng.uniform(0, 40, n)
        z = AttainableSet(B, u)
        d = rng.normal(size=(5, 3))
        h = z.support(d)
        for di, hi in zip(d, h):
            direct = sum(u[i] * max(0.0, float(di @ B[:, i])) for i in range(n))
            assert hi == pytest.approx(direct, rel=1e-12, abs=1e-12)
            assert hi == pytest.approx(lp_support(B, u, di), rel=1e-8, abs=1e-9)
        assert isinstance(z.support(d[0]), float)


def test_h_representation_is_tight_on_vertices():
    # Z is the convex hull of B u over u in {0, u_max}^N: every vertex satisfies every inequality and every
    # offset is reached by some vertex, and the normals are unit vectors.
    rng = np.random.default_rng(5)
    for B in closure_layouts(rng, 5)[:5]:
        B = B[:, :7]
        u = rng.uniform(1, 30, B.shape[1])
        z = AttainableSet(B, u)
        V = np.array(list(itertools.product([0.0, 1.0], repeat=B.shape[1]))) * u
        W = V @ B.T
        lhs = W @ z.normals.T
        assert np.all(lhs <= z.offsets + 1e-9)
        assert np.allclose(lhs.max(axis=0), z.offsets, atol=1e-9)
        assert np.allclose(np.linalg.norm(z.normals, axis=1), 1.0)
        with pytest.raises(ValueError, match="read-only"):
            z.offsets[0] = 1.0


def test_scale_limit_and_contains():
    rng = np.random.default_rng(6)
    B = closure_layouts(rng, 1)[0]
    n = B.shape[1]
    u = rng.uniform(5, 50, n)
    z = AttainableSet(B, u)
    inside = (rng.random((50, n)) * u) @ B.T  # attainable by construction
    assert np.all(z.scale_limit(inside) >= 1.0 - 1e-12)
    assert np.all(z.contains(inside))
    for nrm in rng.normal(size=(5, 3)):
        vertex = B @ (u * (nrm @ B > 0))  # maximizes nrm . w over Z: on the boundary
        assert z.contains(vertex)
        assert not z.contains(vertex, margin=0.01)
        assert not z.contains(1.001 * vertex)
    W = rng.normal(size=(6, 3)) * 20
    s = z.scale_limit(W)
    assert np.allclose(s, [lp_max_along(B, u, w) for w in W], rtol=1e-7)
    assert np.array_equal(z.contains(W), s >= 1.0 - 1e-12)
    assert np.array_equal(z.contains(W, margin=0.2), s >= (1.0 - 1e-12) / 0.8)
    assert z.scale_limit(np.zeros((1, 3)))[0] == math.inf
    assert z.contains(np.zeros(3), margin=0.5)
    assert z.scale_limit(W[0]).shape == ()


def test_flat_sets():
    rng = np.random.default_rng(7)
    # Rank 2: every push through the centroid spans only the force plane.
    B = random_layout(rng, 6, "centroid")
    z = AttainableSet(B, 10.0)
    assert z.rank == 2 and not z.closure
    assert z.max_along([0.0, 0.0, 1.0]) == 0.0
    assert z.max_along([1.0, 0.0, 0.3]) == 0.0  # out of the span
    for h in np.linspace(0, 2 * np.pi, 7):
        d = np.array([np.cos(h), np.sin(h), 0.0])
        assert z.max_along(d) == pytest.approx(lp_max_along(B, 10.0, d), rel=1e-7, abs=1e-9)
    V = (np.array(list(itertools.product([0.0, 1.0], repeat=6))) * 10.0) @ B.T
    assert np.all(z.offsets + 1e-9 >= V @ z.normals.T)
    # Rank 1: one push direction; a segment from the origin.
    B1 = columns([(1, 0), (2, 0), (3, 0)], [0.0, 0.0, 0.0])
    z1 = AttainableSet(B1, [1.0, 2.0, 3.0])
    assert z1.rank == 1 and z1.max_along([1.0, 0.0, 0.0]) == pytest.approx(6.0)
    assert z1.max_along([-1.0, 0.0, 0.0]) == 0.0 and z1.max_along([0.0, 1.0, 0.0]) == 0.0
    # Rank 0: everything masked out.
    z0 = AttainableSet(PAPER, 50.0, np.zeros(6, bool))
    assert z0.rank == 0 and z0.max_along([1.0, 0.0, 0.0]) == 0.0 and not z0.closure
    assert z0.scale_limit(np.zeros(3)) == math.inf


# ---------------------------------------------------------------------------------------------- capability


def test_capability_curve_paper():
    c = capability_curve(PAPER, 50.0)
    assert isinstance(c, CapabilityCurve) and c.closure
    assert np.array_equal(c.headings_deg, np.arange(0, 360, 10))
    assert c.force[0] == pytest.approx(50.0, rel=1e-12)  # tug 4 alone pushes +x
    assert c.force[9] == pytest.approx(50.0, rel=1e-12)
    for h, f in zip(c.headings_deg, c.force):
        r = np.deg2rad(h)
        assert f == pytest.approx(lp_max_along(PAPER, 50.0, [np.cos(r), np.sin(r), 0.0]), rel=1e-7)
    # The columns come in opposite pairs, so Z = -Z: the curve repeats every 180 deg and the moments agree.
    assert np.allclose(c.force, np.roll(c.force, 18), rtol=1e-12)
    assert c.moment_pos == pytest.approx(c.moment_neg, rel=1e-12)
    assert c.moment_pos == pytest.approx(lp_max_along(PAPER, 50.0, [0, 0, 1.0]), rel=1e-7)
    assert c.moment_neg == pytest.approx(lp_max_along(PAPER, 50.0, [0, 0, -1.0]), rel=1e-7)
    assert c.moment_pos == pytest.approx(50.0 * 0.1909, rel=1e-12)  # by hand: tug 4 with tug 2 cancelling its Fy
    assert c.min_force() == pytest.approx(50.0)
    d = json.loads(json.dumps(c.as_dict()))
    assert d["force"] == pytest.approx(list(c.force)) and d["closure"] is True and len(d["headings_deg"]) == 36


def test_capability_curve_per_tug_limits_and_mask_vs_lp():
    rng = np.random.default_rng(8)
    B = closure_layouts(rng, 1)[0]
    n = B.shape[1]
    u = rng.uniform(5, 50, n)
    mask = np.ones(n, bool)
    mask[int(rng.integers(n))] = False
    c = capability_curve(B, u, mask, step_deg=45.0)
    assert c.headings_deg.size == 8
    ue = u * mask
    for h, f in zip(c.headings_deg, c.force):
        r = np.deg2rad(h)
        assert f == pytest.approx(lp_max_along(B, ue, [np.cos(r), np.sin(r), 0.0]), rel=1e-7, abs=1e-9)
    assert c.moment_pos == pytest.approx(lp_max_along(B, ue, [0, 0, 1.0]), rel=1e-7, abs=1e-9)
    assert c.moment_neg == pytest.approx(lp_max_along(B, ue, [0, 0, -1.0]), rel=1e-7, abs=1e-9)
    assert c.closure == lp_closure(B[:, mask])


# ---------------------------------------------------------------------------------------------- consequences


def assert_same_curve(a: CapabilityCurve, b: CapabilityCurve) -> None:
    assert np.array_equal(a.headings_deg, b.headings_deg)
    assert np.allclose(a.force, b.force, rtol=1e-9, atol=1e-9)
    assert a.moment_pos == pytest.approx(b.moment_pos, rel=1e-9, abs=1e-9)
    assert a.moment_neg == pytest.approx(b.moment_neg, rel=1e-9, abs=1e-9)
    assert a.closure == b.closure


def check_losses(B, u, mask=None) -> ConsequenceAnalysis:
    n = B.shape[1]
    avail = np.ones(n, bool) if mask is None else mask
    ca = consequence_analysis(B, u, mask)
    assert_same_curve(ca.intact, capability_curve(B, u, mask))
    assert sorted(ca.losses) == list(np.flatnonzero(avail))
    for i, c in ca.losses.items():
        mk = avail.copy()
        mk[i] = False
        assert_same_curve(c, capability_curve(B, u, mk))
        assert c.closure == lp_closure(B[:, mk])
    return ca


def test_consequence_analysis_paper():
    ca = check_losses(PAPER, 50.0)
    assert not ca.redundant and not any(c.closure for c in ca.losses.values())
    # Each loss removes a zero-moment force heading or one moment sign. Tugs 0 and 3 are the only sources of -Fx
    # and +Fx, tugs 2 and 5 of -Fy and +Fy at zero moment; tugs 1 and 4 are the only sources of -Mz and +Mz.
    for i, c in ca.losses.items():
        mk = np.arange(6) != i
        assert min(c.min_force(), c.moment_pos, c.moment_neg) == 0.0
        if i in (1, 4):
            assert c.min_force() == pytest.approx(50.0)
            assert (c.moment_neg if i == 1 else c.moment_pos) == 0.0
            assert lp_max_along(PAPER[:, mk], 50.0, [0, 0, -1.0 if i == 1 else 1.0]) == pytest.approx(0.0, abs=1e-9)
        else:
            assert c.min_force() == 0.0
    zero = [i for i, c in ca.losses.items() if c.min_force() == 0.0]
    assert ca.worst == min(zero, key=lambda i: (float(np.sum(ca.losses[i].force)), i))
    d = json.loads(json.dumps(ca.as_dict()))
    assert d["redundant"] is False and d["worst"] == ca.worst and set(d["losses"]) == {str(i) for i in range(6)}


def test_consequence_analysis_redundant_layout():
    ca = check_losses(REDUNDANT, 50.0)
    assert ca.redundant and ca.intact.closure
    assert all(c.closure and c.min_force() > 0 for c in ca.losses.values())
    mf = {i: c.min_force() for i, c in ca.losses.items()}
    assert mf[ca.worst] == pytest.approx(min(mf.values()))


def test_consequence_analysis_masks_limits_and_flat_remainder():
    rng = np.random.default_rng(9)
    for B in closure_layouts(rng, 3):
        n = B.shape[1]
        u = rng.uniform(5, 50, n)
        mask = rng.random(n) > 0.2
        check_losses(B, u, mask)
    # Three pushes through the centroid plus one that makes a moment: losing that one leaves a flat set.
    a = np.deg2rad([0.0, 120.0, 240.0])
    B = np.hstack([columns(np.c_[np.cos(a), np.sin(a)], a), columns([(0, 1)], [0.0])])
    ca = check_losses(B, 20.0)
    assert ca.losses[3].moment_pos == 0.0 and ca.losses[3].moment_neg == 0.0 and ca.losses[3].min_force() > 0
    assert ca.losses[3].force[0] == pytest.approx(lp_max_along(B[:, :3], 20.0, [1.0, 0, 0]), rel=1e-7)
    none = consequence_analysis(PAPER, 50.0, np.zeros(6, bool))
    assert none.worst is None and not none.redundant and none.losses == {}


# ---------------------------------------------------------------------------------------------- margin


def test_closure_margin_values_and_meaning():
    # Scaled by L = 0.1909 the paper's columns are +-e_x, +-(e_y + e_z), +-e_y; the nearest facet, spanned by
    # -e_x and -(e_y + e_z), has normal (0, -1, 1)/sqrt 2 and only e_y's column reaches it: 1/sqrt 2.
    assert closure_margin(PAPER) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    assert closure_margin(PAPER, length=0.1909) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    rng = np.random.default_rng(10)
    for B in [*closure_layouts(rng, 4), PAPER]:
        m, L, u = closure_margin(B), float(np.max(np.abs(B[2]))), 7.0
        w = unit_rows(rng, 10) * m * u * np.array([1.0, 1.0, L])  # ||(Fx, Fy, Mz/L)|| = m u
        for wi in w:
            assert lp_max_along(B, u, wi) >= 1.0 - 1e-7
        # ... and it is tight: some wrench just outside that ball is not attainable (sampled upper bound).
        n = unit_rows(rng, 20000)
        Bs = B / np.array([[1.0], [1.0], [L]])
        assert m <= np.maximum(n @ Bs, 0.0).sum(axis=1).min() + 1e-12
        assert m >= np.maximum(n @ Bs, 0.0).sum(axis=1).min() - 0.1
    for t in range(20):
        assert closure_margin(random_layout(rng, 6, ["halfplane", "centroid", "parallel"][t % 3])) == 0.0


def test_closure_margin_shrinks_continuously_to_zero():
    # The paper layout with tug 0 (at x = r, pushing -x) turned by phi: it stops giving -x at phi = 90 deg.
    r = 0.5
    pts = [(r, 0.0), (0.1909, 0.3), (0.0, 0.3), (-r, 0.0), (0.1909, -0.3), (0.0, -0.3)]
    base = np.array([np.pi, -np.pi / 2, -np.pi / 2, 0.0, np.pi / 2, np.pi / 2])
    assert np.allclose(columns(pts, base), PAPER, atol=1e-12)
    phis = np.deg2rad(np.arange(0.0, 90.01, 0.5))
    L = 0.1909
    m = []
    for phi in phis:
        a = base.copy()
        a[0] += phi
        m.append(closure_margin(columns(pts, a), length=L))
    m = np.array(m)
    assert m[0] == pytest.approx(1 / math.sqrt(2)) and m[-1] == 0.0 and np.all(m[:-1] > 0)
    # Lipschitz: each scaled column moves by at most (1 + r / L) dphi, and so does the inradius.
    assert np.all(np.abs(np.diff(m)) <= (1 + r / L) * np.diff(phis) + 1e-12)
    assert np.all(np.diff(m) <= 1e-12)  # and here it only shrinks
