"""`python -m benchmarks.live_safety`: the live console's safety figures against tugsim over loopback UDP.

Parts (`--part estop|flood|all`, default all), each against a fresh console (loop + REST API on uvicorn in this
process, MavlinkPlant) and a real `tugsim` process, the tank-hil fleet (6 tugs, setpoints at 20 Hz):
  estop   `--trials` e-stops (default 20): before each the fleet is pushing (a goal 0.6 m away, some tug's command
          non-zero at tugsim), then POST /api/estop. Reported per trial and as a distribution: the time from the
          POST's answer (and from the POST's start) to the moment every tug was at zero, taken at tugsim as the
          kernel's receive stamp (SO_TIMESTAMPNS, CLOCK_MONOTONIC) of the setpoint that brought each tug's command
          to zero (tugsim /state `zero_since`). Negative: the tugs were at zero before the answer reached the
          client (the console sends the zero the moment the e-stop latches, before it answers).
  flood   junk UDP datagrams (`--rate` per second, default 100,000, for `--seconds`, default 10) from a stranger's
          socket at the tracker's port (console side), while the tracker streams at 50 Hz: the tracker's pose
          age (sampled every 10 ms from the loop's snapshots), the "no fresh pose" alarms raised, the datagrams
          sent and those the console dropped unread (not from the tracker's address).
Not a timed test: it reports (the machine is shared; other work shows in the tails).

    python -m benchmarks.live_safety [--part estop|flood|all] [--trials 20] [--setpoint-hz 20]
                                     [--rate 100000] [--seconds 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

# The fleet simulator's harness is a test helper (tests/live_harness.py), not part of the product.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

__all__ = ["main", "pct", "run_estop"]


def pct(v) -> dict:
    import numpy as np
    if not len(v):
        return {"n": 0}
    a = np.asarray(v, dtype=float)
    return {"n": int(a.size), "min_ms": round(float(a.min()), 3), "p50_ms": round(float(np.percentile(a, 50)), 3),
            "p90_ms": round(float(np.percentile(a, 90)), 3), "max_ms": round(float(a.max()), 3)}


def _ready(c, timeout=10.0):
    from live_harness import arm_all, wait_until
    wait_until(lambda: (s := c.get("/api/state").json())["live"] is not None and s["live"]["tracker_ok"]
               and all(t["link"] == "OK" for t in s["tugs"]), timeout, what="links and tracker up")
    arm_all(c)


def estop_trials(c, ts, trials: int, *, progress: bool = False, timeout: float = 10.0) -> list[dict]:
    """`trials` e-stops against a console (httpx client `c`) driving tugsim `ts`; one dict per trial (times in
    CLOCK_MONOTONIC seconds, latencies in ms)."""
    from live_harness import wait_until
    out: list[dict] = []
    k = 0
    while len(out) < trials:
        k += 1
        if k > 3 * trials + 5:
            raise RuntimeError(f"only {len(out)} of {trials} e-stop trials found the fleet pushing")
        s = c.get("/api/state").json()
        if s["estop"]:
            r = c.post("/api/estop/reset")
            assert r.status_code == 200, r.text
        x, y = s["pose"][0], s["pose"][1]
        side = 0.6 if k % 2 else -0.6
        r = c.post("/api/goal", json={"x": x + side, "y": y, "psi_deg": 0.0})
        assert r.status_code == 200, r.text
        wait_until(lambda: any(t["command"] > 0.02 for t in ts.state()["tugs"]), timeout, 0.02,
                   what="some tug pushing")
        t0 = time.monotonic()
        r = c.post("/api/estop")
        t1 = time.monotonic()
        assert r.status_code == 200 and r.json()["estop"], r.text
        def at_zero():
            q = ts.state()
            return q if all(t["command"] == 0.0 for t in q["tugs"]) else None
        st = wait_until(at_zero, timeout, 0.01, what="every tug at zero")
        zs = [t["zero_since"] for t in st["tugs"] if t["zero_since"] is not None]
        if not zs or max(zs) < t0:   # every tug had gone to zero by itself before the e-stop: not a trial
            continue
        z = max(zs)
        d = {"post_mono": t0, "answer_mono": t1, "zero_mono": z, "answer_ms": (t1 - t0) * 1e3,
             "zero_after_answer_ms": (z - t1) * 1e3, "zero_after_post_ms": (z - t0) * 1e3}
        out.append(d)
        if progress:
            print(f"  e-stop {len(out):2d}: answer {d['answer_ms']:6.2f} ms, tugs at zero "
                  f"{d['zero_after_answer_ms']:+7.2f} ms after the answer ({d['zero_after_post_ms']:6.2f} ms "
                  f"after the POST)", file=sys.stderr)
    return out


def run_estop(trials: int = 20, setpoint_hz: float = 20.0, progress: bool = False) -> dict:
    from live_harness import TANK6, Tugsim, running_live_console, write_fleet
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        fl = write_fleet(tmp / "fleet.toml", layout=TANK6, console={"setpoint_hz": float(setpoint_hz)})
        with Tugsim(fl["path"]) as ts, running_live_console(fl["path"], tmp) as (svc, c, _base):
            _ready(c)
            rows = estop_trials(c, ts, trials, progress=progress)
            immediate = svc.loop.plant.link.immediate_zeros
    return {"part": "estop", "trials": len(rows), "setpoint_hz": setpoint_hz, "immediate_zero_rounds": immediate,
            "answer": pct([r["answer_ms"] for r in rows]),
            "zero_after_answer": pct([r["zero_after_answer_ms"] for r in rows]),
            "zero_after_post": pct([r["zero_after_post_ms"] for r in rows]),
            "within_20ms_of_answer": sum(r["zero_after_answer_ms"] <= 20.0 for r in rows), "rows": rows}


def _fmt(p: dict) -> str:
    if not p.get("n"):
        return "n = 0"
    return (f"min {p['min_ms']:+.2f}  p50 {p['p50_ms']:+.2f}  p90 {p['p90_ms']:+.2f}  max {p['max_ms']:+.2f} ms "
            f"(n = {p['n']})")


def _print(r: dict) -> None:
    if r["part"] == "estop":
        print(f"live e-stop, {r['trials']} trials, setpoint stream {r['setpoint_hz']:g} Hz "
              f"(period {1e3 / r['setpoint_hz']:.0f} ms), {r['immediate_zero_rounds']} immediate zero rounds sent")
        print(f"  POST /api/estop answered          {_fmt(r['answer'])}")
        print(f"  every tug at zero, after the POST {_fmt(r['zero_after_post'])}")
        print(f"  every tug at zero, after answer   {_fmt(r['zero_after_answer'])}")
        print(f"  within 20 ms of the answer: {r['within_20ms_of_answer']}/{r['trials']}")
    else:
        from benchmarks.live_flood import print_flood
        print_flood(r)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.live_safety", description=__doc__.split("\n\n")[0])
    p.add_argument("--part", choices=("estop", "flood", "all"), default="all")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--setpoint-hz", type=float, default=20.0)
    p.add_argument("--rate", type=float, default=100_000.0, help="junk datagrams per second at the tracker port")
    p.add_argument("--seconds", type=float, default=10.0, help="how long the flood lasts")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    results = []
    if a.part in ("estop", "all"):
        results.append(run_estop(a.trials, a.setpoint_hz, progress=not a.json))
    if a.part in ("flood", "all"):
        from benchmarks.live_flood import run_flood
        results.append(run_flood(a.rate, a.seconds, progress=not a.json))
    for r in results:
        if a.json:
            print(json.dumps(r))
        else:
            _print(r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
