"""`python -m benchmarks.serve`: the live console under load, measured on this machine.

A real console runs in this process, as `tugswarm serve` runs it: the control loop at `rate_hz` recording to
MCAP, the REST API under uvicorn, and the Viser scene (`console.scene.LiveScene`) when that module is there.
Outside it, in child processes (as browsers and scripts would be; a client in this process would compete for
its GIL and make the console look slower than it is):

  * N viewers: websocket clients of viser's server, speaking its protocol as its browser client does
    (subprotocol `viser-v<version>`, one ViewerCameraMessage, then receiving and decoding every frame:
    8+8-byte header, zstd-compressed msgpack of scene messages, raw buffers);
  * in a second phase, one HTTP/1.1 keep-alive client that POSTs /api/goal with the token, paced on absolute
    deadlines at `goal_rps`, timing each request (client-side latency).

Figures per phase, from the loop itself: ticks, late ticks (the loop's own count: started half a period late, or
a whole period behind), and the distribution of tick durations (every tick of the phase, read from the loop's
ring of tick times; the loop's own p50/p99 over its last 1000 ticks is reported too). To tell our costs from the
machine's, also: each tick's CPU time on the loop thread beside its wall time (the difference is time spent
runnable but not running: waiting for the GIL or for a core), the console process's CPU and involuntary context
switches, the load average, and a bare 100 Hz timer in a process of its own (no GIL shared with the console),
whose late wake-ups are the machine's own noise. For POST /api/goal: client-side latency, the time inside the
server (ASGI), and within that the command's wait for the loop's next tick.

Benchmarks are not timed tests: this reports what it measures, with the machine, and says which target it missed.
`--switch-interval` runs it with another GIL switch interval (Python's default is 5 ms), to compare.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import math
import multiprocessing as mp
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

__all__ = ["TARGETS", "format_table", "main", "run_serve_bench"]

TOKEN = "bench-token-0123456789"

#: late ticks (% of ticks), tick duration p99 (ms), POST /api/goal client-side latency p99 (ms) at 100 requests/s
TARGETS = {"late_pct": 0.1, "tick_ms_p99": 3.0, "goal_latency_ms_p99": 20.0}


# --------------------------------------------------------------------------------------------- child processes

def _viewers_main(conn, port: int, n: int) -> None:
    """N viser websocket clients; report ("ready", connected) once each has its first frame, then run until
    told "stop" and report ("viewers", [per-viewer stats])."""
    import asyncio

    import msgspec
    import viser
    import websockets
    import zstandard

    # viser's port takes only connections with a one-time door ticket (console/viewer/door.py, as the front
    # door's relay brings): asked for once imported, so none expires while this process starts
    conn.send(("tickets?", n))
    tickets = conn.recv()
    dctx = zstandard.ZstdDecompressor()
    camera = msgspec.msgpack.encode({
        "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.3, -1.3, 2.4], "fov": 1.0,
        "near": 0.01, "far": 1000.0, "image_height": 800, "image_width": 1280, "look_at": [0.3, 0.0, 0.0],
        "up_direction": [0.0, 0.0, 1.0]})

    async def viewer(i, stats, first, stop):
        s = stats[i]
        try:
            async with websockets.connect(f"ws://127.0.0.1:{port}/?door={tickets[i]}", subprotocols=[f"viser-v{viser.__version__}"],
                                          max_size=None, compression=None, open_timeout=20) as ws:
                await ws.send(camera)
                while not stop.is_set():
                    try:
                        frame = await asyncio.wait_for(ws.recv(), 0.5)
                    except TimeoutError:
                        continue
                    now = time.perf_counter()
                    if isinstance(frame, str):
                        continue
                    size = int.from_bytes(frame[0:8], "little")
                    clen = int.from_bytes(frame[8:16], "little")
                    inner = msgspec.msgpack.decode(dctx.decompress(frame[16:16 + clen], max_output_size=size))
                    msgs = inner.get("messages", ())
                    s["frames"] += 1
                    s["bytes"] += len(frame)
                    s["messages"] += len(msgs)
                    if s["t_first"] is None:
                        s["t_first"] = now
                        first[i].set()
                    s["t_last"] = now
        except Exception as e:  # reported, not raised: the bench says a viewer failed
            s["error"] = f"{type(e).__name__}: {e}"
            first[i].set()

    async def main():
        stop = asyncio.Event()
        stats = [{"frames": 0, "bytes": 0, "messages": 0, "t_first": None, "t_last": None, "error": None}
                 for _ in range(n)]
        first = [asyncio.Event() for _ in range(n)]
        tasks = [asyncio.create_task(viewer(i, stats, first, stop)) for i in range(n)]
        await asyncio.wait_for(asyncio.gather(*(f.wait() for f in first)), 30)
        conn.send(("ready", sum(1 for s in stats if s["error"] is None)))
        marks = {}
        loop = asyncio.get_running_loop()
        while True:
            msg = await loop.run_in_executor(None, conn.recv)
            if msg[0] == "mark":  # snapshot the counters at a phase boundary
                marks[msg[1]] = [(s["frames"], s["bytes"], s["messages"], time.perf_counter()) for s in stats]
                conn.send(("marked", msg[1]))
            elif msg[0] == "stop":
                break
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)
        conn.send(("viewers", stats, marks))

    try:
        asyncio.run(main())
    except Exception as e:
        conn.send(("error", f"{type(e).__name__}: {e}"))


def _goals_main(conn, base: str, token: str, rps: float, requests: int) -> None:
    """POST /api/goal `requests` times, open loop: request i starts at t0 + i / rps whether or not earlier ones
    have been answered (keep-alive connections from a pool, so a slow answer does not delay the next request or
    hide its own lateness). Report client-side latencies (s) and statuses."""
    import asyncio

    import httpx

    goals = [{"x": 2.0 + 0.5 * (i % 5), "y": 1.0 + 0.5 * (i % 3), "psi_deg": 5.0 * (i % 7 - 3)} for i in range(35)]
    lat = np.full(requests, np.nan)
    starts = np.full(requests, np.nan)
    codes: dict[int, int] = {}
    late = 0
    pc = time.perf_counter

    async def main():
        nonlocal late
        limits = httpx.Limits(max_connections=32, max_keepalive_connections=32)
        async with httpx.AsyncClient(base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=10,
                                     limits=limits) as c:
            await asyncio.gather(*(c.get("/api/state") for _ in range(4)))  # open connections beforehand
            conn.send(("ready",))
            conn.recv()  # "go"

            async def one(i):
                a = pc()
                starts[i] = a - t0
                try:
                    r = await c.post("/api/goal", json=goals[i % len(goals)])
                    code = r.status_code
                except httpx.HTTPError:
                    code = -1
                lat[i] = pc() - a
                codes[code] = codes.get(code, 0) + 1

            period = 1.0 / rps
            t0 = pc() + 0.05
            tasks = []
            for i in range(requests):
                d = t0 + i * period - pc()
                if d > 0:
                    await asyncio.sleep(d)
                elif d < -period:
                    late += 1  # the client itself fell more than a period behind its schedule
                tasks.append(asyncio.create_task(one(i)))
            await asyncio.gather(*tasks)
            return pc() - t0

    wall = asyncio.run(main())
    conn.send(("goals", lat.tolist(), starts.tolist(), codes, late, wall))


def _probe_main(conn, rate_hz: float) -> None:
    """The machine's own timing noise, without our GIL: a bare loop on absolute deadlines in its own process,
    sleeping as the control loop does, until told to stop. Reports wake-up lateness (ms) of every period."""
    pc = time.perf_counter
    dt = 1.0 / rate_hz
    late = []
    conn.send(("ready",))
    t0 = pc()
    k = 0
    while not conn.poll():
        deadline = t0 + k * dt
        now = pc()
        if now < deadline:
            time.sleep(deadline - now)
        late.append((pc() - deadline) * 1e3)
        k += 1
        if pc() > t0 + (k + 1) * dt:  # re-anchor as the loop does
            t0, k = pc(), 0
    conn.recv()
    conn.send(("probe", late))


# --------------------------------------------------------------------------------------------- the bench

class _TickHarvest:
    """Every tick duration of a phase, read from the loop's own ring of tick times (1000 entries, so read
    well within 1000 ticks)."""

    def __init__(self, loop) -> None:
        self.loop = loop
        self.ring = getattr(loop, "_tick_times", None)
        self.times: list[float] = []
        self._k = loop.k
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, name="bench-harvest", daemon=True)
        self._every = 0.25 * (self.ring.size if self.ring is not None else 1000) / loop.rate_hz

    def start(self) -> _TickHarvest:
        self._th.start()
        return self

    def _take(self) -> None:
        if self.ring is None:
            return
        k = self.loop.k - 1  # tick k's duration is written just after k is counted: stop one short
        size = self.ring.size
        if k < self._k:  # the loop was reset (ResetSim restarts its tick count)
            self._k = k
        if k - self._k > size:
            self._k = k - size
        idx = np.arange(self._k + 1, k + 1) % size
        self.times.extend(self.ring[idx].tolist())
        self._k = k

    def _run(self) -> None:
        while not self._stop.wait(self._every):
            self._take()

    def stop(self) -> np.ndarray:
        self._stop.set()
        self._th.join()
        self._take()
        return np.array(self.times) * 1e3


class _TickCpu:
    """Wraps the loop's `step` (the loop thread calls `self.step()`) to time each tick's CPU time of the loop
    thread beside its wall time: wall minus CPU is time the thread was runnable but not running (waiting for the
    GIL, or for a core)."""

    def __init__(self, loop) -> None:
        self.loop = loop
        self.wall: list[float] = []
        self.cpu: list[float] = []
        inner = loop.step
        pc, tt = time.perf_counter, time.thread_time
        wall, cpu = self.wall, self.cpu

        def step():
            a, b = pc(), tt()
            try:
                return inner()
            finally:
                cpu.append(tt() - b)
                wall.append(pc() - a)

        loop.step = step

    def take(self) -> tuple[np.ndarray, np.ndarray]:
        w, c = np.array(self.wall) * 1e3, np.array(self.cpu) * 1e3
        self.wall.clear()
        self.cpu.clear()
        return w, c


class _ServerTimes:
    """Server-side view of the POST /api/goal requests: time inside the app (ASGI call to last body byte sent)
    and, within it, the command's wait in the loop (submit to the Future's resolution on the loop thread)."""

    def __init__(self, app, loop) -> None:
        self.app, self.loop = app, loop
        self.app_s: list[float] = []
        self.loop_s: list[float] = []
        self.on = False
        inner = loop.submit
        pc = time.perf_counter

        def submit(cmd):
            fut = inner(cmd)
            if self.on:
                t = pc()
                fut.add_done_callback(lambda f: self.loop_s.append(pc() - t))
            return fut

        loop.submit = submit

    async def __call__(self, scope, receive, send):
        if not (self.on and scope["type"] == "http" and scope["path"] == "/api/goal"):
            return await self.app(scope, receive, send)
        t = time.perf_counter()

        async def timed_send(message):
            await send(message)
            if message["type"] == "http.response.body" and not message.get("more_body"):
                self.app_s.append(time.perf_counter() - t)

        return await self.app(scope, receive, timed_send)

    def take(self) -> dict:
        out = {}
        for name, v in (("server_ms", self.app_s), ("loop_wait_ms", self.loop_s)):
            a = np.array(v) * 1e3
            if a.size:
                out.update({f"{name}_p50": float(np.percentile(a, 50)), f"{name}_p99": float(np.percentile(a, 99)),
                            f"{name}_max": float(a.max())})
        return out


def _phase(loop, seconds_or_wait, ctx, tick_cpu: _TickCpu) -> dict:
    import resource

    pconn, child = ctx.Pipe()
    probe = ctx.Process(target=_probe_main, args=(child, loop.rate_hz), daemon=True)
    probe.start()
    _recv(pconn, 60, "probe")
    s0 = loop.snapshot.stats
    cpu0, w0 = time.process_time(), time.perf_counter()
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    load0 = os.getloadavg()
    tick_cpu.take()
    h = _TickHarvest(loop).start()
    seconds_or_wait()
    ms = h.stop()
    wall_ms, cpu_ms = tick_cpu.take()
    s1 = loop.snapshot.stats
    wall = time.perf_counter() - w0
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    pconn.send("stop")
    probe_late = np.array(_recv(pconn, 10, "probe")[1])
    probe.join(5)
    ticks = s1.ticks - s0.ticks
    late = s1.late_ticks - s0.late_ticks
    half = 0.5e3 / loop.rate_hz
    out = {"seconds": wall, "ticks": ticks, "late_ticks": late, "late_pct": 100.0 * late / ticks if ticks else 0.0,
           "loop_stats_p50_ms": s1.tick_ms_p50, "loop_stats_p99_ms": s1.tick_ms_p99,
           "process_cpu_pct": 100.0 * (time.process_time() - cpu0) / wall,
           "involuntary_switches": ru1.ru_nivcsw - ru0.ru_nivcsw,
           "loadavg_1min": [load0[0], os.getloadavg()[0]],
           "probe": {"periods": int(probe_late.size),
                     "late": int((probe_late > half).sum()),
                     "late_pct": 100.0 * float((probe_late > half).mean()) if probe_late.size else 0.0,
                     "wake_ms_p99": float(np.percentile(probe_late, 99)) if probe_late.size else None,
                     "wake_ms_max": float(probe_late.max()) if probe_late.size else None}}
    if ms.size:
        p50, p99, p999 = np.percentile(ms, [50, 99, 99.9])
        out.update(tick_ms_p50=float(p50), tick_ms_p99=float(p99), tick_ms_p999=float(p999),
                   tick_ms_max=float(ms.max()), ticks_timed=int(ms.size),
                   ticks_over_period=int((ms > 1e3 / loop.rate_hz).sum()))
    else:  # no ring to read: the loop's own window
        out.update(tick_ms_p50=s1.tick_ms_p50, tick_ms_p99=s1.tick_ms_p99, tick_ms_p999=None, tick_ms_max=None,
                   ticks_timed=0, ticks_over_period=None)
    if cpu_ms.size:
        out.update(tick_cpu_ms_p50=float(np.percentile(cpu_ms, 50)), tick_cpu_ms_p99=float(np.percentile(cpu_ms, 99)),
                   tick_cpu_ms_max=float(cpu_ms.max()),
                   tick_wait_ms_p99=float(np.percentile(wall_ms - cpu_ms, 99)))
    return out


def scene_available() -> tuple[bool, str]:
    if importlib.util.find_spec("console.viewer.scene") is None:
        return False, "console/viewer/scene.py is not there yet: NO Viser scene, the viewers connect to nothing"
    try:
        from console.viewer.scene import LiveScene  # noqa: F401
    except Exception as e:
        return False, f"console.viewer.scene does not import ({type(e).__name__}: {e}): NO Viser scene, no viewers"
    return True, "Viser scene (console.scene.LiveScene) running"


def run_serve_bench(rate_hz: float = 100.0, viewers: int = 5, duration_s: float = 60.0, goal_rps: float = 100.0,
                    goal_requests: int | None = None, *, scenario: str = "paper-sim",
                    switch_interval_s: float | None = None, progress=None) -> dict:
    """Run the console in this process under `viewers` live viewers for `duration_s` (phase "idle": no
    commands), then POST /api/goal `goal_requests` times at `goal_rps` (phase "goals"; default: as many as
    make the phase as long as the first). `switch_interval_s` sets Python's GIL switch interval for the run
    (`sys.setswitchinterval`; None leaves it, 5 ms by default). Returns the figures (see `format_table`)."""
    import uvicorn

    from console.machine import machine
    from console.server import build
    from engine import load_scenario

    say = progress or (lambda *a: None)
    if goal_requests is None:
        goal_requests = max(1, int(round(goal_rps * duration_s)))
    has_scene, scene_note = scene_available()
    sc = load_scenario(scenario)
    ctx = mp.get_context("spawn")
    res: dict = {"machine": machine(), "rate_hz": rate_hz, "viewers": viewers if has_scene else 0,
                 "viewers_asked": viewers, "duration_s": duration_s, "goal_rps": goal_rps,
                 "goal_requests": goal_requests, "targets": dict(TARGETS),
                 "switch_interval_s": switch_interval_s if switch_interval_s is not None else sys.getswitchinterval()}
    old_switch = sys.getswitchinterval()
    if switch_interval_s is not None:
        sys.setswitchinterval(switch_interval_s)
    with tempfile.TemporaryDirectory(prefix="tugswarm-bench-serve-") as tmp:
        svc = build(sc, rate_hz=rate_hz, host="127.0.0.1", viewer_port=0, recordings_dir=Path(tmp), record=True,
                    viewer=has_scene, token=TOKEN)
        timed = _ServerTimes(svc.app, svc.loop)
        server = uvicorn.Server(uvicorn.Config(timed, host="127.0.0.1", port=0, log_level="warning",
                                               access_log=False))
        th = threading.Thread(target=server.run, name="bench-uvicorn", daemon=True)
        th.start()
        vproc = vconn = None
        try:
            t0 = time.time()
            while not server.started:
                if time.time() - t0 > 20 or not th.is_alive():
                    raise RuntimeError("uvicorn did not start")
                time.sleep(0.01)
            port = server.servers[0].sockets[0].getsockname()[1]
            base = f"http://127.0.0.1:{port}"
            scene = svc.scene
            res["scene"] = {"available": scene is not None, "note": scene_note,
                            "port": getattr(scene, "port", None)}
            say(f"console: {sc.name} at {rate_hz:g} Hz, recording on, API {base}; {scene_note}")
            if scene is not None and viewers > 0:
                vconn, child = ctx.Pipe()
                vproc = ctx.Process(target=_viewers_main, args=(child, scene.port, viewers), daemon=True)
                vproc.start()
                msg = _recv(vconn, 60, "viewers")
                if msg[0] == "tickets?":
                    door = getattr(scene, "door", None)
                    vconn.send([door.issue() if door is not None else "" for _ in range(viewers)])
                    msg = _recv(vconn, 60, "viewers")
                if msg[0] != "ready":
                    raise RuntimeError(f"viewers: {msg}")
                res["viewers_connected"] = msg[1]
                say(f"{msg[1]} of {viewers} viewers connected and receiving")
            else:
                res["viewers_connected"] = 0
            time.sleep(1.0)  # let start-up transients (first frames to every viewer, imports) pass

            def mark(name):
                if vconn is not None:
                    vconn.send(("mark", name))
                    _recv(vconn, 10, "viewers")

            say(f"phase 1: {duration_s:g} s, viewers only")
            mark("idle0")
            tick_cpu = _TickCpu(svc.loop)
            res["idle"] = _phase(svc.loop, lambda: time.sleep(duration_s), ctx, tick_cpu)
            mark("idle1")
            say(f"phase 2: {goal_requests} POST /api/goal at {goal_rps:g}/s")
            gconn, child = ctx.Pipe()
            gproc = ctx.Process(target=_goals_main, args=(child, base, TOKEN, goal_rps, goal_requests), daemon=True)
            gproc.start()
            _recv(gconn, 60, "goal client")  # imported and connected: the phase starts with the first request
            box = {}
            mark("goals0")

            def wait_goals():
                timed.on = True
                gconn.send(("go",))
                box["msg"] = _recv(gconn, goal_requests / goal_rps + 120, "goal client")

            res["goals"] = _phase(svc.loop, wait_goals, ctx, tick_cpu)
            mark("goals1")
            gproc.join(10)
            timed.on = False
            _, lat, starts, codes, behind, wall = box["msg"]
            lat_ms = np.array(lat) * 1e3
            slow = np.array(starts)[lat_ms > 50.0]  # requests slower than 50 ms, grouped into episodes 1 s apart
            episodes = int((np.diff(slow) > 1.0).sum() + 1) if slow.size else 0
            res["goals"].update(timed.take(), slow_requests=int(slow.size), slow_episodes=episodes)
            p50, p99 = np.percentile(lat_ms, [50, 99])
            res["goals"].update(requests=len(lat), ok=int(codes.get(200, 0)), coalesced=int(codes.get(409, 0)),
                                status={str(k): v for k, v in codes.items()},
                                rps_achieved=len(lat) / wall, sent_behind_schedule=behind,
                                latency_ms_p50=float(p50), latency_ms_p99=float(p99),
                                latency_ms_max=float(lat_ms.max()), latency_ms_mean=float(lat_ms.mean()))
            if scene is not None and hasattr(scene, "stats"):
                res["scene"]["stats"] = scene.stats()
            if vconn is not None:
                vconn.send(("stop",))
                msg = _recv(vconn, 30, "viewers")
                if msg[0] == "viewers":
                    _, stats, marks = msg
                    res["viewer_stats"] = _viewer_summary(stats, marks)
            else:
                res["viewer_stats"] = []
        finally:
            if vproc is not None and vproc.is_alive():
                vproc.join(5)
                if vproc.is_alive():
                    vproc.terminate()
            server.should_exit = True
            th.join(10)
            if svc.scene is not None:
                with contextlib.redirect_stdout(io.StringIO()):  # viser says "Server stopped" on stdout
                    svc.scene.stop()
            svc.loop.stop()
            if svc.recorder is not None:
                svc.recorder.close()
            sys.setswitchinterval(old_switch)
    res["verdict"] = _verdict(res)
    return res


def _recv(conn, timeout: float, who: str):
    if not conn.poll(timeout):
        raise RuntimeError(f"{who}: no answer within {timeout:g} s")
    msg = conn.recv()
    if msg[0] == "error":
        raise RuntimeError(f"{who}: {msg[1]}")
    return msg


def _viewer_summary(stats, marks) -> list[dict]:
    out = []
    for i, s in enumerate(stats):
        d = {"frames": s["frames"], "bytes": s["bytes"], "messages": s["messages"], "error": s["error"]}
        for a, b, name in (("idle0", "idle1", "idle"), ("goals0", "goals1", "goals")):
            if a in marks and b in marks:
                f0, b0, m0, t0 = marks[a][i]
                f1, b1, m1, t1 = marks[b][i]
                dt = max(t1 - t0, 1e-9)
                d[f"{name}_fps"] = (f1 - f0) / dt
                d[f"{name}_kbps"] = (b1 - b0) / dt / 1e3
                d[f"{name}_msgs_per_s"] = (m1 - m0) / dt
        out.append(d)
    return out


def _verdict(res: dict) -> dict:
    v = {}
    for phase in ("idle", "goals"):
        p = res.get(phase)
        if p is None:
            continue
        v[f"{phase}_late_pct"] = p["late_pct"] <= TARGETS["late_pct"]
        v[f"{phase}_tick_ms_p99"] = p["tick_ms_p99"] <= TARGETS["tick_ms_p99"]
    if "goals" in res and "latency_ms_p99" in res["goals"]:
        v["goal_latency_ms_p99"] = res["goals"]["latency_ms_p99"] <= TARGETS["goal_latency_ms_p99"]
    return v


def format_table(res: dict) -> str:
    def ok(key):
        return "ok" if res["verdict"].get(key) else "MISSED"

    lines = [f"machine: {res['machine']}; GIL switch interval {res['switch_interval_s'] * 1e3:g} ms",
             f"console: loop at {res['rate_hz']:g} Hz with recording, REST API (uvicorn), "
             + (f"Viser scene with {res['viewers_connected']} of {res['viewers_asked']} viewers connected"
                if res["scene"]["available"] else f"NO SCENE: {res['scene']['note']}")]
    idle, goals = res["idle"], res["goals"]
    w = 34
    head1 = f"phase 1: {res['viewers_connected']} viewers"
    lines.append(f"{'':{w}} {head1:>18} {'phase 2: + goals':>18}   target")
    lines.append(f"{'duration (s)':{w}} {idle['seconds']:18.1f} {goals['seconds']:18.1f}")
    lines.append(f"{'ticks':{w}} {idle['ticks']:18d} {goals['ticks']:18d}")
    lines.append(f"{'late ticks':{w}} {idle['late_ticks']:18d} {goals['late_ticks']:18d}")
    lines.append(f"{'late ticks (%)':{w}} {idle['late_pct']:18.3f} {goals['late_pct']:18.3f}   <= "
                 f"{TARGETS['late_pct']:g}   {ok('idle_late_pct')} / {ok('goals_late_pct')}")
    lines.append(f"{'tick p50 (ms)':{w}} {idle['tick_ms_p50']:18.3f} {goals['tick_ms_p50']:18.3f}")
    lines.append(f"{'tick p99 (ms)':{w}} {idle['tick_ms_p99']:18.3f} {goals['tick_ms_p99']:18.3f}   <= "
                 f"{TARGETS['tick_ms_p99']:g}     {ok('idle_tick_ms_p99')} / {ok('goals_tick_ms_p99')}")
    if idle.get("tick_ms_max") is not None:
        lines.append(f"{'tick p99.9 / max (ms)':{w}} {idle['tick_ms_p999']:9.2f} /{idle['tick_ms_max']:7.2f} "
                     f"{goals['tick_ms_p999']:9.2f} /{goals['tick_ms_max']:7.2f}")
        lines.append(f"{'ticks longer than a period':{w}} {idle['ticks_over_period']:18d} "
                     f"{goals['ticks_over_period']:18d}")
    lines.append(f"{'loop stats p50/p99, last 1000 (ms)':{w}} {idle['loop_stats_p50_ms']:8.3f} /{idle['loop_stats_p99_ms']:7.3f}"
                 f"  {goals['loop_stats_p50_ms']:8.3f} /{goals['loop_stats_p99_ms']:7.3f}")
    if idle.get("tick_cpu_ms_p99") is not None:
        lines.append(f"{'tick CPU p50 / p99 (ms)':{w}} {idle['tick_cpu_ms_p50']:9.3f} /{idle['tick_cpu_ms_p99']:7.3f} "
                     f"{goals['tick_cpu_ms_p50']:9.3f} /{goals['tick_cpu_ms_p99']:7.3f}")
        lines.append(f"{'tick waiting, wall - CPU, p99 (ms)':{w}} {idle['tick_wait_ms_p99']:18.3f} "
                     f"{goals['tick_wait_ms_p99']:18.3f}")
    lines.append(f"{'console process CPU (% of 1 core)':{w}} {idle['process_cpu_pct']:18.0f} "
                 f"{goals['process_cpu_pct']:18.0f}")
    lines.append(f"{'involuntary context switches':{w}} {idle['involuntary_switches']:18d} "
                 f"{goals['involuntary_switches']:18d}")
    lines.append(f"{'machine load (1-min avg, start-end)':{w}} {idle['loadavg_1min'][0]:11.2f} -{idle['loadavg_1min'][1]:5.2f}"
                 f" {goals['loadavg_1min'][0]:11.2f} -{goals['loadavg_1min'][1]:5.2f}")
    pi, pg = idle["probe"], goals["probe"]
    lines.append(f"{'bare timer, other process: late %':{w}} {pi['late_pct']:18.3f} {pg['late_pct']:18.3f}"
                 f"   (the machine's own noise)")
    lines.append(f"{'  its wake-up p99 / max (ms)':{w}} {pi['wake_ms_p99']:9.2f} /{pi['wake_ms_max']:7.2f} "
                 f"{pg['wake_ms_p99']:9.2f} /{pg['wake_ms_max']:7.2f}")
    lines.append(f"POST /api/goal: {goals['requests']} at {res['goal_rps']:g}/s (achieved {goals['rps_achieved']:.1f}/s, "
                 f"{goals['ok']} x 200, status {goals['status']}, {goals['sent_behind_schedule']} started late)")
    lines.append(f"  client latency p50 {goals['latency_ms_p50']:.2f} ms, p99 {goals['latency_ms_p99']:.2f} ms "
                 f"(<= {TARGETS['goal_latency_ms_p99']:g}: {ok('goal_latency_ms_p99')}), max "
                 f"{goals['latency_ms_max']:.2f} ms")
    if "server_ms_p99" in goals:
        lines.append(f"  in the server: p50 {goals['server_ms_p50']:.2f} ms, p99 {goals['server_ms_p99']:.2f} ms, max "
                     f"{goals['server_ms_max']:.2f} ms; of which waiting for the loop's next tick: p50 "
                     f"{goals['loop_wait_ms_p50']:.2f} ms, p99 {goals['loop_wait_ms_p99']:.2f} ms, max "
                     f"{goals['loop_wait_ms_max']:.2f} ms")
    lines.append(f"  requests over 50 ms: {goals['slow_requests']}, in {goals['slow_episodes']} episode(s)")
    vs = res.get("viewer_stats") or []
    if vs:
        fps = [v.get("idle_fps", 0.0) for v in vs]
        kbps = [v.get("idle_kbps", 0.0) for v in vs]
        errs = [v["error"] for v in vs if v["error"]]
        lines.append(f"viewers: {len(vs)} receiving {min(fps):.1f}-{max(fps):.1f} frames/s, "
                     f"{min(kbps):.1f}-{max(kbps):.1f} kB/s each in phase 1" + (f"; errors: {errs}" if errs else ""))
    st = res["scene"].get("stats")
    if st and st.get("updates"):
        lines.append(f"scene updates: {st['updates']} (last 2000) p50 {st['update_us_p50'] / 1e3:.2f} ms, "
                     f"p99 {st['update_us_p99'] / 1e3:.2f} ms, {st['handles_per_update']:.1f} handles each")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.serve",
                                description="The live console (loop, REST API, Viser scene) under N viewers and "
                                            "a paced stream of POST /api/goal; prints a table.")
    p.add_argument("--viewers", type=int, default=5, help="websocket viewers of the Viser scene (default 5)")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="seconds of each phase (default 60)")
    p.add_argument("--rate", type=float, default=100.0, metavar="HZ", help="control loop rate (default 100)")
    p.add_argument("--goal-rps", type=float, default=100.0, help="POST /api/goal per second (default 100)")
    p.add_argument("--goal-requests", type=int, default=None,
                   help="POSTs in phase 2 (default: goal-rps x duration)")
    p.add_argument("--switch-interval", type=float, default=None, metavar="S",
                   help="Python's GIL switch interval for the run (default: leave it, 0.005)")
    p.add_argument("--json", action="store_true", help="print the result as JSON instead of the table")
    a = p.parse_args(argv)
    bad = [m for m, ok in (("--viewers must be >= 0", a.viewers >= 0),
                           ("--duration must be a positive number", math.isfinite(a.duration) and a.duration > 0),
                           ("--rate must be between 1 and 200", 1 <= a.rate <= 200),
                           ("--goal-rps must be positive", math.isfinite(a.goal_rps) and a.goal_rps > 0),
                           ("--goal-requests must be >= 1", a.goal_requests is None or a.goal_requests >= 1),
                           ("--switch-interval must be positive",
                            a.switch_interval is None or (math.isfinite(a.switch_interval) and a.switch_interval > 0)))
           if not ok]
    if bad:
        print(f"bench_serve: error: {bad[0]}", file=sys.stderr)
        return 2
    res = run_serve_bench(rate_hz=a.rate, viewers=a.viewers, duration_s=a.duration, goal_rps=a.goal_rps,
                          goal_requests=a.goal_requests, switch_interval_s=a.switch_interval,
                          progress=None if a.json else (lambda *m: print(*m, file=sys.stderr, flush=True)))
    print(json.dumps(res) if a.json else format_table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
