"""Issue 22 item 3: one grouped alarm per tug loss. A live tug killed (tugsim) in the paper's six-tug layout (no
redundancy: the loss breaks force closure, the safe state engages and a re-grasp is proposed) leaves exactly one
unacknowledged alarm, the tug's, its consequences listed in it; the re-grasp proposal is a prompt (info)."""

import pytest
from live_harness import TANK6, Tugsim, arm_all, running_live_console, wait_until, write_fleet

from console.loop.alarms import AlarmBook, Condition
from console.loop.incident import group_incidents


def _unacked(c):
    return [a for a in c.get("/api/alarms").json()["active"] if not a["acked"] and a["severity"] != "info"]


@pytest.mark.hil
def test_a_tug_loss_leaves_one_unacknowledged_alarm(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml", layout=TANK6)
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (_svc, c, _):
        wait_until(lambda: (s := c.get("/api/state").json())["live"] is not None and s["live"]["tracker_ok"]
                   and all(t["link"] == "OK" for t in s["tugs"]), 15, what="links and tracker up")
        arm_all(c)
        wait_until(lambda: c.get("/api/state").json()["closure"]["ok"], 5, what="closure once armed")
        assert c.post("/api/alarms/ack", json={"all": True}).status_code == 200
        wait_until(lambda: not _unacked(c), 5, what="a quiet alarm list")
        ts.kill(4)
        wait_until(lambda: c.get("/api/state").json()["mode"] == "safe", 5, what="the safe state")
        wait_until(lambda: c.get("/api/state").json()["regrasp"] is not None, 20, what="a re-grasp proposed")
        un = _unacked(c)
        assert len(un) == 1, un
        a = un[0]
        assert (a["key"], a["severity"], a["source"]) == ("link:4", "alarm", "tug 4 (tug-4)"), a
        assert a["text"].startswith("link LOST: out of the allocation; consequences: SAFE STATE"), a["text"]
        assert "no force closure" in a["text"], a["text"]
        active = c.get("/api/alarms").json()["active"]
        assert not [x for x in active if x["key"] in ("safe", "closure")], active
        prompt = [x for x in active if x["key"] == "regrasp"]
        assert prompt and prompt[0]["severity"] == "info", active


@pytest.mark.unit
def test_group_incidents_folds_consequences_and_makes_proposals_prompts():
    conds = [Condition("link:4", "alarm", "tug 4", "link LOST: out of the allocation"),
             Condition("safe", "alarm", "allocation", "SAFE STATE: x"),
             Condition("closure", "alarm", "allocation", "no force closure: y"),
             Condition("regrasp", "alarm", "re-grasp", "re-grasp proposed"),
             Condition("saturation:1", "warning", "tug 1", "thrust saturated at 50 N")]
    out = group_incidents(conds)
    assert [(c.key, c.severity) for c in out] == [("link:4", "alarm"), ("regrasp", "info"), ("saturation:1", "warning")]
    assert out[0].text == "link LOST: out of the allocation; consequences: SAFE STATE: x"
    noclosure = group_incidents([conds[0], conds[2]])
    assert [c.text for c in noclosure] == ["link LOST: out of the allocation; consequences: no force closure: y"]
    # The environment's consequence analysis after a loss is the loss's story too.
    env = group_incidents([conds[0], conds[1], Condition("capability", "alarm", "consequence analysis", "cap: z"),
                           Condition("consequence", "warning", "consequence analysis", "cons: w")])
    assert [c.text for c in env] == ["link LOST: out of the allocation; consequences: SAFE STATE: x; cap: z; cons: w"]
    # Without a loss, closure is an alarm of its own.
    alone = group_incidents([Condition("closure", "alarm", "allocation", "no force closure: y")])
    assert [(c.key, c.severity) for c in alone] == [("closure", "alarm")]


@pytest.mark.unit
def test_an_acknowledged_stale_link_escalating_to_lost_sounds_again():
    book = AlarmBook()
    book.update([Condition("link:2", "warning", "tug 2", "link STALE")], 1.0, 1.0)
    book.acknowledge(None, "bridge", 1.1, 1.1)
    assert book.unacked == 0
    book.update([Condition("link:2", "alarm", "tug 2", "link LOST")], 1.5, 1.5)
    (a,) = book.active()
    assert (a.state, a.severity, a.text, a.acked_by) == ("active_unacked", "alarm", "link LOST", None)
    assert book.unacked == 1
    book.update([Condition("link:2", "warning", "tug 2", "back, waiting for acceptance")], 3.0, 3.0)
    (a,) = book.active()
    assert (a.state, a.severity) == ("active_unacked", "warning")   # milder again: still to acknowledge
