"""The junk flood at the tracker port (a part of `python -m benchmarks.live_safety`; also `python -m
benchmarks.live_flood`).

A stranger (its own process, its own UDP socket) sends unsigned ODOMETRY packets of another system id at the
console's tracker port at `rate` datagrams/s (paced in 1 ms bursts) for `seconds`, while tugsim's tracker streams
at 50 Hz. Measured in the console's process: the tracker's pose age every 10 ms (the loop's snapshot,
`live.tracker.age_s`), the "no fresh pose" alarms raised, the datagrams the console dropped unread by source
(`unknown_source`) and parsed, and the link's I/O thread CPU per junk datagram.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

__all__ = ["FLOODER", "Flooder", "print_flood", "run_flood", "watch_tracker"]

#: The stranger: argv port rate seconds; prints the datagrams it sent.
FLOODER = r"""
import os, socket, sys, time
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as M
port, rate, seconds = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
mav = M.MAVLink(None, 77, 1)
nan21 = [float("nan")] + [0.0] * 20
pkts = [M.MAVLink_odometry_message(i, 1, 12, 5.0, 5.0, 0.0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21, 0, 0,
                                   100).pack(mav) for i in range(64)]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
dst = ("127.0.0.1", port)
print("ready", flush=True)
sys.stdin.readline()
t0 = time.monotonic()
sent = 0
k = 0
while True:
    now = time.monotonic()
    if now - t0 >= seconds:
        break
    due = int((now - t0) * rate)
    while sent < due:
        try:
            s.sendto(pkts[k & 63], dst)
        except OSError:
            pass
        sent += 1
        k += 1
    time.sleep(0.0005)
print(sent, flush=True)
"""


class Flooder:
    """The stranger's process: `start()` begins the flood, `wait()` returns the datagrams sent."""

    def __init__(self, port: int, rate: float, seconds: float):
        self.proc = subprocess.Popen([sys.executable, "-c", FLOODER, str(port), str(rate), str(seconds)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None and self.proc.stdout.readline().strip() == "ready"

    def start(self) -> float:
        assert self.proc.stdin is not None
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()
        return time.monotonic()

    def wait(self, timeout: float = 60.0) -> int:
        out, _ = self.proc.communicate(timeout=timeout)
        return int(out.strip().splitlines()[-1])

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


def watch_tracker(loop, stop: threading.Event, every: float = 0.01) -> list[tuple[float, float | None, bool]]:
    """(monotonic time, tracker age s, tracker ok) from the loop's snapshots every `every` s until `stop`."""
    out = []
    while not stop.is_set():
        s = loop.snapshot
        lv = s.live if s is not None else None
        tr = (lv or {}).get("tracker") or {}
        out.append((time.monotonic(), tr.get("age_s"), bool((lv or {}).get("tracker_ok", False))))
        time.sleep(every)
    return out


def _io_cpu(link) -> float:
    th = link._thread
    tid = getattr(th, "native_id", None)
    with open(f"/proc/self/task/{tid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")


def flood_once(svc, c, port: int, rate: float, seconds: float) -> dict:
    """One flood against a running live console; the figures."""
    from live_harness import wait_until
    loop, link = svc.loop, svc.loop.plant.link
    url = link.fleet.tracker.endpoint
    ep = link.endpoints[url]
    wait_until(lambda: loop.snapshot.live is not None and loop.snapshot.live.get("tracker_ok"), 10,
               what="tracker fresh")
    alarms_before = sum(1 for e in loop.snapshot.events if "no fresh pose" in e["message"])
    f = Flooder(port, rate, seconds)
    try:
        st0 = dict(ep.stats)
        cpu0 = _io_cpu(link)
        stop = threading.Event()
        rows: list = []
        th = threading.Thread(target=lambda: rows.extend(watch_tracker(loop, stop)), daemon=True)
        t0 = f.start()
        th.start()
        sent = f.wait(seconds + 60)
        t1 = time.monotonic()
        stop.set()
        th.join(5)
        cpu1 = _io_cpu(link)
        st1 = dict(ep.stats)
    finally:
        f.kill()
    ages = [a for (_t, a, _ok) in rows if a is not None]
    events = [e for e in loop.snapshot.events if "no fresh pose" in e["message"]]
    unknown = st1["unknown_source"] - st0["unknown_source"]
    parsed = (st1["rx_packets"] - st0["rx_packets"])
    cpu = cpu1 - cpu0
    return {"rate": rate, "seconds": round(t1 - t0, 3), "sent": sent, "samples": len(rows),
            "age_max_s": max(ages) if ages else None, "age_p99_s": sorted(ages)[int(0.99 * (len(ages) - 1))]
            if ages else None, "not_ok_samples": sum(1 for r in rows if not r[2]),
            "no_fresh_pose_events": len(events) - alarms_before, "unknown_source": unknown,
            "rx_parsed": parsed, "bad_crc": st1["bad_crc"] - st0["bad_crc"],
            "read_share": unknown / sent if sent else 0.0,
            "io_cpu_s": round(cpu, 3), "io_us_per_junk": round(cpu / unknown * 1e6, 2) if unknown else None,
            "live_dropped": dict(c.get("/api/state").json()["live"]["dropped"]),
            "locked_to": None if getattr(ep, "locked", None) is None else f"{ep.locked[0]}:{ep.locked[1]}"}


def run_flood(rate: float = 100_000.0, seconds: float = 10.0, progress: bool = False) -> dict:
    from live_harness import TANK6, Tugsim, arm_all, running_live_console, wait_until, write_fleet
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        fl = write_fleet(tmp / "fleet.toml", layout=TANK6)
        with Tugsim(fl["path"]) as ts, running_live_console(fl["path"], tmp) as (svc, c, _base):
            del ts
            wait_until(lambda: (s := c.get("/api/state").json())["live"] is not None and s["live"]["tracker_ok"]
                       and all(t["link"] == "OK" for t in s["tugs"]), 10, what="links and tracker up")
            arm_all(c)
            if progress:
                print(f"  flooding the tracker port with {rate:.0f} junk datagrams/s for {seconds:g} s ...",
                      file=sys.stderr)
            r = flood_once(svc, c, fl["ports"]["tracker"], rate, seconds)
    return {"part": "flood", **r}


def print_flood(r: dict) -> None:
    print(f"junk flood at the tracker port: {r['sent']} datagrams in {r['seconds']:.1f} s "
          f"({r['sent'] / max(r['seconds'], 1e-9):.0f}/s asked {r['rate']:.0f}/s)")
    print(f"  tracker pose age: max {r['age_max_s'] * 1e3:.1f} ms, p99 {r['age_p99_s'] * 1e3:.1f} ms over "
          f"{r['samples']} samples; not fresh in {r['not_ok_samples']}; 'no fresh pose' alarms: "
          f"{r['no_fresh_pose_events']}")
    if r.get("locked_to"):
        print(f"  the tracker's socket is connected to the tracker ({r['locked_to']}): the kernel dropped every junk "
              f"datagram before it was queued; the console read {r['unknown_source']} of them and parsed "
              f"{r['rx_parsed']} datagrams in all (the tracker's own)")
    else:
        print(f"  console read {r['unknown_source']} junk datagrams ({100 * r['read_share']:.0f} % of those sent; "
              f"the kernel dropped the rest when the socket buffer was full), dropped unread by source; parsed "
              f"{r['rx_parsed']} in all (the tracker's own and at most 200/s of strangers')")
    us = r["io_us_per_junk"]
    print(f"  link I/O thread CPU {r['io_cpu_s']:.2f} s" + (f": {us:.2f} us per junk datagram (everything the "
          f"thread did, divided by the junk it read)" if us is not None else " (no junk read)"))

if __name__ == "__main__":
    import json
    res = run_flood(float(sys.argv[1]) if len(sys.argv) > 1 else 100_000.0,
                    float(sys.argv[2]) if len(sys.argv) > 2 else 10.0, progress=True)
    print(json.dumps(res) if "--json" in sys.argv else "", end="")
    print_flood(res)
