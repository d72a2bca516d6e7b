"""`python -m benchmarks.foxglove`: the control loop's late ticks with Foxglove clients connected.

A console process (the loop at --rate Hz, the REST API under uvicorn, recording on, and Foxglove live fed from the
loop's records, as `serve --foxglove` wires it) and, in this process, Foxglove WebSocket clients speaking the
protocol (advertise, subscribe to every topic, read every message). Phases, each `--seconds` long, the barge
tracking a goal throughout:
  baseline     no Foxglove client
  clients-N    N clients (default 5) subscribed to /tf, /control, /events, /scene, /config
Per phase, from the loop's own counters (GET /api/state): ticks, late ticks, late % (target <= 0.1 %), tick p99;
and messages received per client per second, the feed's dropped ticks. Reports; never asserts.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parent.parent
TOKEN = "foxglove-bench-token-0123456789"
TARGET_LATE_PCT = 0.1


def _machine() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            model = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor() or "?"
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}, load {os.getloadavg()[0]:.2f}"


def _child(rate: float, recordings: str) -> None:
    """The console side: loop + API + Foxglove live in one interpreter, as serve runs them."""
    from console.recording.foxglove_live import FoxgloveLive
    from console.server import ApiThread, build, close_services
    from engine import load_scenario

    svc = build(load_scenario("paper-sim"), rate_hz=rate, host="127.0.0.1", viewer_port=0,
                recordings_dir=Path(recordings), record=True, viewer=False, token=TOKEN)
    live = FoxgloveLive(svc.loop, port=0).attach(svc.loop).start()
    api = ApiThread(svc.app)
    sys.setswitchinterval(0.001)   # as serve does
    print(json.dumps({"api": api.base, "foxglove": live.url}), flush=True)
    try:
        for line in sys.stdin:
            if line.strip() == "stats":
                print(json.dumps(live.stats()), flush=True)
            elif line.strip() == "quit":
                break
    finally:
        live.stop()
        api.stop()
        close_services(svc)


async def _client(url: str, stop: asyncio.Event, counts: list) -> None:
    sys.path.insert(0, str(REPO / "tests"))
    from foxgloveclient import FoxgloveClient

    c = await FoxgloveClient.connect(url)
    topics = ["/tf", "/control", "/events", "/scene", "/config"]
    await c.wait_topics(topics)
    await c.subscribe(*topics)
    try:
        while not stop.is_set():
            try:
                m = await c._recv(0.5)
            except TimeoutError:
                continue
            if isinstance(m, (bytes, bytearray)):
                json.loads(bytes(m[13:]))   # decode, as a viewer would
                counts[0] += 1
    finally:
        await c.close()


def _loop_counters(http: httpx.Client) -> dict:
    return http.get("/api/state").json()["loop"]


async def _phase(name: str, n_clients: int, seconds: float, http: httpx.Client, fox_url: str) -> dict:
    stop = asyncio.Event()
    counts = [[0] for _ in range(n_clients)]
    tasks = [asyncio.create_task(_client(fox_url, stop, counts[i])) for i in range(n_clients)]
    await asyncio.sleep(1.0)    # connected and subscribed
    for c in counts:
        c[0] = 0
    a = await asyncio.to_thread(_loop_counters, http)
    t0 = time.monotonic()
    await asyncio.sleep(seconds)
    b = await asyncio.to_thread(_loop_counters, http)
    el = time.monotonic() - t0
    stop.set()
    await asyncio.gather(*tasks, return_exceptions=True)
    ticks = b["ticks"] - a["ticks"]
    late = b["late_ticks"] - a["late_ticks"]
    return {"phase": name, "clients": n_clients, "ticks": ticks, "late_ticks": late,
            "late_pct": 100.0 * late / max(1, ticks), "tick_ms_p99": b["tick_ms_p99"],
            "msgs_per_client_s": (sum(c[0] for c in counts) / max(1, n_clients)) / el if n_clients else 0.0}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.foxglove", description=__doc__.split("\n")[0])
    p.add_argument("--rate", type=float, default=100.0, help="loop rate, Hz (default: 100, serve's maximum use)")
    p.add_argument("--clients", type=int, default=5)
    p.add_argument("--seconds", type=float, default=20.0, help="per phase (default: 20)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--child", metavar="DIR", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        _child(a.rate, a.child)
        return 0
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        env = os.environ | {"PYTHONPATH": str(REPO)}
        proc = subprocess.Popen([sys.executable, "-m", "benchmarks.foxglove", "--child", d, "--rate", str(a.rate)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=REPO)
        try:
            info = json.loads(proc.stdout.readline())
            http = httpx.Client(base_url=info["api"], headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10)
            # A long goal: the barge moves (and /control changes) for the whole run.
            http.post("/api/goal", json={"x": 100, "y": 100, "psi_deg": 0}).raise_for_status()
            time.sleep(2.0)
            rows = []
            for name, n in (("baseline", 0), (f"clients-{a.clients}", a.clients)):
                rows.append(asyncio.run(_phase(name, n, a.seconds, http, info["foxglove"])))
            proc.stdin.write("stats\n")
            proc.stdin.flush()
            stats = json.loads(proc.stdout.readline())
            proc.stdin.write("quit\n")
            proc.stdin.flush()
            proc.wait(20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    res = {"machine": _machine(), "rate_hz": a.rate, "seconds": a.seconds, "target_late_pct": TARGET_LATE_PCT,
           "phases": rows, "foxglove": stats}
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"Foxglove live benchmark: loop {a.rate:g} Hz, {a.seconds:g} s per phase; {res['machine']}")
    print(f"  {'phase':<12} {'ticks':>7} {'late':>5} {'late %':>8} {'p99 ms':>7} {'msg/s/client':>13}")
    for r in rows:
        ok = "ok" if r["late_pct"] <= TARGET_LATE_PCT else f"> {TARGET_LATE_PCT} % target"
        print(f"  {r['phase']:<12} {r['ticks']:>7} {r['late_ticks']:>5} {r['late_pct']:>8.3f} {r['tick_ms_p99']:>7.2f} "
              f"{r['msgs_per_client_s']:>13.1f}  {ok}")
    print(f"  feed: {stats['offered']} ticks offered, {stats['published']} published, {stats['dropped']} dropped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
