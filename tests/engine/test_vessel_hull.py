"""Vessel model (eq 1-3) against scipy's ODE solver, hull geometry and B (eq 4-5) against hand examples."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from engine import PAPER_LAYOUT, Hull, Layout, Vessel, effectiveness_matrix, rotation, wrap_angle

pytestmark = pytest.mark.unit


def _rhs(vessel: Vessel, tau):
    M, D = np.array(vessel.mass), np.array(vessel.drag)
    cur = np.array([*vessel.current, 0.0])
    wind = np.array(vessel.wind)

    def f(t, s):
        R = rotation(s[2])
        nu = s[3:]
        nu_c = R.T @ cur
        wb = np.array([*(R.T @ np.array([wind[0], wind[1], 0.0]))[:2], wind[2]])
        return np.concatenate([R @ nu, (tau + wb - D * (nu - nu_c)) / M])

    return f


@pytest.mark.parametrize(("current", "wind"), [((0, 0), (0, 0, 0)), ((0.3, -0.2), (1.0, 2.0, 0.5))])
def test_rk4_matches_solve_ivp(current, wind):
    v = Vessel((19.0, 35.2, 4.2), (4.0, 10.0, 1.0), current, wind)
    tau = np.array([5.0, -3.0, 0.8])
    s0 = np.array([1.0, 2.0, 0.3, 0.5, -0.1, 0.2])
    state = tuple(s0)
    dt, T = 0.01, 5.0
    for _ in range(int(round(T / dt))):
        state = v.step_tuple(state, tuple(tau), dt)
    ref = solve_ivp(_rhs(v, tau), (0, T), s0, rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(state, ref, rtol=0, atol=1e-8)


def test_rk4_is_fourth_order():
    v = Vessel((15.5, 15.5, 1.5), (4.0, 10.0, 1.0))
    tau = (2.0, 1.0, 0.3)
    s0 = (0.0, 0.0, 1.0, 0.2, 0.1, 0.5)
    ref = solve_ivp(_rhs(v, np.array(tau)), (0, 2.0), s0, rtol=1e-12, atol=1e-13).y[:, -1]
    errs = []
    for dt in (0.1, 0.05):
        s = s0
        for _ in range(int(round(2.0 / dt))):
            s = v.step_tuple(s, tau, dt)
        errs.append(np.max(np.abs(np.array(s) - ref)))
    assert 12 < errs[0] / errs[1] < 20  # 2^4 = 16


def test_steady_state_speed_is_force_over_drag():
    v = Vessel((19.0, 35.2, 4.2), (4.0, 10.0, 1.0))
    s = (0.0,) * 6
    for _ in range(20000):
        s = v.step_tuple(s, (8.0, 0.0, 0.0), 0.01)
    assert s[3] == pytest.approx(2.0, rel=1e-6)


def test_current_drifts_unforced_vessel_at_current_speed():
    v = Vessel((19.0, 35.2, 4.2), (4.0, 10.0, 1.0), current=(0.2, 0.1))
    s = (0.0, 0.0, 0.7, 0.0, 0.0, 0.0)
    for _ in range(20000):
        s = v.step_tuple(s, (0.0, 0.0, 0.0), 0.01)
    R = rotation(s[2])
    np.testing.assert_allclose((R @ np.array(s[3:]))[:2], [0.2, 0.1], atol=1e-6)


@pytest.mark.parametrize("bad", [dict(mass=(-1, 1, 1)), dict(mass=(1, float("nan"), 1)), dict(drag=(1, -2, 1)),
                                 dict(mass=(1, 1))])
def test_vessel_validation_names_field(bad):
    args = dict(mass=(1, 1, 1), drag=(1, 1, 1)) | bad
    with pytest.raises(ValueError, match=r"vessel\.(mass|drag)"):
        Vessel(**args)


def test_wrap_angle():
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    for a in np.linspace(-20, 20, 101):
        w = wrap_angle(a)
        assert -math.pi < w <= math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)


def test_paper_layout_B_matches_notes():
    r, th, al = np.array(PAPER_LAYOUT).T
    L = Layout.polar(r, np.radians(th), np.radians(al), 50.0)
    expect = [[-1, 0, 0, 1, 0, 0], [0, -1, -1, 0, 1, 1], [0, -0.1909, 0, 0, 0.1909, 0]]
    np.testing.assert_allclose(L.B, expect, atol=1e-4)


def test_B_column_is_planar_moment_of_push():
    rng = np.random.default_rng(3)
    for _ in range(50):
        p, a = rng.normal(size=2), rng.uniform(0, 2 * np.pi)
        B = effectiveness_matrix([p], [a])
        f = np.array([math.cos(a), math.sin(a)])
        assert B[2, 0] == pytest.approx(p[0] * f[1] - p[1] * f[0])  # z of r x f


def test_rectangle_boundary_and_inward_normals():
    h = Hull.rectangle(4.0, 2.0)
    np.testing.assert_allclose(h.boundary_point(0.0), [2, 0])
    np.testing.assert_allclose(h.boundary_point(math.pi / 4), [1, 1])
    np.testing.assert_allclose(h.boundary_point(math.atan2(-1, -4)), [-2, -0.5])
    assert math.degrees(h.inward_normal(0.0)) == pytest.approx(180.0)
    assert math.degrees(h.inward_normal(math.pi)) == pytest.approx(0.0)
    assert math.degrees(h.inward_normal(math.pi / 2)) == pytest.approx(-90.0)
    assert math.degrees(h.inward_normal(math.atan2(1, 2))) == pytest.approx(-135.0)  # corner: bisector


def test_yard_patrol_hull_size_and_centroid():
    h = Hull.yard_patrol()
    L, W = h.size()
    assert pytest.approx(1.0) == L and pytest.approx(0.3) == W
    v = h.vertices
    x, y = v[:, 0], v[:, 1]
    k = x * np.roll(y, -1) - np.roll(x, -1) * y
    A = k.sum() / 2
    assert abs(np.sum((x + np.roll(x, -1)) * k) / (6 * A)) < 1e-12  # centroid at origin


def test_boundary_points_lie_on_hull():
    h = Hull.yard_patrol()
    v = h.vertices
    for th in np.linspace(-math.pi, math.pi, 73):
        p = h.boundary_point(th)
        # On the boundary: zero distance to the closest edge.
        d = min(_seg_dist(p, v[i], v[(i + 1) % len(v)]) for i in range(len(v)))
        assert d < 1e-12
        assert abs(wrap_angle(math.atan2(p[1], p[0]) - th)) < 1e-9


def _seg_dist(p, a, b):
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
    return float(np.linalg.norm(p - (a + t * (b - a))))


def test_hull_rejects_nonconvex():
    with pytest.raises(ValueError, match="convex"):
        Hull([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]])


def test_layout_on_hull_defaults_to_inward_normals():
    h = Hull.rectangle(10, 3)
    L = Layout.on_hull(h, np.radians([0, 90, 180, 270]), u_max=5.0)
    np.testing.assert_allclose(np.degrees(L.alpha) % 360, [180, 270, 0, 90], atol=1e-9)
