"""Scenario files: the built-ins carry the paper's numbers; bad files get errors naming the field."""

import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from engine import ScenarioError, list_scenarios, load_scenario, parse_scenario

pytestmark = pytest.mark.unit


def _builtin(name):
    return tomllib.loads((resources.files("engine") / "scenarios" / f"{name}.toml").read_text())


def test_builtins_listed():
    assert {"paper-sim", "paper-experiment"} <= set(list_scenarios())


def test_paper_sim_numbers():
    sc = load_scenario("paper-sim")
    assert sc.vessel.mass == (19.0, 35.2, 4.2) and sc.vessel.drag == (4.0, 10.0, 1.0)
    assert (sc.controller.kp, sc.controller.kr) == (10.0, 2.0)
    assert np.all(sc.layout.u_max == 50.0) and sc.layout.n == 6
    assert sc.controller.drag_initial == sc.vessel.drag  # the drag known, as in Fig. 2
    assert sc.mission.goal == (100.0, 100.0, 0.0) and sc.mission.mode == "track"
    assert sc.mission.max_velocity == (1.0, 1.0, 0.1) and sc.mission.max_acceleration == (0.1, 0.1, 0.0175)


def test_paper_experiment_numbers():
    sc = load_scenario("paper-experiment")
    assert sc.vessel.mass == (15.5, 15.5, 1.5)
    assert (sc.controller.kp, sc.controller.kr) == (0.3, 0.5)
    assert sc.controller.drag_initial == (0.05, 1.5, 0.15)
    assert sc.mission.start[:2] == (4.64, 0.93) and math.degrees(sc.mission.start[2]) == pytest.approx(205.4)
    assert sc.mission.mode == "regulate" and sc.sensor.velocity == "estimated" and sc.sensor.quantization == 0.02
    assert sc.controller.drag_initial != sc.vessel.drag


def _mutate(path, value, base="paper-sim"):
    d = _builtin(base)
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize(("path", "value", "field"), [
    (("vessel", "mass"), [-1.0, 35.2, 4.2], "vessel.mass"),
    (("vessel", "drag"), [4.0, float("nan"), 1.0], "vessel.drag[1]"),
    (("controller", "kp"), -3.0, "controller.kp"),
    (("controller", "kp"), "fast", "controller.kp"),
    (("controller", "drag_initial"), [40.0, 10.0, 1.0], "controller.drag_initial[0]"),
    (("mission", "goal"), [1.0, 2.0], "mission.goal"),
    (("mission", "mode"), "drift", "mission.mode"),
    (("mission", "duration"), KeyError, "mission.duration"),
    (("sim", "allocator"), "magic", "sim.allocator"),
    (("swarm", "tugs"), [{"r": 0.5, "theta_deg": 0.0, "alpha_deg": 180.0}] * 3, "swarm.tugs"),
    (("swarm", "colour"), "red", "swarm.colour"),
    (("hull", "kind"), "blob", "hull.kind"),
])
def test_bad_fields_named(path, value, field):
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(_mutate(path, value), "bad.toml")
    msg = str(ei.value)
    assert msg.startswith("bad.toml: ") and field in msg and "\n" not in msg


def test_bad_tug_field_named():
    d = _builtin("paper-sim")
    d["swarm"]["tugs"][2]["alpha_deg"] = "north"
    with pytest.raises(ScenarioError, match=r"swarm\.tugs\[2\]\.alpha_deg"):
        parse_scenario(d, "x.toml")


def test_layout_without_closure_refused():
    d = _builtin("paper-sim")
    d["hull"] = {"kind": "rectangle", "length": 10.0, "width": 3.0}
    # Four tugs at the middles of the four sides pushing inward: no force closure (docs/paper-notes.md).
    d["swarm"]["tugs"] = [{"theta_deg": t} for t in (0.0, 90.0, 180.0, 270.0)]
    with pytest.raises(ScenarioError, match="force closure"):
        parse_scenario(d, "x.toml")


def test_hull_contacts_default_to_inward_normal():
    d = _builtin("paper-sim")
    d["hull"] = {"kind": "rectangle", "length": 10.0, "width": 3.0}
    d["swarm"]["tugs"] = [{"theta_deg": t} for t in (10.0, 80.0, 100.0, 170.0, 190.0, 260.0, 280.0, 350.0)]
    sc = parse_scenario(d, "x.toml")
    assert sc.layout.n == 8
    np.testing.assert_allclose(np.degrees(sc.layout.alpha[[0, 1]]) % 360, [180, 270])


def test_unknown_scenario_and_file(tmp_path):
    with pytest.raises(ScenarioError, match="no such built-in scenario"):
        load_scenario("nope")
    f = tmp_path / "broken.toml"
    f.write_text("name = [")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(f)


def test_user_file_roundtrip(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text((resources.files("engine") / "scenarios" / "paper-sim.toml").read_text().replace(
        'name = "paper-sim"', 'name = "mine"'))
    sc = load_scenario(f)
    assert sc.name == "mine" and sc.source == str(f)
    d = sc.to_dict()
    assert d["tugs"]["u_max"] == [50.0] * 6 and len(d["hull"]["polygon"]) == 6


@pytest.mark.parametrize(("faults", "index"), [
    ({"lost": [{"id": 3, "at_s": 4.0}]}, 2),          # [faults] table: the tug's id (1..N, scenario order)
    ([{"id": 6, "at_s": 4.0}], 5),                    # [[faults]] list, by id
    ([{"tug": 3, "at_s": 4.0}], 3),                   # legacy files: `tug` is the 0-based index, still read
    ({"regrasp": True, "lost": [{"tug": 0, "at_s": 4.0}]}, 0),
])
def test_faults_name_the_tug_by_id(faults, index):
    d = _builtin("paper-sim")
    d["faults"] = faults
    sc = parse_scenario(d, "x.toml")
    assert [(f.tug, f.id, f.at_s) for f in sc.faults] == [(index, index + 1, 4.0)]
    assert sc.to_dict()["faults"] == [{"id": index + 1, "at_s": 4.0}]


@pytest.mark.parametrize(("faults", "field", "words"), [
    ({"lost": [{"id": 0, "at_s": 1.0}]}, r"faults\.lost\[0\]\.id", "tug id 1..6"),
    ([{"id": 7, "at_s": 1.0}], r"faults\[0\]\.id", "tug id 1..6"),
    ([{"tug": 6, "at_s": 1.0}], r"faults\[0\]\.tug", "0-based tug index 0..5"),
    ([{"id": 2, "tug": 1, "at_s": 1.0}], r"faults\[0\]\.id", "not both"),
    ({"lost": [{"at_s": 1.0}]}, r"faults\.lost\[0\]\.id", "missing"),
])
def test_bad_fault_tug_named(faults, field, words):
    d = _builtin("paper-sim")
    d["faults"] = faults
    with pytest.raises(ScenarioError, match=field) as ei:
        parse_scenario(d, "x.toml")
    assert words in str(ei.value)
