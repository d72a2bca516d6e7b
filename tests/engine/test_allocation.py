"""Tests of engine.allocation: optimality against bvls, minimum effort, warm start, commutation, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracles import has_force_closure
from scipy.optimize import lsq_linear, minimize

from benchmarks.allocation import bench_allocators, rectangle_layout, wrench_sequence
from engine.allocation import (
    ALLOCATORS,
    AllocationError,
    BvlsAllocator,
    CommutationAllocator,
    DaqpAllocator,
    OsqpAllocator,
    allocate,
    default_allocator_name,
    make_allocator,
)

pytestmark = pytest.mark.unit

PAPER_B = np.array(
    [
        [-1.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        [0.0, -1.0, -1.0, 0.0, 1.0, 1.0],
        [0.0, -0.1909, 0.0, 0.0, 0.1909, 0.0],
    ]
)
OPTIMIZERS = [DaqpAllocator, OsqpAllocator]


# ---------------------------------------------------------------- references


def random_layout(rng: np.random.Generator, n: int) -> np.ndarray:
    """Tugs anywhere on a 10 m x 3 m hull pushing in any direction (closure not required)."""
    x, y = rng.uniform(-5, 5, n), rng.uniform(-1.5, 1.5, n)
    a = rng.uniform(-np.pi, np.pi, n)
    return np.vstack([np.cos(a), np.sin(a), -y * np.cos(a) + x * np.sin(a)])


def bvls_ref(B: np.ndarray, w: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Plain scipy bvls on the tugs with h > 0 (lsq_linear wants lb < ub)."""
    u = np.zeros(B.shape[1])
    live = h > 0
    if live.any():
        u[live] = lsq_linear(B[:, live], w, bounds=(0, h[live]), method="bvls", tol=1e-13).x
    return u


def min_norm_ref(B: np.ndarray, u_feasible: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Independent minimum-effort optimum: min ||u||^2 s.t. B u = B u_feasible, 0 <= u <= h.

    SLSQP, started from the feasible point (from h / 2 it often stops on a line-search failure).
    """
    n = B.shape[1]
    w_star = B @ u_feasible
    r = minimize(
        lambda u: u @ u,
        u_feasible,
        jac=lambda u: 2 * u,
        bounds=list(zip(np.zeros(n), h)),
        constraints=[{"type": "eq", "fun": lambda u: B @ u - w_star, "jac": lambda u: B}],
        method="SLSQP",
        options={"ftol": 1e-10, "maxiter": 500},
    )
    assert r.success, r.message
    return r.x


def obj(B: np.ndarray, u: np.ndarray, w: np.ndarray) -> float:
    r = B @ u - w
    return float(r @ r)


def assert_bounds(u: np.ndarray, h: np.ndarray, mask: np.ndarray | None = None) -> None:
    assert u.dtype == np.float64 and u.shape == h.shape
    assert (u >= 0.0).all() and (u <= h).all()
    if mask is not None:
        assert (u[~mask] == 0.0).all()


def random_problem(rng: np.random.Generator, n: int, kind: str):
    """(B, w, u_max, mask) of one of the kinds: feasible, infeasible, per-tug limits, masked."""
    B = random_layout(rng, n)
    u_max: float | np.ndarray = float(rng.uniform(1, 50))
    mask = None
    if kind == "limits":
        u_max = rng.uniform(0.5, 50, n) * (rng.random(n) > 0.1)  # some tugs at 0
    if kind == "masked":
        mask = rng.random(n) > 0.3
    h = np.broadcast_to(u_max, (n,)) * (1.0 if mask is None else mask)
    if kind == "infeasible":
        w = rng.normal(size=3) * float(np.sum(h)) * 2
    else:
        w = B @ (rng.random(n) * h) if rng.random() < 0.7 else rng.normal(size=3) * float(np.sum(h))
    return B, w, u_max, mask, np.asarray(h, dtype=float)


# ---------------------------------------------------------------- optimality


@pytest.mark.parametrize("cls", OPTIMIZERS)
def test_objective_matches_bvls(cls):
    rng = np.random.default_rng(20)
    for trial in range(200):
        n = int(rng.integers(4, 41))
        kind = ("feasible", "infeasible", "limits", "masked")[trial % 4]
        B, w, u_max, mask, h = random_problem(rng, n, kind)
        u = cls(B, u_max).solve(w, mask)
        assert_bounds(u, h, mask)
        ref = obj(B, bvls_ref(B, w, h), w)
        assert obj(B, u, w) == pytest.approx(ref, abs=1e-6 * max(1.0, w @ w)), (trial, kind, n)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(4, 40),
    kind=st.sampled_from(["feasible", "infeasible", "limits", "masked"]),
)
def test_daqp_objective_property(seed, n, kind):
    B, w, u_max, mask, h = random_problem(np.random.default_rng(seed), n, kind)
    u = DaqpAllocator(B, u_max).solve(w, mask)
    assert_bounds(u, h, mask)
    assert obj(B, u, w) <= obj(B, bvls_ref(B, w, h), w) + 1e-6 * max(1.0, w @ w)


@pytest.mark.parametrize("n", [200, 1000])
def test_osqp_large_n(n):
    rng = np.random.default_rng(n)
    B = rectangle_layout(n, seed=n)
    u_max = rng.uniform(10, 50, n)
    alloc = OsqpAllocator(B, u_max)
    mask = rng.random(n) > 0.2
    for w, m in [(B @ (0.5 * u_max), None), (rng.normal(size=3) * 5 * u_max.sum(), None), (B @ (0.3 * u_max), mask)]:
        h = u_max * (1.0 if m is None else m)
        u = alloc.solve(w, m)
        assert_bounds(u, u_max, m)
        ref = obj(B, bvls_ref(B, w, h), w)
        assert obj(B, u, w) == pytest.approx(ref, abs=1e-6 * max(1.0, w @ w))


# ---------------------------------------------------------------- minimum effort


@pytest.mark.parametrize("cls", OPTIMIZERS)
def test_minimum_effort(cls):
    rng = np.random.default_rng(30)
    for trial in range(40):
        n = int(rng.integers(4, 41))
        B = random_layout(rng, n)
        u_max = rng.uniform(5, 50, n)
        mask = (rng.random(n) > 0.2) if trial % 4 == 3 else None
        h = u_max * (1.0 if mask is None else mask)
        w = B @ (rng.random(n) * h)  # feasible: the optimum is a face of dimension up to n - 3
        u = cls(B, u_max).solve(w, mask)
        u_b = bvls_ref(B, w, h)
        assert np.linalg.norm(u) <= np.linalg.norm(u_b) + 1e-9 * u_max.max()
        u_mn = min_norm_ref(B, u_b, h)
        assert np.abs(u - u_mn).max() <= 1e-5 * u_max.max(), (trial, n)


def test_minimum_effort_when_saturated():
    # Infeasible demand: the optimal wrench B u* is unique, the u* reaching it need not be.
    B = np.hstack([PAPER_B, PAPER_B])  # every tug doubled: a redundant layout
    w = np.array([300.0, 20.0, 0.0])  # far beyond Fx capacity
    for cls in OPTIMIZERS:
        u = cls(B, 50.0).solve(w)
        # The pair pushing +x saturates; the identical copies share every force equally.
        np.testing.assert_allclose(u[:6], u[6:], atol=1e-6)
        assert u[3] == pytest.approx(50.0) and u[0] <= 1e-9


@pytest.mark.parametrize("cls", OPTIMIZERS)
def test_minimum_effort_saturated_rank_deficient(cls):
    # No moment authority and an unreachable demand: the dual point grows like
    # residual / eps, the case where naive t = B^T mu loses digits to cancellation.
    rng = np.random.default_rng(31)
    with_free_tugs = 0
    for _ in range(40):
        n = int(rng.integers(4, 60))
        B = random_layout(rng, n)
        B[2] = 0.0
        u_max = rng.uniform(5, 50, n)
        w = rng.normal(size=3) * u_max.sum() * rng.uniform(0.1, 3)
        u = cls(B, u_max).solve(w)
        u_b = bvls_ref(B, w, u_max)
        assert obj(B, u, w) == pytest.approx(obj(B, u_b, w), abs=1e-6 * (w @ w))
        u_mn = min_norm_ref(B[:2], u_b, u_max)  # the zero row is no constraint
        assert np.abs(u - u_mn).max() <= 1e-6 * u_max.max()
        with_free_tugs += bool(((u > 0) & (u < u_max)).any())
    assert with_free_tugs >= 10  # the hard case: some tugs strictly inside their limits


@pytest.mark.parametrize("cls", OPTIMIZERS)
def test_fewer_than_four_tugs(cls):
    rng = np.random.default_rng(32)
    for n in (1, 2, 3):
        for _ in range(10):
            B = random_layout(rng, n)
            w = rng.normal(size=3) * 20
            u = cls(B, 15.0).solve(w)
            assert_bounds(u, np.full(n, 15.0))
            assert obj(B, u, w) == pytest.approx(obj(B, bvls_ref(B, w, np.full(n, 15.0)), w), abs=1e-6 * max(1, w @ w))


# ---------------------------------------------------------------- warm start


@pytest.mark.parametrize("cls", OPTIMIZERS)
def test_warm_start_matches_cold(cls):
    n = 12
    B = rectangle_layout(n, seed=3)
    u_max = np.linspace(20, 50, n)
    ws = wrench_sequence(B, 50.0, 160, seed=3)
    masks = [None] * 60 + [np.arange(n) != 4] * 50 + [None] * 50  # a tug drops out and returns
    warm = cls(B, u_max)
    worst = 0.0
    for w, m in zip(ws, masks):
        u_warm = warm.solve(w, m)
        u_cold = cls(B, u_max).solve(w, m)
        worst = max(worst, float(np.abs(u_warm - u_cold).max()))
    assert worst <= 1e-7 * u_max.max()


def test_output_is_fresh_and_geometry_resets():
    rng = np.random.default_rng(1)
    for name in ("daqp", "osqp", "bvls"):
        alloc = make_allocator(name, PAPER_B, 50.0)
        w = np.array([5.0, -3.0, 0.2])
        u1 = alloc.solve(w)
        u1[:] = -1.0
        assert (alloc.solve(w) >= 0).all()
        B2 = random_layout(rng, 9)
        alloc.set_geometry(B2, 20.0)
        assert alloc.n == 9 and alloc.solve(w).shape == (9,)
        with pytest.raises(ValueError, match="read-only"):
            alloc.B[0, 0] = 1.0  # the stored geometry is read-only


def test_edge_cases():
    for cls in [*OPTIMIZERS, BvlsAllocator]:
        alloc = cls(PAPER_B, [50, 50, 0, 50, 50, 50])
        assert (alloc.solve(np.zeros(3)) == 0).all()
        assert (alloc.solve([1.0, 2.0, 0.0], np.zeros(6, bool)) == 0).all()
        u = alloc.solve([0.0, -30.0, 0.0])
        assert u[2] == 0.0  # u_max = 0 holds exactly
        u = alloc.solve([0.0, 0.0, 1.0], np.array([1, 1, 1, 1, 1, 1]))  # 0/1 ints accepted
        assert u.shape == (6,)


# ---------------------------------------------------------------- fallbacks


def test_osqp_fallback_paths():
    rng = np.random.default_rng(7)
    B = random_layout(rng, 30)
    u_max = rng.uniform(10, 50, 30)
    ws = [B @ (rng.random(30) * u_max) for _ in range(5)] + [rng.normal(size=3) * 2000 for _ in range(5)]
    finished = OsqpAllocator(B, u_max)
    finished.NEWTON_MAX_ITER = 1  # the warm attempt mostly fails: OSQP, then the exact finish
    raw = OsqpAllocator(B, u_max)
    raw.NEWTON_MAX_ITER = 0  # OSQP's own polished answer
    calls = []
    run_osqp = finished._run_osqp
    finished._run_osqp = lambda *a: calls.append(1) or run_osqp(*a)
    for w in ws:
        ref = obj(B, bvls_ref(B, w, u_max), w)
        u = finished.solve(w)
        assert obj(B, u, w) == pytest.approx(ref, abs=1e-6 * max(1.0, w @ w))
        u = raw.solve(w)
        assert_bounds(u, u_max)
        assert obj(B, u, w) == pytest.approx(ref, abs=1e-4 * max(1.0, w @ w))
    assert len(calls) >= 5  # the OSQP path really ran


def test_daqp_failure_falls_back_to_bvls():
    class Broken:
        def update(self, **kw):
            return 0

        def solve(self):
            return np.full(9, np.nan), np.nan, -4, {}  # iteration limit

    rng = np.random.default_rng(8)
    B = random_layout(rng, 6)
    alloc = DaqpAllocator(B, 30.0)
    w = B @ rng.uniform(0, 30, 6)
    good = alloc.solve(w)
    alloc._full.model = Broken()
    u = alloc.solve(w)
    np.testing.assert_allclose(u, good, atol=1e-6)  # same Tikhonov problem, other solver
    assert alloc._full.model is None  # rebuilt on the next call
    np.testing.assert_allclose(alloc.solve(w), good, atol=1e-9)


# ---------------------------------------------------------------- commutation


def test_commutation_exact_on_paper_layout():
    alloc = CommutationAllocator(PAPER_B, 50.0)
    assert sorted(alloc.pairs) == [(0, 3), (1, 4), (2, 5)]
    P = PAPER_B[:, [0, 1, 2]]
    rng = np.random.default_rng(9)
    for _ in range(200):
        w = P @ rng.uniform(-50, 50, 3)  # attainable by commutation
        u = alloc.solve(w)
        assert_bounds(u, np.full(6, 50.0))
        np.testing.assert_allclose(PAPER_B @ u, w, rtol=0, atol=1e-12 * max(1.0, np.abs(w).max()))
        assert (u[[0, 1, 2]] * u[[3, 4, 5]] == 0).all()  # one tug of each pair pushes


def test_commutation_clips_unattainable():
    alloc = CommutationAllocator(PAPER_B, 50.0)
    w = np.array([120.0, -10.0, 0.5])  # Fx beyond one tug's 50 N
    u = alloc.solve(w)
    assert u.max() == 50.0 and u[3] == 50.0
    assert np.linalg.norm(PAPER_B @ u - w) > 1.0
    # The optimization cannot do worse, which is the paper's point of comparison.
    assert obj(PAPER_B, DaqpAllocator(PAPER_B, 50.0).solve(w), w) <= obj(PAPER_B, u, w) + 1e-9


def test_commutation_mask_drops_share():
    alloc = CommutationAllocator(PAPER_B, 50.0)
    w = np.array([-10.0, 5.0, 0.3])
    full = alloc.solve(w)
    lost = int(np.argmax(full))
    mask = np.arange(6) != lost
    expected = full.copy()
    expected[lost] = 0.0  # commutation cannot redistribute a missing tug's share
    np.testing.assert_array_equal(alloc.solve(w, mask), expected)


def test_commutation_rejects_other_layouts():
    with pytest.raises(AllocationError, match="opposite"):
        CommutationAllocator(rectangle_layout(6, seed=1), 50.0)
    # Three opposing pairs, but all along one wrench direction.
    B = np.array([[1, -1, 2, -2, 1, -1], [0, 0, 0, 0, 0, 0], [0.5, -0.5, 1, -1, 0.5, -0.5]], float)
    with pytest.raises(AllocationError, match="independent"):
        CommutationAllocator(B, 50.0)


# ---------------------------------------------------------------- public API


def test_allocate_and_validation():
    u = allocate(PAPER_B, [1.0, 2.0, 0.1], 50.0)
    np.testing.assert_allclose(PAPER_B @ u, [1.0, 2.0, 0.1], atol=1e-7)
    np.testing.assert_array_equal(allocate(PAPER_B, [1.0, 2.0, 0.1], 50.0, mask=[True] * 6), u)
    bad = [
        (dict(wrench=[np.nan, 0, 0]), "wrench"),
        (dict(wrench=[1.0, 2.0]), "wrench"),
        (dict(B=PAPER_B[:2]), "B"),
        (dict(B=np.where(PAPER_B == 1, np.inf, PAPER_B)), "B"),
        (dict(u_max=-1.0), "u_max"),
        (dict(u_max=[50.0] * 5), "u_max"),
        (dict(u_max=[50.0] * 5 + [np.nan]), "u_max"),
        (dict(mask=[True] * 5), "mask"),
        (dict(mask=[0.5] * 6), "mask"),
    ]
    for kwargs, word in bad:
        args = dict(B=PAPER_B, wrench=[1.0, 0.0, 0.0], u_max=50.0) | kwargs
        with pytest.raises(AllocationError, match=word):
            allocate(**args)
    with pytest.raises(AllocationError, match=r"^w "):
        DaqpAllocator(PAPER_B, 50.0).solve([0.0, np.inf, 0.0])


def test_registry():
    assert set(ALLOCATORS) == {"daqp", "osqp", "bvls", "commutation"}
    assert all(cls.name == name for name, cls in ALLOCATORS.items())
    with pytest.raises(AllocationError) as err:
        make_allocator("lqr", PAPER_B, 50.0)
    assert all(name in str(err.value) for name in ALLOCATORS)
    assert isinstance(make_allocator("commutation", PAPER_B, 50.0), CommutationAllocator)
    assert default_allocator_name(6) == "daqp" and default_allocator_name(64) == "daqp"
    assert default_allocator_name(65) == "osqp" and default_allocator_name(1000) == "osqp"


def test_bench_layout_and_smoke():
    for n in (4, 6, 24):
        assert has_force_closure(rectangle_layout(n, seed=n))
    assert not has_force_closure(PAPER_B[:, :5])  # the paper's layout has no redundancy (docs/paper-notes.md)
    rows = bench_allocators(sizes=(6, 120), repeats=5)
    assert [r["N"] for r in rows] == [6, 120]
    assert rows[1]["daqp_us"] is None
    assert all(r["osqp_us"] > 0 and r["bvls_us"] > 0 for r in rows)


def test_one_shot_allocate_is_history_free_and_still_validates():
    """allocate() keeps set-up solvers per geometry: its answers equal a fresh allocator's whatever came before,
    a geometry changed in place is a new geometry, and bad input is refused even for a cached layout."""
    from engine.allocation import allocate, default_allocator_name, make_allocator

    for n in (6, 100):
        B = rectangle_layout(n, seed=n)
        ws = wrench_sequence(B, 50.0, 40, seed=n)
        for w in ws[::-1]:  # warm the cache along another path first
            allocate(B, w, 50.0)
        for w in ws:
            fresh = make_allocator(default_allocator_name(n), B, 50.0).solve(w)
            got = allocate(B, w, 50.0)
            # Same optimum: the methods are exact up to the Tikhonov bias.
            assert np.allclose(got, fresh, atol=1e-6 * 50.0), (n, np.abs(got - fresh).max())
            ref = lsq_linear(B, w, bounds=(0.0, 50.0), method="bvls", tol=1e-12).x
            assert np.linalg.norm(B @ got - w) <= np.linalg.norm(B @ ref - w) + 1e-6 * max(1.0, np.linalg.norm(w))
    B = rectangle_layout(6, seed=1)
    w = B @ np.full(6, 10.0)
    u1 = allocate(B, w, 50.0)
    B2 = B.copy()
    B2[:, 0] *= 0.5  # changed in place: must not be answered from the old layout's solver
    u2 = allocate(B2, B2 @ np.full(6, 10.0), 50.0)
    assert np.allclose(B2 @ u2, B2 @ np.full(6, 10.0), atol=1e-6) and not np.allclose(u1, u2)
    with pytest.raises(AllocationError, match="wrench"):
        allocate(B, [1.0, float("nan"), 0.0], 50.0)
    with pytest.raises(AllocationError, match="mask"):
        allocate(B, w, 50.0, mask=np.ones(5, bool))
    bad = B.copy()
    bad[0, 0] = np.inf
    with pytest.raises(AllocationError, match="NaN or infinite"):
        allocate(bad, w, 50.0)
