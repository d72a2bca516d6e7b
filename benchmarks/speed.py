"""`python -m benchmarks.speed`: the loop's late ticks on `WallClock(speed)` (serve --speed) against its goal.

For each speed (default 1 and 10) a paper-sim loop at 50 Hz tows the barge (a 20 m goal) on its own thread for
`--seconds` of real time; reported: ticks, late ticks (every missed period counts), late %, missed ticks, the
mission-time / real-time ratio and tick p50 / p99. Issue 19's goal: at --speed 10, late ticks <= 0.05 % of the
periods. On a machine without the CPU for X ticks a period (the loop needs X times the 1x share) the schedule
falls behind and says so: that is what this measures, not a timed test.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from console.loop import ControlLoop, SetGoal, WallClock
from engine import load_scenario


def run(speed: float, seconds: float, rate_hz: float = 50.0) -> dict:
    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=rate_hz, clock=WallClock(speed))
    loop.submit(SetGoal(x=20.0, y=0.0))
    loop.start()
    try:
        time.sleep(seconds)
        snap, wall = loop.snapshot, seconds
    finally:
        loop.stop()
    st = snap.stats
    return {"speed": speed, "ticks": st.ticks, "late_ticks": st.late_ticks, "missed_ticks": st.missed_ticks,
            "late_pct": 100.0 * st.late_ticks / max(1, st.ticks), "ratio": snap.t / wall,
            "tick_ms_p50": st.tick_ms_p50, "tick_ms_p99": st.tick_ms_p99}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.speed", description=__doc__.split("\n\n")[0])
    p.add_argument("--speeds", default="1,10", help="comma-separated speeds (default: 1,10)")
    p.add_argument("--seconds", type=float, default=10.0, help="real time per speed (default: 10)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    rows = [run(float(x), a.seconds) for x in a.speeds.split(",")]
    load = os.getloadavg()[0]
    if a.json:
        print(json.dumps({"load_average_1min": load, "rows": rows}))
        return 0
    print(f"load average (1 min) {load:.1f}")
    print(f"{'speed':>6} {'ticks':>7} {'late':>6} {'late %':>8} {'missed':>7} {'ratio':>7} {'p50 ms':>7} {'p99 ms':>7}")
    for r in rows:
        print(f"{r['speed']:>6g} {r['ticks']:>7} {r['late_ticks']:>6} {r['late_pct']:>8.3f} {r['missed_ticks']:>7} "
              f"{r['ratio']:>7.2f} {r['tick_ms_p50']:>7.2f} {r['tick_ms_p99']:>7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
