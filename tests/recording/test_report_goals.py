"""`report` of a console session judges it against the goals actually commanded (issue 22, item 6): a real
console (on the lockstep clock) flies three goals given through the API, its recording is reported, and each goal
has its row (when commanded, where, reached and when, final error), the run's final error is against the last
goal (not the scenario's), every goal is drawn, and closely spaced event labels do not overprint."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from serverutil import TOKEN, running_console

from console.client import Console
from console.loop import LockstepClock
from console.recording import Recording
from console.recording.report import _mark_events, goal_segments, write_report

pytestmark = pytest.mark.process

GOALS = [(0.6, 0.3, 90.0), (0.0, 0.5, 60.0), (0.3, -0.2, 120.0)]   # x m, y m, compass heading


def test_report_of_a_three_goal_session_is_against_its_goals(tmp_path):
    with running_console(tmp_path, rate_hz=50.0, clock=LockstepClock()) as (svc, _client, base), \
            Console(base, token=TOKEN, station="script", timeout=10) as c:
        for x, y, hdg in GOALS:
            c.goal(x, y, heading=hdg, wait=True, timeout=120)
        scenario_goal = tuple(svc.loop.scenario.mission.goal)
        end = c.state()
    (path,) = sorted((tmp_path / "recordings").glob("*.mcap"))
    a = Recording.open(path).control_arrays()
    assert len(goal_segments(a)) == 3
    summ = write_report(path, tmp_path / "report")
    rows = summ["goals"]
    assert [(r["x"], r["y"]) for r in rows] == [(x, y) for x, y, _ in GOALS]
    assert [r["heading_deg"] for r in rows] == pytest.approx([h for *_, h in GOALS])
    assert all(r["reached"] for r in rows), rows
    assert all(0.0 < r["time_to_goal_s"] < r["until_s"] - r["t_s"] + 0.05 for r in rows), rows
    assert all(r["final_position_error_m"] < 0.05 and r["final_heading_error_deg"] < 2.0 for r in rows), rows
    assert rows[0]["t_s"] < rows[1]["t_s"] < rows[2]["t_s"]
    # The run's figures: against the last goal commanded, as an independent computation says.
    gx, gy = GOALS[-1][0], GOALS[-1][1]
    assert summ["final_position_error_m"] == pytest.approx(math.hypot(end.pose[0] - gx, end.pose[1] - gy), abs=0.01)
    assert math.hypot(scenario_goal[0] - gx, scenario_goal[1] - gy) > 1.0   # (the scenario's goal is elsewhere)
    assert summ["reached"] is True
    md = (tmp_path / "report" / "summary.md").read_text()
    assert md.count("| HDG ") == 3 and "HDG 060.0" in md
    assert json.loads((tmp_path / "report" / "summary.json").read_text())["goals"][2]["x"] == gx
    assert "path.png" in summ["figures"]


def test_event_labels_closer_than_a_label_are_counted_not_overprinted():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.set_xlim(0, 100)
    evs = [(10.0, "goal", ""), (10.5, "saturation", ""), (11.0, "saturation", ""), (50.0, "hold", "")]
    _mark_events(ax, evs, 0.0, 100.0, label=True)
    texts = sorted(t.get_text() for t in ax.texts)
    plt.close(fig)
    assert texts == ["goal +2", "hold"]
    assert len(ax.lines) == 4 and np.isfinite([ln.get_xdata()[0] for ln in ax.lines]).all()
