"""The consequence analysis (issue 20 item 5): the monitor's thresholds and hysteresis against independent LPs,
and in a real console (uvicorn, the loop, the sim plant) a current stepped up and down raises and clears the
warning (naming the tug) and the alarm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog
from serverutil import running_console, wait_until

from console.loop import LockstepClock
from console.loop.consequence import HYSTERESIS, ConsequenceMonitor
from engine import load_scenario


def lp_scale(B, u, w, lost=None):
    N = B.shape[1]
    r = linprog(np.r_[np.zeros(N), -1.0], A_eq=np.hstack([B, -w[:, None]]), b_eq=np.zeros(3),
                bounds=[(0, 0 if i == lost else float(u[i])) for i in range(N)] + [(0, None)], method="highs")
    return -r.fun


def redundant():
    """The tank's six pushes doubled (twelve tugs, half the thrust each): every single loss keeps closure."""
    sc = load_scenario("tank-current")
    B = np.hstack([sc.layout.B, sc.layout.B])
    u = np.r_[sc.layout.u_max, sc.layout.u_max] * 0.5
    return sc, B, u


@pytest.mark.unit
def test_monitor_thresholds_and_hysteresis_against_an_lp():
    sc, B, u = redundant()
    mask = np.ones(12, bool)
    psi, drag = math.pi, sc.vessel.drag
    d = np.array([1.0, 0.4]) / math.hypot(1.0, 0.4)
    w1 = -1.2 * np.array([-d[0], -d[1], 0.0])   # the demand per N of world load along d, at psi = pi (R^T = -I)
    s_int = lp_scale(B, u, w1)
    s_loss = min(lp_scale(B, u, w1, i) for i in range(12))
    assert s_loss < s_int
    mon = ConsequenceMonitor(0.2)
    ids = list(range(1, 13))

    def at(f):   # world load of f N along d
        return mon.update(B, u, mask, (f * d[0], f * d[1], 0.0), drag, psi, ids)

    assert at(0.0).warning is None and at(0.0).alarm is None
    st = at(0.98 * s_loss)
    assert st.warning is None and st.scale_worst == pytest.approx(s_loss / (0.98 * s_loss), rel=1e-6)
    st = at(1.02 * s_loss)
    assert st.warning is not None and st.alarm is None
    assert st.warning.startswith(f"loss of tug {st.worst_tug + 1} would not hold the present current")
    assert "toward" in st.warning and "m/s left" in st.warning
    assert at(0.95 * s_loss).warning is not None     # inside the hysteresis band: still raised
    assert at((1 - HYSTERESIS) * 0.99 * s_loss).warning is None   # 10 % below: cleared
    st = at(1.02 * s_int)
    assert st.alarm is not None and st.alarm.startswith("the swarm cannot hold the present current")
    assert at(0.95 * s_int).alarm is not None
    assert at(0.85 * s_int).alarm is None
    # The paper's six tugs: every loss breaks closure, so any real load warns ("no force closure after it"),
    # but an estimate of next to nothing does not.
    B6, u6 = sc.layout.B, sc.layout.u_max
    mon6 = ConsequenceMonitor(0.2)
    st = mon6.update(B6, u6, np.ones(6, bool), (0.3, 0.1, 0.0), drag, psi, list(range(1, 7)))
    assert st.warning is not None and "no force closure after it" in st.warning
    st = mon6.update(B6, u6, np.ones(6, bool), (0.01, 0.0, 0.0), drag, psi, list(range(1, 7)))
    assert st.warning is None


def _scenario_file(tmp_path):
    """tank-current with the twelve redundant tugs and an optimising allocator, starting in still water."""
    import tomllib
    from importlib import resources

    text = (resources.files("engine") / "scenarios" / "tank-current.toml").read_text()
    data = tomllib.loads(text)
    tugs = data["swarm"]["tugs"]
    data["swarm"]["tugs"] = [dict(t, u_max=2.5) for t in tugs] + [dict(t, u_max=2.5) for t in tugs]
    data["vessel"]["current"] = [0.0, 0.0]
    data["vessel"]["wind"] = [0.0, 0.0, 0.0]
    # An optimising allocator: commutation drives three opposing pairs only (six of the twelve tugs at 0), so the
    # swarm could not reach the attainable set the analysis (and this test's LP) measures.
    data["sim"]["allocator"] = "daqp"
    from console.campaign.campaign import toml_dumps
    p = tmp_path / "tank-redundant-current.toml"
    p.write_text(toml_dumps(data))
    return p


@pytest.mark.process
def test_consequence_alarm_raised_and_cleared_in_a_console(tmp_path):
    sc, B, u = redundant()
    path = _scenario_file(tmp_path)
    # On the lockstep clock: the estimate's settling is mission time, not what this test is about.
    with running_console(tmp_path, scenario=str(path), rate_hz=50.0, record=False, clock=LockstepClock()) as (_, c, _):
        def active(key):
            """The alarm of `key` while its condition holds (the book keeps cleared ones until acknowledged)."""
            return next((a for a in c.get("/api/alarms").json()["active"] if a["key"] == key and a["active"]),
                        None)

        assert active("consequence") is None and active("capability") is None
        # The current toward the barge's beam (heading 180 at the start, so toward north is its starboard side).
        d = (0.0, 1.0)
        psi = load_scenario(str(path)).mission.start[2]
        # The largest current (m/s) each case holds, by LP: intact and the worst single loss, with the margin.
        v = sc.vessel
        body = np.array([math.cos(psi) * d[0] + math.sin(psi) * d[1], -math.sin(psi) * d[0] + math.cos(psi) * d[1]])
        w = -1.2 * np.array([v.drag[0] * body[0], v.drag[1] * body[1], 0.0])
        s_int = lp_scale(B, u, w)
        s_loss = min(lp_scale(B, u, w, i) for i in range(12))
        mid = 0.5 * (s_loss + s_int)
        r = c.post("/api/sim/environment", json={"current": [mid * d[0], mid * d[1]]})
        assert r.status_code == 200, r.text
        a = wait_until(lambda: active("consequence"), timeout=150, interval=0.5, what="the consequence warning")
        assert a["severity"] == "warning" and "would not hold the present current" in a["text"]
        assert active("capability") is None
        r = c.post("/api/sim/environment", json={"current": [1.3 * s_int * d[0], 1.3 * s_int * d[1]]})
        assert r.status_code == 200, r.text
        b = wait_until(lambda: active("capability"), timeout=150, interval=0.5, what="the capability alarm")
        assert b["severity"] == "alarm" and "cannot hold" in b["text"]
        r = c.post("/api/sim/environment", json={"current": [0.0, 0.0]})
        assert r.status_code == 200, r.text
        wait_until(lambda: active("capability") is None and active("consequence") is None, timeout=150,
                   interval=0.5, what="both cleared in still water")
        bad = c.post("/api/sim/environment", json={"current": [1.0]})
        assert bad.status_code == 422 and "current" in bad.text
