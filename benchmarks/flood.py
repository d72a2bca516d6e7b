"""`python -m benchmarks.flood`: the 100 Hz loop of a real `tugswarm serve` process under command floods.

Phases (each `--seconds` long, default 10), one after the other against the same console:
  idle            nothing but this benchmark's state polls (2 Hz)
  rest-anon       1,000 POST /api/goal per second without a credential (401 at the front door)
  rest-token      1,000 POST /api/goal per second with the token (rate-limited to 50/s, the rest 429; the loop
                  coalesces what is queued in one tick)
  viewer-drags    1,000 goal-gizmo drags per second (start, update, end) from an authenticated websocket client
                  through the console's /viewer relay, speaking viser's protocol as its browser client does
  viewer-anon     the same from an anonymous client straight to viser's internal port: refused at the handshake
                  (HTTP 403, console/viewer/door.py), shown as the flood's error
In the middle of every flood phase an e-stop is sent (then reset): its answer time and whether the next state
shows it latched are reported.

Figures per phase from the loop's own counters in GET /api/state: ticks, late ticks (every missed period counts),
late %, tick p99 (ms, over the loop's last 1000 ticks: the last 10 s at 100 Hz). The floods run in this process,
the console in its own, as an operator's browser and an attacker's script would. Not a timed test: it reports.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

from console.machine import machine

TOKEN = "flood-bench-token-0123456789"
REPO = Path(__file__).resolve().parent.parent
TARGET_LATE_PCT = 0.5


def _free_port() -> int:
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


async def _paced(rate: float, seconds: float, fire, concurrency: int = 32) -> dict:
    """Call `await fire(i)` `rate` times a second for `seconds` (absolute deadlines, bounded concurrency)."""
    sem = asyncio.Semaphore(concurrency)
    counts: dict = {}
    tasks = set()
    t0 = time.perf_counter()
    n = int(rate * seconds)

    async def one(i):
        async with sem:
            try:
                code = await fire(i)
            except Exception as e:  # counted, the flood goes on
                code = type(e).__name__
            counts[code] = counts.get(code, 0) + 1

    for i in range(n):
        d = t0 + i / rate - time.perf_counter()
        if d > 0:
            await asyncio.sleep(d)
        t = asyncio.create_task(one(i))
        tasks.add(t)
        t.add_done_callback(tasks.discard)
    await asyncio.gather(*tasks, return_exceptions=True)
    return {"sent": n, "answers": counts, "achieved_per_s": n / (time.perf_counter() - t0)}


class Console:
    def __init__(self, tmp: Path, rate_hz: float) -> None:
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        env = dict(os.environ, TUGSWARM_TOKEN=TOKEN, PYTHONPATH=str(REPO))
        self.proc = subprocess.Popen([sys.executable, "-m", "console.cli", "serve", "--api-port", str(self.port),
                                      "--rate", f"{rate_hz:g}", "--recordings", str(tmp / "rec")],
                                     env=env, cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self.h = {"Authorization": f"Bearer {TOKEN}"}
        t0 = time.monotonic()
        while True:
            try:
                if httpx.get(self.base + "/api/state", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if self.proc.poll() is not None or time.monotonic() - t0 > 60:
                raise SystemExit(f"serve did not start: {self.proc.stderr.read().decode()[-2000:]}")
            time.sleep(0.1)
        self.viewer = httpx.get(self.base + "/api/viewer", timeout=5).json()

    def loop_stats(self) -> dict:
        return httpx.get(self.base + "/api/state", headers=self.h, timeout=10).json()["loop"]

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


async def _estop_probe(c: Console, after_s: float) -> dict:
    await asyncio.sleep(after_s)
    async with httpx.AsyncClient(base_url=c.base, headers=c.h, timeout=10) as cl:
        t0 = time.perf_counter()
        r = await cl.post("/api/estop")
        took = (time.perf_counter() - t0) * 1e3
        st = (await cl.get("/api/state")).json()
        latched = bool(st["estop"]) and all(t["thrust"] == 0.0 for t in st["tugs"])
        await cl.post("/api/command/take")
        await cl.post("/api/estop/reset")
    return {"status": r.status_code, "answer_ms": round(took, 2), "latched_next_state": latched}


async def _rest_flood(port: int, headers: dict, rate: float, seconds: float, conns: int = 16) -> dict:
    """POST /api/goal `rate` times a second over `conns` keep-alive connections, with raw asyncio streams (an
    HTTP client library in Python tops out near 400 requests/s here; the point is the server's side)."""
    extra = "".join(f"{k}: {v}\r\n" for k, v in headers.items())
    counts: dict = {}
    q: asyncio.Queue = asyncio.Queue()

    async def worker():
        r, w = await asyncio.open_connection("127.0.0.1", port)
        try:
            while True:
                i = await q.get()
                if i is None:
                    return
                body = b'{"x": %.1f, "y": 0.5}' % (1.0 + (i % 7) * 0.1)
                w.write((f"POST /api/goal HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n{extra}Content-Type: "
                         f"application/json\r\nContent-Length: {len(body)}\r\n\r\n").encode() + body)
                await w.drain()
                status = int((await r.readline()).split()[1])
                length = 0
                close = False
                while True:
                    line = await r.readline()
                    if line in (b"\r\n", b""):
                        break
                    k, _, v = line.decode().partition(":")
                    if k.lower() == "content-length":
                        length = int(v)
                    elif k.lower() == "connection" and "close" in v.lower():
                        close = True
                await r.readexactly(length)
                counts[status] = counts.get(status, 0) + 1
                if close:  # the front door closes after refusing: reconnect
                    w.close()
                    r, w = await asyncio.open_connection("127.0.0.1", port)
        finally:
            w.close()

    workers = [asyncio.create_task(worker()) for _ in range(conns)]
    t0 = time.perf_counter()
    n = int(rate * seconds)
    for i in range(n):
        d = t0 + i / rate - time.perf_counter()
        if d > 0:
            await asyncio.sleep(d)
        q.put_nowait(i)
    for _ in workers:
        q.put_nowait(None)
    res = await asyncio.gather(*workers, return_exceptions=True)
    errs = [f"{type(e).__name__}: {e}" for e in res if isinstance(e, BaseException)]
    return {"sent": n, "answers": counts, "achieved_per_s": sum(counts.values()) / (time.perf_counter() - t0),
            "errors": errs[:3]}


def _frames(raw: bytes):
    import msgspec
    import zstandard
    size = int.from_bytes(raw[0:8], "little")
    clen = int.from_bytes(raw[8:16], "little")
    inner = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(raw[16:16 + clen], max_output_size=size))
    return inner.get("messages", ())


async def _drag_flood(url: str, headers: dict, rate: float, seconds: float, origin: str | None) -> dict:
    """One viser websocket client dragging the goal gizmo `rate` times a second (start, update, end)."""
    import msgspec
    import viser
    import websockets

    enc = msgspec.msgpack.encode
    out = {"drags": 0, "goal_gizmo": False, "error": None}
    try:
        async with websockets.connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                                      compression=None, open_timeout=20, additional_headers=headers,
                                      origin=origin) as ws:
            await ws.send(enc({"type": "ViewerCameraMessage", "wxyz": [1.0, 0, 0, 0], "position": [0.3, -1.3, 2.4],
                               "fov": 1.0, "near": 0.01, "far": 1000.0, "image_height": 800, "image_width": 1280,
                               "look_at": [0.3, 0, 0], "up_direction": [0, 0, 1.0]}))
            owner = ""
            t_end = time.monotonic() + 5.0
            while time.monotonic() < t_end and not out["goal_gizmo"]:
                try:
                    raw = await asyncio.wait_for(ws.recv(), 0.5)
                except TimeoutError:
                    continue
                if isinstance(raw, bytes):
                    for m in _frames(raw):
                        if m.get("type") == "TransformControlsMessage" and m.get("name") == "/goal":
                            out["goal_gizmo"] = True
                            owner = m.get("owner", "")

            async def drain():
                while True:
                    await ws.recv()

            drainer = asyncio.create_task(drain())
            t0 = time.perf_counter()
            n = int(rate * seconds)
            for i in range(n):
                d = t0 + i / rate - time.perf_counter()
                if d > 0:
                    await asyncio.sleep(d)
                x = 1.0 + (i % 11) * 0.05
                await ws.send(enc({"type": "TransformControlsDragStartMessage", "name": "/goal", "owner": owner}))
                await ws.send(enc({"type": "TransformControlsUpdateMessage", "name": "/goal", "owner": owner,
                                   "wxyz": [1.0, 0, 0, 0], "position": [x, 0.5, 0.0]}))
                await ws.send(enc({"type": "TransformControlsDragEndMessage", "name": "/goal", "owner": owner}))
                out["drags"] += 1
            drainer.cancel()
    except Exception as e:
        out["error"] = f"{type(e).__name__}: {e}"
    return out


async def _phase(c: Console, name: str, seconds: float, rate: float) -> dict:
    before = c.loop_stats()
    flood = None
    estop = None
    if name == "idle":
        await asyncio.sleep(seconds)
    elif name.startswith("rest"):
        headers = c.h if name == "rest-token" else {}
        flood, estop = await asyncio.gather(_rest_flood(c.port, headers, rate, seconds), _estop_probe(c, seconds / 2))
    else:
        if name == "viewer-drags":
            url, hd, origin = f"ws://127.0.0.1:{c.port}/viewer", c.h, None
        else:
            url, hd, origin = f"ws://127.0.0.1:{c.viewer['internal_port']}/", {}, "http://evil.example"
        flood, estop = await asyncio.gather(_drag_flood(url, hd, rate, seconds, origin), _estop_probe(c, seconds / 2))
    after = c.loop_stats()
    ticks = after["ticks"] - before["ticks"]
    late = after["late_ticks"] - before["late_ticks"]
    return {"phase": name, "ticks": ticks, "late_ticks": late, "late_pct": 100.0 * late / max(ticks, 1),
            "tick_ms_p99": after["tick_ms_p99"], "flood": flood, "estop": estop}


def run(seconds: float = 10.0, rate: float = 1000.0, rate_hz: float = 100.0, phases=None) -> dict:
    phases = phases or ["idle", "rest-anon", "rest-token", "viewer-drags", "viewer-anon"]
    with tempfile.TemporaryDirectory() as tmp:
        c = Console(Path(tmp), rate_hz)
        try:
            res = [asyncio.run(_phase(c, p, seconds, rate)) for p in phases]
        finally:
            c.close()
    return {"machine": machine(), "rate_hz": rate_hz, "flood_per_s": rate, "seconds": seconds, "phases": res}


def format_table(r: dict) -> str:
    lines = [f"machine: {r['machine']}", f"loop {r['rate_hz']:g} Hz, floods of {r['flood_per_s']:g}/s for "
             f"{r['seconds']:g} s each; target late <= {TARGET_LATE_PCT} %",
             f"{'phase':14} {'ticks':>6} {'late':>5} {'late %':>7} {'p99 ms':>7} {'e-stop ms':>9} {'latched':>7}  flood"]
    for p in r["phases"]:
        e = p["estop"] or {}
        f = p["flood"] or {}
        fl = (f"{f.get('achieved_per_s', 0):.0f}/s {f.get('answers')}" if "answers" in f else
              (f"{f.get('drags', 0)} drags, gizmo {f.get('goal_gizmo')}, error {f.get('error')}" if f else ""))
        lines.append(f"{p['phase']:14} {p['ticks']:>6} {p['late_ticks']:>5} {p['late_pct']:>7.2f} "
                     f"{p['tick_ms_p99']:>7.2f} {e.get('answer_ms', float('nan')):>9.1f} "
                     f"{e.get('latched_next_state', '-')!s:>7}  {fl}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.flood", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each phase (default 10)")
    ap.add_argument("--rate", type=float, default=1000.0, help="flood rate per second (default 1000)")
    ap.add_argument("--loop-hz", type=float, default=100.0, help="the console's loop rate (default 100)")
    ap.add_argument("--phase", action="append", help="run only these phases (repeatable)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    r = run(a.seconds, a.rate, a.loop_hz, a.phase)
    print(json.dumps(r, indent=2) if a.json else format_table(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
