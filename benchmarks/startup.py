"""`python -m benchmarks.startup`: how long the commands a person types take to answer (issue 19 item 9).
Reports, never asserts.

Each command runs `--repeat` times in a fresh interpreter (`python -m console.cli ...`, bytecode cached by a first
run that is not counted); the figures are the median and the best wall time, and the modules it loaded. `ctl
state (closed port)` measures start-up, the client and one refused connection; `ctl state (a console running)` asks
a `tugswarm serve --no-viewer --no-record` started here (start-up, one answer parsed into the state's models).
`tugswarm serve (until it answers)` is that console's own start-up: from its launch to its first HTTP answer.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

COMMANDS = {
    "tugswarm --help": ["--help"],
    "tugswarm --version": ["--version"],
    "tugswarm ctl --help": ["ctl", "--help"],
    "tugswarm ctl state (closed port)": ["ctl", "state", "--url", "http://127.0.0.1:9"],
    "tugswarm ctl state (a console running)": ["ctl", "state", "--url", "{url}"],
}
TOKEN = "startup-benchmark-token-0123"
HEAVY = ("httpx", "pydantic", "rich", "numpy", "scipy")


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["TUGSWARM_TOKEN"] = TOKEN
    return env


SERVE_ROW = "tugswarm serve (until it answers)"


def _serve(*, viewer: bool = False):
    """A `tugswarm serve --no-record` (and `--no-viewer` unless `viewer`) on a free port, answering; (process,
    url)."""
    from console.server import free_port

    port = free_port()
    p = subprocess.Popen([sys.executable, "-m", "console.cli", "serve", *([] if viewer else ["--no-viewer"]),
                          "--no-record", "--api-port", str(port)], env=_env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    import urllib.error
    import urllib.request

    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url + "/api/state", timeout=2):
                return p, url
        except urllib.error.HTTPError:   # answering (401 without the token)
            return p, url
        except OSError:
            time.sleep(0.05)
    p.kill()
    raise SystemExit(f"tugswarm serve did not answer at {url} within 120 s")


@contextmanager
def serving(*, viewer: bool = False) -> Iterator[str]:
    """`_serve` for the span of a with block: yields its URL, stops the process after."""
    p, url = _serve(viewer=viewer)
    try:
        yield url
    finally:
        p.terminate()
        p.wait(30)


def _once(args: list[str]) -> float:
    env = _env()
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True, env=env, timeout=60)
    return time.perf_counter() - t


def _loaded(args: list[str]) -> list[str]:
    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "console.cli", *args], capture_output=True,
                       text=True, timeout=60, env=_env())
    tops = {line.split("|")[-1].strip().split(".")[0] for line in p.stderr.splitlines() if line.startswith("import time:")}
    return [m for m in HEAVY if m in tops]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.startup", description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9, help="runs per command (default 9)")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    a = ap.parse_args(argv)
    from console.machine import machine

    out = {}
    with serving() as url:
        for name, args in COMMANDS.items():
            args = [x.replace("{url}", url) for x in args]
            _once(args)   # writes the bytecode caches
            ts = [_once(args) for _ in range(a.repeat)]
            out[name] = {"median_s": statistics.median(ts), "best_s": min(ts), "loads": _loaded(args)}
    ts = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        p, _url = _serve()
        ts.append(time.perf_counter() - t)
        p.terminate()
        p.wait(30)
    out[SERVE_ROW] = {"median_s": statistics.median(ts), "best_s": min(ts), "loads": []}
    if a.json:
        print(json.dumps({"machine": machine(), "commands": out}, indent=1))
        return
    print(machine())
    print(f"{'command':40s} {'median':>8s} {'best':>8s}  loads")
    for name, r in out.items():
        print(f"{name:40s} {r['median_s']:7.3f}s {r['best_s']:7.3f}s  {', '.join(r['loads']) or '-'}")


if __name__ == "__main__":
    main()
