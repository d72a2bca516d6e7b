"""Campaign figures (issue 13 item 7): the polar chart's radius is the current's speed (rings to scale), and the
-99 floor of min_capability_margin (a sentinel) stays out of its quantiles."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pytest

from console.campaign.campaign import MARGIN_FLOOR, _polar, make_plots, speed_rings, summarize, summary_text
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
    margins = real + [MARGIN_FLOOR, MARGIN_FLOOR]
    c = SimpleNamespace(name="t", param_names=["current.heading_deg", "current.speed"], base_data={})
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
