"""Benchmark: N dashboards on /api/stream at 10 Hz while the loop ticks (the dashboard issue's figure).

    python -m benchmarks.stream [--dashboards 20] [--duration 60] [--rate 100]

The console (loop, recorder, REST API, no viewer) runs in this process as `serve` builds it; the dashboards are
server-sent-event clients in a separate process (so they do not share the console's GIL), each counting the
messages it receives. Reported: messages per second per dashboard, and the loop's late ticks and tick time p99
over the run. Target: every dashboard >= 10 Hz with late ticks <= 0.1 %.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import tempfile
import time

__all__ = ["run_stream_bench"]


def _clients_main(base: str, n: int, hz: float, seconds: float, out) -> None:
    import asyncio

    import httpx

    async def one(i, counts):
        async with httpx.AsyncClient(timeout=None) as c, c.stream("GET", f"{base}/api/stream?hz={hz:g}") as r:
            t_end = time.monotonic() + seconds
            async for line in r.aiter_lines():
                if line.startswith("data: "):
                    counts[i] += 1
                    if counts[i] == 1:
                        json.loads(line[6:])  # a real state, decodable
                if time.monotonic() >= t_end:
                    break

    async def main():
        counts = [0] * n
        await asyncio.gather(*(one(i, counts) for i in range(n)))
        return counts

    out.put(asyncio.run(main()))


def run_stream_bench(dashboards: int = 20, duration_s: float = 60.0, rate_hz: float = 100.0,
                     hz: float = 10.0) -> dict:
    import sys

    from console.server import ApiThread, build
    from engine import load_scenario

    old = sys.getswitchinterval()
    sys.setswitchinterval(0.001)  # as `serve` runs
    with tempfile.TemporaryDirectory() as d:
        svc = build(load_scenario("paper-sim"), rate_hz=rate_hz, host="127.0.0.1", viewer_port=0,
                    recordings_dir=d, record=True, viewer=False, token="bench-token-0123")
        api = ApiThread(svc.app)
        port = api.port
        try:
            # A moving barge, so every snapshot differs.
            import httpx
            httpx.post(f"http://127.0.0.1:{port}/api/goal", json={"x": 200.0, "y": 150.0},
                       headers={"Authorization": "Bearer bench-token-0123"})
            ctx = mp.get_context("spawn")
            q = ctx.Queue()
            proc = ctx.Process(target=_clients_main, args=(f"http://127.0.0.1:{port}", dashboards, hz, duration_s, q))
            proc.start()
            time.sleep(2.0)  # the clients connect
            s0 = svc.loop.snapshot.stats
            t0 = time.monotonic()
            counts = q.get(timeout=duration_s + 60)
            s1 = svc.loop.snapshot.stats
            wall = time.monotonic() - t0
            proc.join(10)
        finally:
            api.stop()
            svc.loop.stop()
            if svc.recorder is not None:
                svc.recorder.close()
            sys.setswitchinterval(old)
    ticks = s1.ticks - s0.ticks
    late = s1.late_ticks - s0.late_ticks
    rates = [c / duration_s for c in counts]
    return {"dashboards": dashboards, "duration_s": duration_s, "rate_hz": rate_hz, "stream_hz": hz,
            "msgs_per_s_min": min(rates), "msgs_per_s_median": sorted(rates)[len(rates) // 2],
            "ticks": ticks, "late_ticks": late, "late_pct": 100.0 * late / max(ticks, 1),
            "tick_ms_p99": s1.tick_ms_p99, "wall_s": wall, "load": os.getloadavg()}


def main(argv=None) -> int:
    from console.machine import machine

    ap = argparse.ArgumentParser(prog="python -m benchmarks.stream", description=__doc__.split("\n")[0])
    ap.add_argument("--dashboards", type=int, default=20)
    ap.add_argument("--duration", type=float, default=60.0, metavar="S")
    ap.add_argument("--rate", type=float, default=100.0, metavar="HZ")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    r = run_stream_bench(a.dashboards, a.duration, a.rate)
    if a.json:
        print(json.dumps(r))
        return 0
    print(f"machine: {machine()}, load {r['load'][0]:.2f}")
    print(f"{r['dashboards']} dashboards on /api/stream at {r['stream_hz']:g} Hz for {r['duration_s']:g} s, loop at "
          f"{r['rate_hz']:g} Hz")
    print(f"  messages per dashboard: min {r['msgs_per_s_min']:.2f}/s, median {r['msgs_per_s_median']:.2f}/s "
          f"(target >= 10)")
    print(f"  loop: {r['late_ticks']} late of {r['ticks']} ticks = {r['late_pct']:.3f} % (target <= 0.1 %), "
          f"tick p99 {r['tick_ms_p99']:.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
