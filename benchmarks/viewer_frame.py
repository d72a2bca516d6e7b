"""`python -m benchmarks.viewer_frame`: what the 3D viewer costs a browser without a GPU (software WebGL, the
machines of the test suite and of operators on a plain laptop or a VM). Reports, never asserts.

A `tugswarm serve --no-record` is started here and Debian's chromium (headless, `--disable-gpu`: SwiftShader) opens
its standalone viewer with a viewer pass, as the dashboard does. Figures, per viewport:

* `open`: from `goto` to viser's client connected; `first frame`: the first two animation frames after it (the
  environment map, when there was one, was built here: 10 s);
* `frames/s moving`: animation frames in 5 s while the barge runs to a goal 30 m away (every scene update asks
  for frames, so this is the rate the operator sees);
* `GPU process cores`: CPU time of chromium's GPU process (where SwiftShader draws) over 10 s of that, per second.

With `--dpr X` the viewer is opened at viser's fixed pixel ratio X (`?fixedDpr=X`): a lower ratio draws more frames
per second while the scene moves, not fewer cores (measured 2026-12-25 at 1280 x 800: about 6, 10 and 12 frames/s at
1, 0.75 and 0.5, the GPU process at 1.4-1.6 cores each).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from benchmarks.startup import TOKEN, serving

CHROMIUM = os.environ.get("TUGSWARM_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking"]
TWO_FRAMES = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"
COUNT_FRAMES = ("(ms) => new Promise(r => { let n = 0; const t0 = performance.now(); const f = () => { n++; "
                "if (performance.now() - t0 < ms) requestAnimationFrame(f); else r(n); }; requestAnimationFrame(f); })")


def chromium_cpu() -> dict[str, float]:
    """CPU seconds so far of chromium's processes by kind (renderer, gpu, other), the dead children included."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read().decode(errors="replace")
            with open(f"/proc/{pid}/stat") as f:
                st = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if "chromium" not in cmd:
            continue
        kind = "gpu" if "--type=gpu-process" in cmd else "renderer" if "--type=renderer" in cmd else "other"
        out[kind] = out.get(kind, 0.0) + sum(int(x) for x in st[11:15]) / tick
    return out


def measure(url: str, width: int, height: int, dpr: float | None = None) -> dict:
    import httpx
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            ctx = b.new_context(viewport={"width": width, "height": height})
            r = ctx.request.post(url + "/api/session", headers={"Authorization": f"Bearer {TOKEN}"})
            ctx.request.post(url + "/api/viewer/pass", headers={"X-Tugswarm-CSRF": r.json()["csrf"]})
            pg = ctx.new_page()
            t0 = time.perf_counter()
            pg.goto(url + "/viewer/" + (f"?fixedDpr={dpr:g}" if dpr else ""))
            pg.wait_for_function("() => window.__viserMutable != null && "
                                 "!document.body.innerText.includes('Connecting...')", timeout=60_000)
            t1 = time.perf_counter()
            pg.evaluate(TWO_FRAMES)
            t2 = time.perf_counter()
            h = {"Authorization": f"Bearer {TOKEN}"}
            httpx.post(url + "/api/estop/reset", headers=h)
            httpx.post(url + "/api/goal", json={"x": 30.0, "y": 0.0}, headers=h).raise_for_status()
            time.sleep(2.0)
            fps = pg.evaluate(COUNT_FRAMES, 5000) / 5.0
            c0, w0 = chromium_cpu().get("gpu", 0.0), time.perf_counter()
            time.sleep(10.0)
            cores = (chromium_cpu().get("gpu", 0.0) - c0) / (time.perf_counter() - w0)
            httpx.post(url + "/api/goal", json={"x": 0.0, "y": 0.0}, headers=h)
        finally:
            b.close()
    return {"viewport": f"{width}x{height}", "dpr": dpr or "auto", "open_s": t1 - t0, "first_frame_s": t2 - t1, "fps_moving": fps,
            "gpu_process_cores": cores}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.viewer_frame", description=__doc__.splitlines()[0])
    ap.add_argument("--viewport", action="append", metavar="WxH",
                    help="viewport(s) to measure (default: 1280x800 and 640x400)")
    ap.add_argument("--dpr", action="append", type=float, metavar="X",
                    help="open the viewer at viser's fixed pixel ratio X (?fixedDpr=X); several to compare; default: "
                         "viser's own adaptive ratio")
    ap.add_argument("--repeat", type=int, default=2, help="measurements per viewport (default 2)")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    a = ap.parse_args(argv)
    if not os.access(CHROMIUM, os.X_OK):
        raise SystemExit(f"benchmarks.viewer_frame needs Chromium at {CHROMIUM} (or $TUGSWARM_CHROMIUM)")
    from console.machine import machine

    vps = [tuple(int(x) for x in v.split("x")) for v in (a.viewport or ["1280x800", "640x400"])]
    rows = []
    with serving(viewer=True) as url:
        for w, h in vps:
            for _ in range(a.repeat):
                rows += [measure(url, w, h, d) for d in (a.dpr or [None])]
    if a.json:
        print(json.dumps({"machine": machine(), "rows": rows}, indent=1))
        return
    print(machine())
    print(f"{'viewport':>10s} {'dpr':>5s} {'open':>7s} {'first frame':>12s} {'frames/s moving':>16s} {'GPU process cores':>18s}")
    for r in rows:
        print(f"{r['viewport']:>10s} {r['dpr']!s:>5s} {r['open_s']:6.2f}s {r['first_frame_s']:11.2f}s {r['fps_moving']:16.1f} "
              f"{r['gpu_process_cores']:18.2f}")


if __name__ == "__main__":
    sys.exit(main())
