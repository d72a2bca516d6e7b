"""A lossy link: `tugsim --drop 0.1` (a tenth of the packets lost each way, every tug) for a mission of
TUGSWARM_DROP_S seconds (default 15; the issue's figure is 60: `TUGSWARM_DROP_S=60 pytest tests/test_live_drop.py
-s`). The keep-alive towards each tug is the setpoint stream itself plus the heartbeats, so no tug's dead-man
trips; STALE comes and goes (two heartbeats lost in a row), LOST never (lost_s = 1.2 s: five in a row at 5 Hz),
and the barge reaches its goal after goals back and forth."""

import math
import os
import time

import pytest
from live_harness import Tugsim, arm_all, running_live_console, wait_until, write_fleet

pytestmark = pytest.mark.hil

A = {"x": 2.6, "y": 3.3, "psi_deg": 10.0}
B = {"x": 2.2, "y": 3.0, "psi_deg": 0.0}
DURATION_S = float(os.environ.get("TUGSWARM_DROP_S", "15"))


def test_drop_10_percent_no_deadman_trip_and_the_goal_reached(tmp_path):
    f = write_fleet(tmp_path / "fleet.toml", console={"lost_s": 1.2})
    with Tugsim(f["path"], "--drop", "0.1", "--seed", "7") as ts, \
            running_live_console(f["path"], tmp_path) as (svc, c, _):
        wait_until(lambda: (s := c.get("/api/state").json())["live"] is not None and s["live"]["tracker_ok"]
                   and all(t["link"] != "LOST" for t in s["tugs"]), 10, what="links up")
        r = arm_all(c)
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < DURATION_S - 10.0:    # back and forth, then the final goal
            r = c.post("/api/goal", json=B if k % 2 == 0 else A)
            assert r.status_code == 200, r.text
            k += 1
            time.sleep(min(8.0, max(0.0, DURATION_S - 10.0 - (time.monotonic() - t0))))
        r = c.post("/api/goal", json=A)
        assert r.status_code == 200, r.text
        time.sleep(max(r.json()["duration_s"] + 3.0, t0 + DURATION_S - time.monotonic()))
        st = ts.state()
        x, y, psi = st["pose"]
        s = c.get("/api/state").json()
        elapsed = time.monotonic() - t0
        trips = {t["system_id"]: t["counters"]["deadman_trips"] for t in st["tugs"]}
        dropped = sum(t["counters"]["dropped_in"] + t["counters"]["dropped_out"] for t in st["tugs"])
        msgs = [e["message"] for e in svc.loop.snapshot.events]
        stale = sum(" STALE" in m for m in msgs)
        # Link events only (the alarm list's own events name LOST tugs too: every link starts LOST, never heard).
        lost = [e["message"] for e in svc.loop.snapshot.events if e["kind"] == "link" and "LOST" in e["message"]]
        print(f"drop 0.1 for {elapsed:.0f} s: {dropped} packets dropped, dead-man trips {trips}, STALE events "
              f"{stale}, LOST events {len(lost)}, final error "
              f"{math.hypot(x - A['x'], y - A['y']) * 100:.1f} cm, {math.degrees(psi) - A['psi_deg']:+.2f} deg")
        assert dropped > 100 * DURATION_S / 15
        assert all(v == 0 for v in trips.values()), trips
        assert not lost and s["mode"] in ("track", "on_station") and not s["live"]["safe"], (lost, s["mode"])
        assert math.hypot(x - A["x"], y - A["y"]) < 0.05 and abs(math.degrees(psi) - A["psi_deg"]) < 3.0, st["pose"]
