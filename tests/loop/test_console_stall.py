"""A frozen console is an alarm (issue 18, item 9): SIGSTOP / SIGCONT of a real `tugswarm serve` (simulated, and
live with tugsim over loopback UDP) raises one latched "console stalled N s at HH:MM:SS" alarm; live, the links
that went quiet while the console was frozen are told once, as a group, and POST /api/fleet/accept (the station in
command) clears the alarm and takes the fleet back in one action. StallWatch itself on given times."""

import os
import re
import signal
import time

import pytest
from live_harness import TANK6, Tugsim, arm_all, write_fleet
from serverutil import wait_until

from console.loop.stall import STALL_FLOOR_S, StallWatch

STALLED = re.compile(r"console stalled (\d+\.\d) s at \d\d:\d\d:\d\d")


@pytest.mark.process
def test_stall_watch_measures_the_gap_between_ticks():
    w = StallWatch(0.02)                     # 50 Hz: 3 periods are 60 ms, the floor 0.5 s rules
    assert w.limit_s == STALL_FLOOR_S
    assert w.tick(100.0) is None             # the first tick has no gap
    assert all(w.tick(100.0 + 0.02 * k) is None for k in range(1, 50))
    assert w.tick(100.98 + 0.45) is None     # a 0.47 s gap: a busy machine, not a stall
    s = w.tick(100.98 + 0.45 + 3.02, wall=1_000_000.0)
    assert s is not None and abs(s.seconds - 3.0) < 1e-9 and s.wall == 1_000_000.0 - s.seconds
    assert STALLED.fullmatch(s.text()) and s.text().startswith("console stalled 3.0 s at ")
    assert w.take() == s and w.take() is None and w.stalls == 1
    slow = StallWatch(1.0)                   # 1 Hz: 3 periods
    slow.tick(0.0)
    assert slow.tick(2.9) is None and slow.tick(2.9 + 3.1) is not None


def _stop_for(proc, seconds: float) -> None:
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)                  # the process is frozen: nothing in it to race
    finally:
        os.kill(proc.pid, signal.SIGCONT)


def _stall_alarms(s: dict) -> list[dict]:
    return [a for a in s["alarm_list"] if STALLED.match(a["text"])]


def _state_when(c, pred, what: str, timeout: float = 10.0) -> dict:
    def once():
        r = c.get("/api/state")
        if r.status_code != 200:        # 503 while the watchdog still calls the loop stalled (just after SIGCONT)
            return None
        st = r.json()
        return st if pred(st) else None
    return wait_until(once, timeout, what=what)


@pytest.mark.process
def test_sigstop_of_serve_raises_a_latched_stall_alarm_accepted_in_one_action(serve):
    srv = serve(rate=50.0)
    srv.wait_ready()
    c = srv.client
    assert not _stall_alarms(c.get("/api/state").json())
    _stop_for(srv.proc, 1.5)
    s = _state_when(c, _stall_alarms, "the stall alarm")
    (a,) = _stall_alarms(s)
    assert a["severity"] == "alarm" and a["source"] == "console"
    assert 1.3 <= float(STALLED.match(a["text"]).group(1)) <= 5.0, a
    assert any(e["kind"] == "stall" for e in s["events"])
    time.sleep(0.3)                          # latched: still there ticks later
    assert len(_stall_alarms(c.get("/api/state").json())) == 1
    r = c.post("/api/fleet/accept")
    assert r.status_code == 200, r.text
    assert STALLED.fullmatch(r.json()["stall"])
    s = c.get("/api/state").json()
    assert not [x for x in _stall_alarms(s) if x["state"].startswith("active")], s["alarm_list"]
    assert c.post("/api/fleet/accept").status_code == 409   # nothing to accept any more (simulated)


@pytest.mark.hil
def test_sigstop_of_serve_live_tells_the_links_once_and_the_fleet_is_accepted_back(serve, tmp_path):
    fl = write_fleet(tmp_path / "fleet.toml", layout=TANK6)
    with Tugsim(fl["path"]) as ts:
        srv = serve("--live", str(fl["path"]), rate=50.0)
        srv.wait_ready()
        c = srv.client
        wait_until(lambda: (s := c.get("/api/state").json())["live"] is not None and s["live"]["tracker_ok"]
                   and all(t["link"] == "OK" for t in s["tugs"]), 15, what="links and tracker up")
        arm_all(c)
        n_before = len(c.get("/api/state").json()["events"])
        _stop_for(srv.proc, 3.0)            # beyond lost_s (0.8 s) and the tugs' own dead-man (1 s)
        s = _state_when(c, _stall_alarms, "the stall alarm")
        time.sleep(1.5)                      # the stall's link window has passed: what is told is told
        s = c.get("/api/state").json()
        (a,) = [x for x in _stall_alarms(s) if x["state"].startswith("active")]
        assert 2.5 <= float(STALLED.match(a["text"]).group(1)) <= 10.0, a
        ev = [e["message"] for e in s["events"][n_before:]] if len(s["events"]) > n_before else []
        per_tug_lost = [m for m in ev if re.search(r"tug \d+ \(.*\) LOST", m)]
        assert not per_tug_lost, ev          # no LOST story per tug ...
        grouped = [m for m in ev if m.startswith("links LOST while the console was stalled")]
        assert len(grouped) <= 1, ev         # ... at most one for the fleet
        lost_alarms = [x for x in s["alarm_list"] if x["text"].startswith("link LOST")]
        assert not lost_alarms, s["alarm_list"]
        if grouped:                          # the tugs it names wait: out of the allocation until accepted
            named = {int(x) for x in re.findall(r"(\d+) \(tug-\d+\)", grouped[0])}
            assert f"{len(named)} tug(s) wait for acceptance" in a["text"], a
            assert not any(t["available"] for t in s["tugs"] if t["id"] in named), s["tugs"]
        r = c.post("/api/fleet/accept")
        assert r.status_code == 200, r.text
        assert r.json()["still_lost"] == []
        s = _state_when(c, lambda st: all(t["available"] for t in st["tugs"]), "every tug back in the allocation")
        assert not [x for x in _stall_alarms(s) if x["state"].startswith("active")]
        assert all(t["alive"] for t in ts.state()["tugs"])
