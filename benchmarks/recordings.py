"""Benchmark for recordings: write a one-hour 100 Hz recording, open it, seek to random times, and report on it.

    python -m benchmarks.recordings [--hours 1] [--rate 100]

Targets (issue: recordings): seek to any time within 100 ms; `report` within 30 s.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from console.recording import Recorder, Recording
from console.recording.report import write_report

__all__ = ["make_long_recording", "run_recordings_bench"]


def make_long_recording(path: Path, seconds: float, rate_hz: float, n_tugs: int = 6) -> int:
    """A synthetic but realistic recording (smooth pose, thrusts) of `seconds` at `rate_hz`; returns ticks."""
    from engine import load_scenario

    sc = load_scenario("paper-sim")
    k = int(seconds * rate_hz)
    rec = Recorder(path, sc.to_dict() | {"rate_hz": rate_hz})
    block = 2000
    rng = np.random.default_rng(0)
    for a in range(0, k, block):
        b = min(k, a + block)
        t = np.arange(a, b) / rate_hz
        pose = np.column_stack([0.01 * t, 5 * np.sin(t / 300), 0.1 * np.sin(t / 100)])
        th = np.abs(rng.normal(5, 3, (b - a, n_tugs)))
        z3 = np.zeros((b - a, 3))
        rec.control_block(t, pose, pose, z3, z3 + 1.0, z3 + 1.0, th, [*z3, 4, 10, 1])
        if a % (block * 50) == 0:
            rec.event(float(t[0]), f"marker at {t[0]:.0f} s", kind="info")
    rec.close()
    return k


def run_recordings_bench(hours: float = 1.0, rate_hz: float = 100.0, seeks: int = 20, keep: Path | None = None) -> dict:
    with tempfile.TemporaryDirectory() as d:
        p = (keep or Path(d)) / "long.mcap"
        t0 = time.perf_counter()
        ticks = make_long_recording(p, hours * 3600, rate_hz)
        t_write = time.perf_counter() - t0
        t0 = time.perf_counter()
        Recording.open(p)  # timed: the first open reads the summary and index
        t_open = time.perf_counter() - t0
        rng = np.random.default_rng(1)
        seek_ms = []
        for _ in range(seeks):
            ts = float(rng.uniform(0, hours * 3600 - 1))
            t0 = time.perf_counter()
            r2 = Recording.open(p)  # a cold open each time: what a viewer scrubbing to t pays
            msgs = list(r2.messages("/control", ts, ts + 0.05))
            seek_ms.append((time.perf_counter() - t0) * 1e3)
            assert msgs and abs(msgs[0][0] - ts) < 0.02
        t0 = time.perf_counter()
        write_report(p, Path(d) / "report")
        t_report = time.perf_counter() - t0
        size = p.stat().st_size
    return {"ticks": ticks, "file_mb": size / 1e6, "write_s": t_write, "open_s": t_open,
            "seek_ms_median": float(np.median(seek_ms)), "seek_ms_max": float(np.max(seek_ms)),
            "report_s": t_report}


def main(argv=None) -> int:
    from console.machine import machine

    ap = argparse.ArgumentParser(prog="python -m benchmarks.recordings", description=__doc__.split("\n")[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=100.0)
    a = ap.parse_args(argv)
    r = run_recordings_bench(a.hours, a.rate)
    print(f"machine: {machine()}")
    print(f"recording: {r['ticks']} ticks ({a.hours:g} h at {a.rate:g} Hz), {r['file_mb']:.1f} MB, written in {r['write_s']:.1f} s")
    print(f"open (summary) {r['open_s'] * 1e3:.1f} ms; open + seek to a random t: median {r['seek_ms_median']:.1f} ms, "
          f"max {r['seek_ms_max']:.1f} ms (target <= 100 ms)")
    print(f"report: {r['report_s']:.1f} s (target <= 30 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
