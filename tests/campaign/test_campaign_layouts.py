"""Campaigns that vary layouts by name (issue 14 item 5): the paper's, generated ones ("place:N:tolerateK",
designed once per campaign, seeded), compared in the results, the summary and the polar chart; and the fault
parameters on a base whose faults are the [faults] table."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

import console.campaign.spec as cc  # where the campaign names its layouts (engine.placement.place)
import engine.placement as ep
from console.campaign.campaign import CampaignError, load_campaign, read_results, run_campaign
from engine import Hull, load_scenario

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]

LAYOUTS = """
name = "layouts"
base = "paper-sim"
seed = 5
layouts = ["paper", "place:8:tolerate1"]

[success]
goal_tolerance_m = 0.5
max_tracking_error_m = 1.0

[grid]
"fault.id" = [0, 4]
"current.heading_deg" = [0.0, 180.0]

[fixed]
"current.speed" = 0.05
"fault.at_s" = 8.0
"mission.goal_x" = 10.0
"mission.goal_y" = 10.0
"mission.duration" = 25.0
"""


def lp_closure(B) -> bool:
    """Force closure by LP: every +-axis wrench is a nonnegative combination of the columns (independent of the
    engine)."""
    for w in np.vstack([np.eye(3), -np.eye(3)]):
        r = linprog(np.zeros(B.shape[1]), A_eq=B, b_eq=w, bounds=[(0, None)] * B.shape[1], method="highs")
        if r.status != 0:
            return False
    return True


@pytest.fixture(scope="module")
def layouts_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("lay")
    f = d / "c.toml"
    f.write_text(LAYOUTS)
    cc._PLACED.clear()
    calls = []
    real = ep.place

    def counting(*a, **kw):
        calls.append(kw.get("tolerate"))
        return real(*a, **kw)

    cc.place = counting   # the campaign's own name for engine.placement.place
    try:
        c = load_campaign(f)
        rep = run_campaign(c, d / "out", workers=1, progress=False)
    finally:
        cc.place = real
    return c, rep, read_results(d / "out"), d / "out", calls


def test_generated_layout_designed_once_deterministic(layouts_run):
    c, _, _, _, calls = layouts_run
    assert calls == [1]                       # computed once for the whole campaign (every run reuses it)
    assert c.param_names[0] == "swarm.layout" and dict(c.grid)["swarm.layout"] == ["paper", "place:8:tolerate1"]
    g = c.layouts["place:8:tolerate1"]
    ref = ep.place(Hull.paper_sim(), [50.0] * 8, tolerate=1, seed=5)   # the campaign seed
    np.testing.assert_allclose([[t["x"], t["y"]] for t in g["swarm"]["tugs"]], ref.layout.points, atol=1e-12)
    assert g["generated"]["capability_n"] == pytest.approx(ref.quality.capability)
    # every run with it simulates those 8 tugs, which keep closure after any single loss (LP)
    i = next(i for i in range(c.n_runs) if c.params(i)["swarm.layout"] == "place:8:tolerate1")
    lay = c.scenario(i).layout
    assert lay.n == 8 and all(lp_closure(np.delete(lay.B, k, axis=1)) for k in range(8))
    j = next(i for i in range(c.n_runs) if c.params(i)["swarm.layout"] == "paper")
    paper = load_scenario("paper-sim").layout
    np.testing.assert_allclose(c.scenario(j).layout.points, paper.points, atol=1e-12)
    assert not lp_closure(np.delete(paper.B, 3, axis=1))


def test_results_summary_and_polar_chart_compare_layouts(layouts_run):
    c, rep, t, out, _ = layouts_run
    assert rep["failed"] == 0 and t.num_rows == c.n_runs == 8
    rows = t.to_pylist()
    by = {(r["swarm.layout"], r["fault.id"]): [] for r in rows}
    for r in rows:
        by[r["swarm.layout"], r["fault.id"]].append(r)
        assert r["fault.id"] in (0, 4)
    # tug 4 lost: the paper's layout loses closure and fails; the designed one keeps closure and succeeds
    assert all(r["closure_lost"] and not r["success"] for r in by["paper", 4])
    assert all(not r["closure_lost"] and r["success"] for r in by["place:8:tolerate1", 4])
    assert all(r["success"] for r in by["paper", 0] + by["place:8:tolerate1", 0])
    s = json.loads((out / "summary.json").read_text())
    L = s["layouts"]
    assert set(L) == {"paper", "place:8:tolerate1"}
    assert L["paper"]["tugs"] == 6 and L["paper"]["capability_n"] == pytest.approx(15.16, abs=0.01)
    assert L["paper"]["redundant"] is False and L["paper"]["success_rate"] == 0.5
    assert L["place:8:tolerate1"]["redundant"] is True and L["place:8:tolerate1"]["success_rate"] == 1.0
    assert L["place:8:tolerate1"]["generated"]["seed"] == 5
    md = (out / "summary.md").read_text()
    assert "## layouts compared" in md and "| place:8:tolerate1 | 8 |" in md
    for png in ("polar_success_by_swarm.layout.png", "polar_success_by_fault.id.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


@pytest.mark.parametrize(("edit", "words"), [
    (lambda s: s.replace('"place:8:tolerate1"', '"place:3"'), "at least 4"),
    (lambda s: s.replace('"place:8:tolerate1"', '"place:eight"'), "expected place:N or place:N:tolerateK"),
    (lambda s: s.replace('"place:8:tolerate1"', '"place:8:spare1"'), "expected place:N or place:N:tolerateK"),
    (lambda s: s.replace('"place:8:tolerate1"', '"mine"'), "no layout 'mine'"),
    (lambda s: s.replace('"place:8:tolerate1"', '"paper"'), "named twice"),
    (lambda s: s.replace('[fixed]', '[fixed]\n"swarm.layout" = "paper"'), "give one or the other"),
    (lambda s: s.replace('"fault.id" = [0, 4]', '"fault.id" = [0, 7]'), "tug 7 does not exist"),
    (lambda s: s.replace('[fixed]', '[fixed]\n"fault.tug" = 2'), "not both"),
])
def test_layout_names_checked(tmp_path, edit, words):
    f = tmp_path / "c.toml"
    f.write_text(edit(LAYOUTS))
    with pytest.raises(CampaignError) as ei:
        load_campaign(f)
    assert words in str(ei.value) and str(f) in str(ei.value)


@pytest.mark.parametrize(("edit", "words"), [
    (lambda s: s.replace('"fault.id" = [0, 4]', '"fault.id" = [0, 9]'), "tug 9 does not exist"),
    (lambda s: s.replace('"place:8:tolerate1"', '"place:4:tolerate1"'), "at least 5"),
    (lambda s: s.replace('"place:8:tolerate1"', '"place:8:tolerate1", "nope"'), "no layout 'nope'"),
])
def test_a_bad_campaign_is_refused_before_any_layout_is_designed(tmp_path, monkeypatch, edit, words):
    """A design can take minutes: the file's mistakes are named first, and nothing is designed."""
    f = tmp_path / "c.toml"
    f.write_text(edit(LAYOUTS))
    monkeypatch.setattr(cc, "_PLACED", {})

    def never(*a, **kw):
        raise AssertionError("a layout was designed before the campaign's fields were checked")
    monkeypatch.setattr(cc, "place", never)
    with pytest.raises(CampaignError) as ei:
        load_campaign(f)
    assert words in str(ei.value) and str(f) in str(ei.value)


def test_reserved_layout_table_name(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('name = "x"\nbase = "paper-sim"\n[layouts.paper]\nu_max = 50.0\n')
    with pytest.raises(CampaignError, match=r"layouts.paper: 'paper' is a layout name the campaign defines itself"):
        load_campaign(f)


TABLE_BASE = (ROOT / "engine" / "scenarios" / "paper-sim.toml").read_text() + """
[faults]
regrasp = REGRASP
tug_speed = 0.7
lost = [{ id = 4, at_s = 5.0 }]
"""


def test_fault_time_on_a_faults_table_base(tmp_path):
    (tmp_path / "base.toml").write_text(TABLE_BASE.replace("REGRASP", "false"))
    f = tmp_path / "c.toml"
    f.write_text('name = "t"\nbase = "base.toml"\n[grid]\n"fault.at_s" = [8.0, 12.0]\n'
                 '[fixed]\n"mission.goal_x" = 10.0\n"mission.goal_y" = 10.0\n"mission.duration" = 20.0\n')
    c = load_campaign(f)
    assert [(sc.faults[0].id, sc.faults[0].at_s) for sc in (c.scenario(0), c.scenario(1))] == [(4, 8.0), (4, 12.0)]
    assert c.scenario_data(0)["faults"]["tug_speed"] == 0.7      # the table's other settings are kept
    rep = run_campaign(c, tmp_path / "out", workers=1, progress=False)
    rows = read_results(tmp_path / "out").to_pylist()
    assert rep["failed"] == 0 and [r["closure_lost_at_s"] for r in rows] == pytest.approx([8.0, 12.0])
    # fault.id replaces the table's lost list, keeping the table
    f.write_text('name = "t"\nbase = "base.toml"\n[grid]\n"fault.id" = [0, 2]\n[fixed]\n"fault.at_s" = 3.0\n')
    c = load_campaign(f)
    assert c.scenario(0).faults == () and [(x.id, x.at_s) for x in c.scenario(1).faults] == [(2, 3.0)]
    assert c.scenario_data(1)["faults"]["tug_speed"] == 0.7


def test_regrasp_base_refused(tmp_path):
    (tmp_path / "base.toml").write_text(TABLE_BASE.replace("REGRASP", "true"))
    f = tmp_path / "c.toml"
    f.write_text('name = "t"\nbase = "base.toml"\n[grid]\n"fault.at_s" = [8.0, 12.0]\n')
    with pytest.raises(CampaignError, match="no re-grasp"):
        load_campaign(f)
