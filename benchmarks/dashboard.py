"""`python -m benchmarks.dashboard` (`./dev bench dashboard`): what an open dashboard costs the operator's
computer, with the state streaming at its 10 Hz. Reports, never asserts.

A `tugswarm serve --no-viewer --no-record` is started here and Debian's chromium (headless, `--disable-gpu`) opens
the dashboard, signed in. Over `--seconds` (default 10), twice: with the barge at rest, then running to a goal 30 m
away, it reads

* `renderer` and `GPU process`: the CPU of chromium's renderer processes and of its GPU process (where a machine
  without a GPU composites), in cores (CPU seconds per second, from /proc);
* `main thread`: the page's own busy time (Chrome's Performance.getMetrics: TaskDuration), with its script,
  layout and style parts, and `layouts/s`.

To compare two trees, run each one's copy alternately (the figures move with the machine's load).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from benchmarks.startup import TOKEN, serving
from benchmarks.viewer_frame import ARGS, CHROMIUM, chromium_cpu

METRICS = ("TaskDuration", "ScriptDuration", "LayoutDuration", "RecalcStyleDuration", "LayoutCount")


def measure(url: str, seconds: float) -> list[dict]:
    import httpx
    from playwright.sync_api import sync_playwright

    h = {"Authorization": f"Bearer {TOKEN}"}
    rows = []
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            ctx = b.new_context(viewport={"width": 1280, "height": 800})
            pg = ctx.new_page()
            pg.goto(url + "/")
            pg.wait_for_selector("#conn.ok", timeout=60_000)
            pg.fill("#token", TOKEN)
            pg.click("#signin button[type=submit]")
            pg.wait_for_selector("#signin-state.yes", timeout=60_000)
            cdp = ctx.new_cdp_session(pg)
            cdp.send("Performance.enable")
            for case in ("at rest", "moving"):
                if case == "moving":
                    httpx.post(url + "/api/goal", json={"x": 30.0, "y": 0.0}, headers=h).raise_for_status()
                time.sleep(2.0)
                m0 = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
                c0, w0 = chromium_cpu(), time.perf_counter()
                time.sleep(seconds)
                c1, w = chromium_cpu(), time.perf_counter() - w0
                m1 = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
                d = {k: (m1.get(k, 0.0) - m0.get(k, 0.0)) / w for k in METRICS}
                rows.append({"case": case, "renderer_cores": (c1.get("renderer", 0) - c0.get("renderer", 0)) / w,
                             "gpu_cores": (c1.get("gpu", 0) - c0.get("gpu", 0)) / w,
                             "main_thread_cores": d["TaskDuration"], "script_cores": d["ScriptDuration"],
                             "layout_cores": d["LayoutDuration"], "style_cores": d["RecalcStyleDuration"],
                             "layouts_per_s": d["LayoutCount"]})
        finally:
            b.close()
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.dashboard", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="the span each case is measured over (default 10)")
    ap.add_argument("--repeat", type=int, default=1, help="measurements, each in a fresh browser (default 1)")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    a = ap.parse_args(argv)
    if not os.access(CHROMIUM, os.X_OK):
        raise SystemExit(f"benchmarks.dashboard needs Chromium at {CHROMIUM} (or $TUGSWARM_CHROMIUM)")
    from console.machine import machine

    rows = []
    with serving() as url:
        for _ in range(a.repeat):
            rows += measure(url, a.seconds)
    if a.json:
        print(json.dumps({"machine": machine(), "rows": rows}, indent=1))
        return
    print(machine())
    print(f"{'case':>8s} {'renderer':>9s} {'GPU process':>12s} {'main thread':>12s} {'script':>7s} {'layout':>7s} "
          f"{'style':>6s} {'layouts/s':>10s}   (cores, i.e. CPU seconds per second)")
    for r in rows:
        print(f"{r['case']:>8s} {r['renderer_cores']:9.3f} {r['gpu_cores']:12.3f} {r['main_thread_cores']:12.3f} "
              f"{r['script_cores']:7.3f} {r['layout_cores']:7.3f} {r['style_cores']:6.3f} {r['layouts_per_s']:10.1f}")


if __name__ == "__main__":
    sys.exit(main())
