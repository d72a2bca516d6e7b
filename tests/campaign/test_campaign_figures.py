"""Campaign figures (issue 13 item 7): the polar chart's radius is the current's speed (rings to scale), and the
-99 floor of min_capability_margin (a sentinel) stays out of its quantiles. Static against dynamic current limits
(issue 20 item 6): the capability table's limit per direction against an LP, the speed held from the table."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pytest

from console.campaign.campaign import MARGIN_FLOOR, _polar, make_plots, speed_rings, summarize, summary_text
from engine import load_scenario
from engine.grasp import UTILIZATION_CAP

pytestmark = pytest.mark.unit

METRICS = ("peak_tracking_error_m", "rms_tracking_error_m", "final_position_error_m", "time_to_goal_s",
           "saturation_time_s", "effort_ns", "min_capability_margin")


def test_rings_are_to_scale():
    speeds = [0.05, 0.1, 0.2, 0.4]           # spaced geometrically, as campaigns often are
    edges, ticks = speed_rings(speeds)
    assert list(ticks) == speeds              # a ring's radius is its speed
    assert np.all(np.diff(edges) > 0) and edges[0] >= 0.0
    for i, s in enumerate(speeds):            # each speed inside its own ring, half way to its neighbours
        assert edges[i] < s < edges[i + 1]
    assert edges[1:-1] == pytest.approx([0.075, 0.15, 0.3])
    assert speed_rings([0.0, 0.3])[0][0] == 0.0   # still water at the centre
    assert list(speed_rings([0.25])[0]) == [0.0, 0.5]
    # Binned (random) speeds: the bins' own edges, ticks in their middles.
    e, t = speed_rings(None, bins=[0.0, 0.1, 0.4])
    assert list(e) == [0.0, 0.1, 0.4] and t == pytest.approx([0.05, 0.25])


def test_polar_chart_draws_speed_as_radius():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hd = np.repeat([0.0, 90.0, 180.0, 270.0], 3)
    sp = np.tile([0.05, 0.2, 0.4], 4)
    ok = sp < 0.3
    fig = plt.figure()
    ax = fig.add_subplot(projection="polar")
    mesh = _polar(ax, hd, sp, ok)
    r = mesh.get_coordinates()[:, 0, 1]       # the mesh's radial edges (m/s)
    assert list(r) == pytest.approx(list(speed_rings([0.05, 0.2, 0.4])[0]))
    assert list(ax.get_yticks()) == pytest.approx([0.05, 0.2, 0.4])
    assert ax.get_rmax() == pytest.approx(r[-1])
    # The fast ring failed everywhere, the slow ones succeeded: rows are speeds, slowest first.
    rate = np.asarray(mesh.get_array()).reshape(3, 4)
    assert rate[0].tolist() == [1.0] * 4 and rate[2].tolist() == [0.0] * 4
    plt.close(fig)


def _table(margins):
    n = len(margins)
    rng = np.random.default_rng(3)
    d = {"run": list(range(n)), "status": ["ok"] * n, "success": [m > 0 for m in margins],
         "closure_lost": [False] * n, "error": [""] * n,
         "current.heading_deg": [float(h) for h in np.resize([0.0, 90.0, 180.0, 270.0], n)],
         "current.speed": [float(s) for s in np.resize([0.05, 0.2], n)]}
    for m in METRICS:
        d[m] = list(rng.uniform(0.1, 1.0, n))
    d["min_capability_margin"] = list(margins)
    return pa.table(d)


def test_margin_floor_is_excluded_from_the_quantiles(tmp_path):
    assert MARGIN_FLOOR == 1.0 - UTILIZATION_CAP
    real = [0.5, 0.2, -0.3, 0.8, 0.1, 0.4]
    margins = [*real, MARGIN_FLOOR, MARGIN_FLOOR]
    c = SimpleNamespace(name="t", param_names=["current.heading_deg", "current.speed"], base_data={},
                        scenario=lambda i: load_scenario("paper-sim"))
    s = summarize(_table(margins), c)
    q = s["metrics"]["min_capability_margin"]
    assert q["runs"] == len(real) and q["min"] == pytest.approx(min(real))
    assert q["p50"] == pytest.approx(float(np.median(real)))
    assert s["metrics_at_floor"]["min_capability_margin"] == {"floor": MARGIN_FLOOR, "runs": 2}
    text = summary_text(s)
    assert "2 runs at its floor (-99" in text
    assert "| min_capability_margin | -0.3 |" in text
    json.dumps(s)
    # Every run at the floor: no quantiles at all, the count still said.
    s2 = summarize(_table([MARGIN_FLOOR] * 4), c)
    assert s2["metrics"]["min_capability_margin"] is None
    assert s2["metrics_at_floor"]["min_capability_margin"]["runs"] == 4
    # And the plots of such a table are made (radius to scale).
    made = make_plots(_table(margins), c, tmp_path)
    assert tmp_path / "polar_success.png" in made


def _lp_limit(B, u, w, lost=None):
    """The largest s with B u = s w, 0 <= u <= u_max (tug `lost` at 0), by scipy's LP."""
    from scipy.optimize import linprog
    N = B.shape[1]
    r = linprog(np.r_[np.zeros(N), -1.0], A_eq=np.hstack([B, -w[:, None]]), b_eq=np.zeros(3),
                bounds=[(0, 0 if i == lost else float(u[i])) for i in range(N)] + [(0, None)], method="highs")
    return -r.fun


def test_current_limits_static_against_an_lp_and_held_from_the_table(tmp_path):
    import math

    from console.campaign.summary import current_limits
    sc = load_scenario("tank-current")                      # a goal heading of 180: the body frame turned
    heads, speeds = [0.0, 90.0, 180.0, 270.0], [0.05, 0.2, 0.4]
    runs = [(h, s) for h in heads for s in speeds] + [(270.0, 0.2)]   # 270 at 0.2 twice
    fail = {(90.0, 0.2), (180.0, 0.05)}                    # 90: 0.4 held again after a failure (not counted)
    success = [(h, s) not in fail for h, s in runs]
    success[-1] = False                                     # one of the two runs at (270, 0.2) fails
    n = len(runs)
    d = {"run": list(range(n)), "status": ["ok"] * n, "success": success, "closure_lost": [False] * n,
         "error": [""] * n, "current.heading_deg": [h for h, _ in runs], "current.speed": [s for _, s in runs]}
    for m in METRICS:
        d[m] = [0.1] * n
    c = SimpleNamespace(name="t", param_names=["current.heading_deg", "current.speed"], base_data={},
                        scenario=lambda i: sc)
    lim = current_limits(pa.table(d), c)
    assert lim["heading_deg"] == pytest.approx(270.0)      # math 180 deg is compass 270
    rows = {r["current_heading_deg"]: r for r in lim["directions"]}
    assert [rows[h]["held_mps"] for h in heads] == [0.4, 0.05, 0.0, 0.05]
    assert [rows[h]["all_held"] for h in heads] == [True, False, False, False]
    assert rows[270.0]["runs"] == 4
    B, u, drag = sc.layout.B, sc.layout.u_max, sc.vessel.drag
    psi = sc.mission.goal[2]
    for h in heads:
        cx, cy = math.cos(math.radians(h)), math.sin(math.radians(h))
        cu, cv = math.cos(psi) * cx + math.sin(psi) * cy, -math.sin(psi) * cx + math.cos(psi) * cy
        w = -np.array([drag[0] * cu, drag[1] * cv, 0.0])
        assert rows[h]["static_mps"] == pytest.approx(_lp_limit(B, u, w), rel=1e-6)
        assert rows[h]["direction_deg"] == pytest.approx((90.0 - h) % 360.0)
        assert rows[h]["static_worst_loss_mps"] == 0.0     # the paper's six: every loss breaks closure
    s = summarize(pa.table(d), c)
    text = summary_text(s)
    assert "## current limits: held in simulation against the capability table (goal heading 270.0)" in text
    assert f"| 090.0 | 3 | >= 0.400 | {rows[0.0]['static_mps']:.3f} | 0.000 |" in text
    json.dumps(s)
    made = make_plots(pa.table(d), c, tmp_path)            # the limits drawn over the success polar
    assert tmp_path / "polar_success.png" in made
