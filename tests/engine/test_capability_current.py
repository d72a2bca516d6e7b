"""The limiting current per direction (engine.capability) against scipy's linprog: random layouts and headings,
intact and after every single loss, to 1e-6; compass conventions; the worst-loss rule (issue 20 item 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from engine import load_scenario
from engine.capability import compass_to_math, current_capability, equivalent_current, math_to_compass
from engine.grasp import force_closure
from engine.vessel import Vessel

pytestmark = pytest.mark.unit


def lp_limit(B, u_max, w, lost=None):
    """max s s.t. B u = s w, 0 <= u <= u_max (u_lost = 0): the limit an LP gives, independently."""
    N = B.shape[1]
    c = np.zeros(N + 1)
    c[-1] = -1.0
    A = np.hstack([B, -np.asarray(w, float)[:, None]])
    bounds = [(0.0, 0.0 if i == lost else float(u_max[i])) for i in range(N)] + [(0.0, None)]
    r = linprog(c, A_eq=A, b_eq=np.zeros(3), bounds=bounds, method="highs",
                options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    assert r.status == 0, r.message
    return -r.fun


def random_layout(rng, n):
    while True:
        x, y = rng.uniform(-1.5, 1.5, n), rng.uniform(-0.5, 0.5, n)
        a = rng.uniform(-math.pi, math.pi, n)
        B = np.vstack([np.cos(a), np.sin(a), -y * np.cos(a) + x * np.sin(a)])
        if force_closure(B):
            return B, rng.uniform(2.0, 10.0, n)


def world_load_wrench(drag, heading_deg, direction_deg):
    """The swarm's wrench per unit current speed, from the plant itself (Vessel.load at rest): -R^T load."""
    a = float(compass_to_math(direction_deg))
    v = Vessel((1.0, 1.0, 1.0), (drag[0], drag[1], 1.0), (math.cos(a), math.sin(a)))
    psi = float(compass_to_math(heading_deg))
    b = v.load(psi)
    c, s = math.cos(psi), math.sin(psi)
    return -np.array([c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2]])


@pytest.mark.parametrize("seed", range(6))
def test_limits_equal_linprog_intact_and_every_single_loss(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 10))
    B, u = random_layout(rng, n)
    drag = rng.uniform(0.5, 20.0, 2)
    heading = float(rng.uniform(0, 360))
    cap = current_capability(B, u, drag, heading)
    assert cap.direction_deg.tolist() == [10.0 * k for k in range(36)]
    for k in range(0, 36, 5 if seed else 1):
        w = world_load_wrench(drag, heading, cap.direction_deg[k])
        assert cap.limit_mps[k] == pytest.approx(lp_limit(B, u, w), rel=1e-6, abs=1e-6)
        worst = math.inf
        for i in range(n):
            lp = lp_limit(B, u, w, lost=i)
            assert cap.loss_limits_mps[i + 1][k] == pytest.approx(lp, rel=1e-6, abs=1e-6), (i, k)
            eff = lp if force_closure(np.delete(B, i, axis=1)) else 0.0
            assert cap.loss_closure[i + 1] == force_closure(np.delete(B, i, axis=1))
            worst = min(worst, eff)
        assert cap.limit_worst_loss_mps[k] == pytest.approx(worst, rel=1e-6, abs=1e-6)
        tid = cap.worst_tug_id[k]
        eff_t = cap.loss_limits_mps[tid][k] if cap.loss_closure[tid] else 0.0
        assert eff_t == pytest.approx(worst, rel=1e-6, abs=1e-6)


def test_redundant_layout_worst_loss_is_positive_and_names_a_tug():
    """Twelve tugs (two per push of the paper's six): every single loss keeps closure, so the worst-loss curve
    is positive and below the intact one; the paper's six have none (0 everywhere)."""
    sc = load_scenario("paper-sim")
    B6, u6 = sc.layout.B, sc.layout.u_max
    six = current_capability(B6, u6, sc.vessel.drag, 45.0)
    assert np.all(six.limit_worst_loss_mps == 0.0) and np.all(six.limit_mps > 0)
    B = np.hstack([B6, B6])
    u = np.concatenate([u6, u6]) * 0.5
    cap = current_capability(B, u, sc.vessel.drag, 45.0)
    assert np.all(cap.limit_worst_loss_mps > 0) and np.all(cap.limit_worst_loss_mps < cap.limit_mps)
    assert set(cap.worst_tug_id.tolist()) <= set(range(1, 13))
    np.testing.assert_allclose(cap.limit_mps, six.limit_mps, rtol=1e-12)


def test_compass_conventions_and_the_equivalent_current():
    assert float(compass_to_math(90.0)) == pytest.approx(0.0)           # east is +x
    assert float(compass_to_math(0.0)) == pytest.approx(math.pi / 2)    # north is +y
    assert float(math_to_compass(math.pi)) == pytest.approx(270.0)
    # A current setting toward north-east (045) on a barge heading east: its drag, and back again.
    v = Vessel((1, 1, 1), (4.0, 10.0, 1.0), (0.05 * math.sqrt(0.5), 0.05 * math.sqrt(0.5)))
    psi = float(compass_to_math(90.0))
    speed, direction = equivalent_current(v.load(psi), v.drag, psi)
    assert speed == pytest.approx(0.05) and direction == pytest.approx(45.0)
    # The capability table's heading is the barge's compass heading; a barge turned by 90 deg turns its table.
    sc = load_scenario("tank-current")
    a = current_capability(sc.layout.B, sc.layout.u_max, sc.vessel.drag, 0.0)
    b = current_capability(sc.layout.B, sc.layout.u_max, sc.vessel.drag, 90.0)
    np.testing.assert_allclose(np.roll(a.limit_mps, 9), b.limit_mps, rtol=1e-9)
    d = a.as_dict()
    assert set(d) >= {"heading_deg", "direction_deg", "limit_mps", "limit_worst_loss_mps", "worst_tug_id"}


def test_bad_inputs_are_named():
    sc = load_scenario("tank-current")
    with pytest.raises(ValueError, match="drag"):
        current_capability(sc.layout.B, sc.layout.u_max, (-1.0, 2.0), 0.0)
    with pytest.raises(ValueError, match="heading_deg"):
        current_capability(sc.layout.B, sc.layout.u_max, sc.vessel.drag, math.nan)
