"""Serial telemetry radios end to end: the console (`serial:PATH`, pyserial) and tugsim (`pty:PATH`, a
pseudo-terminal pair made with os.openpty whose slave is linked at PATH) as the radio's two ends. Four tugs share
one radio (told apart by system id), two have a radio each; signed as every link beyond loopback must be. Then a
radio is unplugged (its pty closed: the console's reads fail) and plugged in again behind the same path, and the
console takes its tugs back without a restart."""

import math
import time

import pytest
from live_harness import Tugsim, arm_all, running_live_console, wait_until, write_fleet

pytestmark = pytest.mark.hil

GOAL = {"x": 2.6, "y": 3.3, "psi_deg": 10.0}


def _state(c):
    return c.get("/api/state").json()


def _reach(c, ts, goal, timeout=20.0):
    r = c.post("/api/goal", json=goal)
    assert r.status_code == 200, r.text
    want = (goal["x"], goal["y"])

    def there():
        p = ts.state()["pose"]
        return math.hypot(p[0] - want[0], p[1] - want[1]) < 0.05 and abs(math.degrees(p[2]) - goal["psi_deg"]) < 3
    wait_until(there, timeout, interval=0.1, what=f"barge at {goal}")


def test_serial_radios_shared_and_own_unplug_replug(tmp_path):
    shared, own5, own6 = (str(tmp_path / n) for n in ("radio-a", "radio-b", "radio-c"))
    f = write_fleet(tmp_path / "fleet.toml", radios={shared: [0, 1, 2, 3], own5: [4], own6: [5]},
                    key_file=tmp_path / "fleet.key", create_key=True, console={"ack_timeout_s": 1.0})
    with Tugsim(f["path"]) as ts, running_live_console(f["path"], tmp_path) as (_svc, c, _):
        s = wait_until(lambda: (st := _state(c))["live"] is not None and st["live"]["tracker_ok"]
                       and all(t["link"] == "OK" for t in st["tugs"]) and st, 15, what="every radio link OK")
        eps = s["live"]["endpoints"]
        for p in (shared, own5, own6):
            e = eps[f"serial:{p}:921600"]
            assert e["connected"] and e["opens"] == 1 and e["rx"] > 0, e
        r = arm_all(c)
        _reach(c, ts, GOAL)

        # The shared radio is unplugged: its four tugs go LOST (the two others stay), an alarm names it.
        t0 = ts.unplug(f"pty:{shared}")
        # Each tug's link goes LOST on its own timer (its last packet), so wait for all four, not the last one.
        s = wait_until(lambda: (st := _state(c)) and all(t["link"] == "LOST" for t in st["tugs"][:4]) and st, 5,
                       what="all four LOST after unplug")
        assert time.monotonic() - t0 < 2.5
        assert s["tugs"][4]["link"] == "OK" and s["tugs"][5]["link"] == "OK"
        assert any(a.startswith(f"radio serial:{shared}:921600 not connected") for a in s["alarms"]), s["alarms"]
        assert s["mode"] == "safe" and not s["closure"]["ok"]
        assert c.post("/api/goal", json=GOAL).status_code == 409
        time.sleep(1.5)                                     # the console keeps trying to reopen it meanwhile
        assert _state(c)["live"]["endpoints"][f"serial:{shared}:921600"]["connected"] is False

        # Plugged in again (a new pty behind the same path): heard again, waiting for the operator.
        ts.replug(f"pty:{shared}")
        s = wait_until(lambda: (st := _state(c))["tugs"][0]["link"] == "OK" and all(
            t["link"] == "OK" for t in st["tugs"]) and st, 8, what="links back after replug")
        e = s["live"]["endpoints"][f"serial:{shared}:921600"]
        assert e["connected"] and e["opens"] == 2 and e["disconnects"] == 1, e
        assert not any(a.startswith("radio ") for a in s["alarms"])
        msgs = [ev["message"] for ev in s["events"]]
        assert any("disconnected" in m for m in msgs) and any("connected again" in m for m in msgs), msgs
        for t in s["tugs"][:4]:                             # by their ids: the system ids 1..4 on the shared radio
            assert t["id"] == t["system_id"] and not t["accepted"]
            r = c.post(f"/api/tugs/{t['id']}/accept")
            assert r.status_code == 200 and r.json()["id"] == t["id"] and r.json()["changed"], r.text
        wait_until(lambda: (st := _state(c))["closure"]["ok"] and st["mode"] == "hold", 5, what="closure back")
        _reach(c, ts, {"x": 2.3, "y": 3.1, "psi_deg": 0.0})
        sig = _state(c)["live"]["signing"]
        assert sig["accepted"] > 500 and sig["rejected_total"] == 0, sig
        assert all(sum(t["rejected"].values()) == 0 for t in ts.state()["tugs"])


def test_a_fault_reported_again_after_the_close_is_one_disconnect(tmp_path):
    """A radio unplugged while the loop is sending: the I/O thread takes the fault and closes the device under
    the senders' lock, and a report for a device already closed (what a sender writing in between left behind,
    seen on a loaded machine as two disconnects for one unplug) counts no second disconnect."""
    from console.live.stream import PtyEndpoint, SerialEndpoint

    path = str(tmp_path / "radio")
    far = PtyEndpoint(f"pty:{path}", system_id=1, component_id=1).open()
    near = SerialEndpoint(f"serial:{path}:921600", system_id=255, component_id=190).open()
    try:
        assert near.connected and near.stats["opens"] == 1
        far.unplug()
        wait_until(lambda: (near.receive(), near.due(time.monotonic()))[1], 5, what="the read fault noted")
        near.service(time.monotonic())
        assert not near.connected and near.sock is None and near.stats["disconnects"] == 1
        near._broken(OSError(5, "Input/output error"))   # a sender's report of the device just closed
        near.service(time.monotonic())
        assert near.stats["disconnects"] == 1
        assert sum("disconnected" in e[2] for e in near.take_events()) == 1
    finally:
        near.close()
        far.close()
