"""The live link layer's benchmark: N tugs (default 32) streaming setpoints at R Hz (default 20) to tugsim over
loopback UDP, one endpoint per tug, the GCS heartbeat going out and every tug's 5 Hz heartbeat coming back; or
(`--transport serial`) over serial radios: pseudo-terminals that tugsim makes (`pty:PATH`) and the console opens
through pyserial (`serial:PATH:921600`), one radio shared by every tug (`--radios shared`, told apart by system
id) or one per tug (`--radios own`).

Measured side by side in one run:
  * the console side's CPU: this process's CPU time over the window (the setpoint sender thread plus the link's
    I/O thread: decoding heartbeats, keeping link state, sending GCS heartbeats), as a share of one core;
  * setpoint-to-tug latency: SET_ACTUATOR_CONTROL_TARGET carries the sender's CLOCK_MONOTONIC in time_usec (taken
    once per batch, before the first of the N tugs' setpoints is packed), and tugsim takes the kernel's receive
    stamp of each datagram (SO_TIMESTAMPNS) on the tug's socket: the console's packing, signing and sending plus
    the loopback hop. Over serial there is no kernel stamp: the time is when tugsim read the bytes off the pty
    (so it includes tugsim's own scheduling). Also reported: the time to tugsim's Python handler, which adds the
    simulator's own scheduling (a tug's firmware would not have it);
  * tugsim's own CPU, for scale (it is the fleet, not the console).

    python -m benchmarks.link [--tugs 32] [--rate 20] [--seconds 10] [--signing] [--transport udp|serial]
                                 [--radios shared|own] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import threading
import time
from pathlib import Path

# The fleet simulator's harness is a test helper (tests/live_harness.py), not part of the product.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

__all__ = ["main", "run_bench_link"]


def _ring(n: int) -> list[dict]:
    """n tugs around the tank hull, pushing along the inward normals (force closure for n >= 8)."""
    return [{"theta_deg": round(360.0 * i / n + 3.0, 3)} for i in range(n)]


def _thread_cpu(tid: int) -> float:
    import os
    with open(f"/proc/self/task/{tid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")


def run_bench_link(tugs: int = 32, rate_hz: float = 20.0, seconds: float = 10.0, signing: bool = False,
                   progress: bool = False, transport: str = "udp", radios: str = "shared") -> dict:
    from live_harness import Tugsim, wait_until, write_fleet  # tests/ (put on the path below)

    from console.live.fleet import load_fleet
    from console.live.link import FleetLink

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        key = None
        if signing:
            key = tmp / "k.key"
            key.write_text("7e" * 32)
        rad = None
        if transport == "serial":
            rad = ({str(tmp / "radio"): list(range(tugs))} if radios == "shared" else
                   {str(tmp / f"radio{i}"): [i] for i in range(tugs)})
            if key is None:
                key = tmp / "k.key"   # a radio link is signed (an unsigned one needs allow_unsigned)
                key.write_text("7e" * 32)
                signing = True
        f = write_fleet(tmp / "fleet.toml", layout=_ring(tugs), key_file=key, radios=rad, baud=921600,
                        console={"setpoint_hz": float(min(50.0, max(10.0, rate_hz)))})
        fleet = load_fleet(f["path"])
        with Tugsim(f["path"]) as ts:
            link = FleetLink(fleet).start()
            try:
                wait_until(lambda: all(s.link == "OK" for s in link.status()), 10, what="every link OK")
                res = link.arm().result(10)["tugs"]
                assert all(r["result"] == "ACCEPTED" for r in res), res
                u = [1.0 + 0.5 * math.sin(i) for i in range(tugs)]
                stop = threading.Event()
                sent = [0]
                batch_ms: list[float] = []   # send_setpoints: stamp -> the last tug's frame handed to the kernel

                def driver():
                    period = 1.0 / rate_hz
                    t0 = time.monotonic()
                    k = 0
                    while not stop.is_set():
                        a = time.perf_counter()
                        link.send_setpoints(u, force=True)
                        if measuring.is_set():
                            batch_ms.append((time.perf_counter() - a) * 1e3)
                        sent[0] += 1
                        k += 1
                        delay = t0 + k * period - time.monotonic()
                        if delay > 0:
                            time.sleep(delay)

                measuring = threading.Event()
                th = threading.Thread(target=driver, name="setpoints", daemon=True)
                th.start()
                time.sleep(1.0)  # warm up
                ts.get("/latency?reset=1")
                io_tid = link._thread.native_id
                drv_tid = th.native_id
                c0, w0, s0 = time.process_time(), time.monotonic(), ts.cpu_seconds()
                io0, drv0 = _thread_cpu(io_tid), _thread_cpu(drv_tid)
                n0 = sent[0]
                measuring.set()
                if progress:
                    print(f"bench-link: {tugs} tugs at {rate_hz:g} Hz for {seconds:g} s ...", file=sys.stderr)
                time.sleep(seconds)
                c1, w1, s1 = time.process_time(), time.monotonic(), ts.cpu_seconds()
                io1, drv1 = _thread_cpu(io_tid), _thread_cpu(drv_tid)
                n1 = sent[0]
                measuring.clear()
                lat = ts.get("/latency")
                stop.set()
                th.join(2)
                st = link.status()
                stats = link.stats()
            finally:
                link.close()
    wall = w1 - w0
    out = {
        "tugs": tugs, "rate_hz": rate_hz, "seconds": round(wall, 3), "signing": signing,
        "transport": transport if transport == "udp" else f"serial ({radios} radio{'s' if radios == 'own' else ''})",
        "setpoints_per_s": round((n1 - n0) * tugs / wall, 1),
        "console_cpu_percent_of_one_core": round(100.0 * (c1 - c0) / wall, 2),
        "io_thread_cpu_percent": round(100.0 * (io1 - io0) / wall, 2),
        "sender_thread_cpu_percent": round(100.0 * (drv1 - drv0) / wall, 2),
        "latency_ms": {k: (round(v, 3) if isinstance(v, float) else v) for k, v in lat.items()
                       if k != "p99_ms_per_tug"},
        "to_wire_ms": _pct(batch_ms),
        "load_average": list(__import__("os").getloadavg()),
        "machine": _machine(),
        "tugsim_cpu_percent": round(100.0 * (s1 - s0) / wall, 2),
        "links_ok": sum(s.link == "OK" for s in st),
        "packet_loss_max": max(s.packet_loss for s in st),
        "tx_packets": stats["packets"]["tx_packets"], "rx_packets": stats["packets"]["rx_packets"],
    }
    out["pass"] = {"cpu <= 10 %": out["console_cpu_percent_of_one_core"] <= 10.0,
                   "latency p99 <= 5 ms": lat.get("p99_ms", math.inf) <= 5.0}
    return out


def _pct(v) -> dict:
    import numpy as np
    if not v:
        return {"n": 0}
    a = np.asarray(v)
    return {"n": int(a.size), "p50_ms": round(float(np.percentile(a, 50)), 3),
            "p99_ms": round(float(np.percentile(a, 99)), 3), "max_ms": round(float(a.max()), 3)}


def _machine() -> dict:
    import os
    model = "?"
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), "?")
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": model}


def _print(r: dict) -> None:
    lat = r["latency_ms"]
    m = r["machine"]
    print(f"link layer: {r['tugs']} tugs over {r['transport']}, setpoints at {r['rate_hz']:g} Hz each "
          f"({r['setpoints_per_s']:.0f}/s), {r['seconds']:.1f} s, signing {'on' if r['signing'] else 'off'}; "
          f"{m['nproc']} x {m['cpu']}")
    print(f"  console CPU            {r['console_cpu_percent_of_one_core']:6.2f} % of one core "
          f"(I/O thread {r['io_thread_cpu_percent']:.2f} %, sender {r['sender_thread_cpu_percent']:.2f} %)   "
          f"{'PASS' if r['pass']['cpu <= 10 %'] else 'FAIL'} (<= 10 %)")
    nan = float("nan")
    where = "tug socket " if r["transport"] == "udp" else "tugsim read"
    print(f"  setpoint -> {where} p50 {lat.get('p50_ms', nan):.3f} ms  p99 {lat.get('p99_ms', nan):.3f} ms"
          f"  max {lat.get('max_ms', nan):.3f} ms  (n = {lat.get('n', 0)})   "
          f"{'PASS' if r['pass']['latency p99 <= 5 ms'] else 'FAIL'} (p99 <= 5 ms)")
    w = r["to_wire_ms"]
    print(f"  setpoint -> wire (console side: stamp to the last of the {r['tugs']} frames written) "
          f"p50 {w.get('p50_ms', nan):.3f} ms  p99 {w.get('p99_ms', nan):.3f} ms  max {w.get('max_ms', nan):.3f} ms")
    print(f"  setpoint -> tugsim's handler p50 {lat.get('handler_p50_ms', nan):.3f} ms  "
          f"p99 {lat.get('handler_p99_ms', nan):.3f} ms  max {lat.get('handler_max_ms', nan):.3f} ms")
    print(f"  tugsim CPU             {r['tugsim_cpu_percent']:6.2f} % (the simulated fleet, for scale)")
    print(f"  links OK {r['links_ok']}/{r['tugs']}, worst packet loss {r['packet_loss_max']:.3f}; "
          f"machine load average {r['load_average'][0]:.2f} (other work on the machine shows in the tails)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.link", description=__doc__.split("\n\n")[0])
    p.add_argument("--tugs", type=int, default=32)
    p.add_argument("--rate", type=float, default=20.0, help="setpoints per tug per second")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--signing", action="store_true", help="MAVLink 2 signing on every link")
    p.add_argument("--transport", choices=("udp", "serial"), default="udp",
                   help="loopback UDP (one endpoint per tug) or serial radios (ptys through pyserial)")
    p.add_argument("--radios", choices=("shared", "own"), default="shared",
                   help="serial: one radio for every tug, or one per tug")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    if not (8 <= a.tugs <= 256 and 1 <= a.rate <= 200 and 0.5 <= a.seconds <= 600):
        print("bench_link: error: --tugs 8-256, --rate 1-200, --seconds 0.5-600", file=sys.stderr)
        return 2
    r = run_bench_link(a.tugs, a.rate, a.seconds, a.signing, progress=not a.json, transport=a.transport,
                       radios=a.radios)
    if a.json:
        print(json.dumps(r))
    else:
        _print(r)
    return 0 if all(r["pass"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
