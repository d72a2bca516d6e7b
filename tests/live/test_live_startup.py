"""A live start-up against real processes (tugsim and the console with its MavlinkPlant and REST API): tugs not
yet heard show LOST but sound no alarm while the fleet comes up; a tug still silent after the start-up grace
raises one alarm that says it was never heard (not "link LOST", which is for a tug that went quiet). Tugs
disarmed because nobody asked to arm them yet are status, not warnings."""

import pytest
from live_harness import TANK6, Tugsim, running_live_console, wait_until, write_fleet

from console.live.fleet import load_fleet

pytestmark = pytest.mark.hil


def _alarms(c):
    return c.get("/api/alarms").json()


def test_a_tug_never_heard_raises_no_alarm_in_the_grace_then_one_that_says_so(tmp_path):
    # The fleet file's grace is long enough that it cannot end during the first part, however slow the machine;
    # the second part ends it by hand.
    f = write_fleet(tmp_path / "fleet.toml", layout=[*TANK6, {"r": 0.19, "theta_deg": 90.0, "alpha_deg": 270.0}],
                    console={"startup_grace_s": 120.0})
    p = f["ports"]
    # tugsim runs tugs 1-6 of the same fleet (the same ports): tug 7 never answers.
    six = write_fleet(tmp_path / "six.toml", ports=[p["tracker"], *p["tugs"][:6]])
    assert load_fleet(f["path"]).console.startup_grace_s == 120.0
    with running_live_console(f["path"], tmp_path) as (svc, c, _), Tugsim(six["path"]) as ts:
        s = wait_until(lambda: (st := c.get("/api/state").json())["live"] is not None and st["live"]["tracker_ok"]
                       and all(t["link"] == "OK" for t in st["tugs"][:6]) and st, 20, what="tugs 1-6 up")
        assert s["tugs"][6]["link"] == "LOST" and s["tugs"][6]["heartbeat_age_s"] is None
        assert "tug(s) LOST: 7 (tug-7)" in s["alarms"]          # the status text still says so
        a = _alarms(c)
        assert not [x for x in a["active"] + a["history"]
                    if x["key"].startswith("link:") and x["severity"] == "alarm"], a  # no horn per tug

        svc.loop.supervision.startup_grace_s = 0.0  # the grace is over
        lost = wait_until(lambda: next((x for x in _alarms(c)["active"] if x["key"] == "link:7"), None), 10,
                          what="the never-heard alarm for tug 7")
        assert lost["severity"] == "alarm" and lost["source"] == "tug 7 (tug-7)"
        assert lost["text"].startswith("never heard since start-up (0 s)"), lost
        a = _alarms(c)
        assert {x["key"] for x in a["active"] + a["history"]
                if x["key"].startswith("link:") and x["severity"] == "alarm"} == {"link:7"}, a
        # The tugs start disarmed, as the operator has not asked to arm them: that is status, not six warnings.
        assert not [x for x in a["active"] + a["history"] if x["key"].startswith("disarmed:")], a

        # A tug that stays disarmed when the operator asks to arm: that is a warning, for that tug only.
        ts.post("/tugs/3/refuse_arm", {"on": True})
        r = c.post("/api/arm")
        assert r.status_code == 200 and {t["id"]: t["result"] for t in r.json()["tugs"]}[3] == "DENIED", r.text
        dis = wait_until(lambda: next((x for x in _alarms(c)["active"] if x["key"] == "disarmed:3"), None), 10,
                         what="the disarmed warning for tug 3")
        assert dis["severity"] == "warning" and dis["text"] == "disarmed, though armed was asked"
        assert [x["key"] for x in _alarms(c)["active"] if x["key"].startswith("disarmed:")] == ["disarmed:3"]
        assert c.post("/api/disarm").status_code == 200   # the operator's own choice: the warning clears
        # (cleared; it stays in the list until acknowledged, as every unacknowledged alarm does)
        wait_until(lambda: [x["state"] for x in _alarms(c)["active"] if x["key"].startswith("disarmed:")]
                   == ["cleared_unacked"], 10, what="the disarmed warning cleared once the operator disarms")
