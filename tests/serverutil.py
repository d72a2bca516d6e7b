"""A real console (control loop + uvicorn REST server, optional Viser scene) on free loopback ports, in-process."""

from __future__ import annotations

import asyncio
import http.server
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

from console.server import ApiThread, build, close_services, free_port
from engine import load_scenario

TOKEN = "test-token-0123456789"

#: A harbour for paper-sim (its TOML tables, appended to a scenario file): an operating area and a quay, the
#: route tests' chart (API and dashboard).
HARBOUR = """
[area]
polygon = [[-20.0, -20.0], [20.0, -20.0], [20.0, 20.0], [-20.0, 20.0]]

[[nogo]]
name = "quay"
polygon = [[4.0, -10.0], [6.0, -10.0], [6.0, -3.0], [4.0, -3.0]]
margin_m = 0.5
"""
REPO = Path(__file__).resolve().parent.parent


@contextmanager
def running_console(tmp_path: Path, *, scenario="paper-sim", rate_hz=50.0, viewer=False, record=True,
                    host="127.0.0.1", clock=None):
    """Yields (services, client, base_url). The client carries the bearer token. `clock` (console.loop.clock):
    the loop's clock, real time by default; `LockstepClock()` runs a mission as fast as the machine steps it
    (tests that wait out a mission but do not test its real time), `WallClock(speed=X)` X times real time."""
    sc = load_scenario(scenario)
    svc = build(sc, rate_hz=rate_hz, host=host, viewer_port=0, recordings_dir=tmp_path / "recordings",
                record=record, viewer=viewer, token=TOKEN, clock=clock)
    api = client = None
    try:
        api = ApiThread(svc.app, host)
        client = httpx.Client(base_url=api.base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10)
        yield svc, client, api.base
    finally:
        if client is not None:
            client.close()
        if api is not None:
            api.stop()
        close_services(svc)


def page_server(port: int, html: str) -> http.server.ThreadingHTTPServer:
    """A page server on 127.0.0.1:`port` (0: any free port) answering every GET with `html`: a hostile site for
    the cross-site tests (shut it down with .shutdown())."""
    class H(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            body = html.encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *a):
            pass

    srv = http.server.ThreadingHTTPServer(("127.0.0.1", port), H)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv


def wait_until(pred, timeout=10.0, interval=0.02, what="condition"):
    """Poll `pred` until it returns something truthy (returned); AssertionError naming `what` after `timeout` s.
    The one poller of the suite: nothing races a thread or a deadline, it waits with a timeout."""
    t0 = time.monotonic()
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"{what} not met within {timeout} s")
        time.sleep(interval)
    raise AssertionError(f"condition not met within {timeout} s")


class Serve:
    """One `python -m console.cli serve ...` child process on a free API port (no viewer unless viewer=True)."""

    def __init__(self, tmp: Path, *args: str, token: str | None = TOKEN, port: int | None = None,
                 viewer: bool = False, recordings: Path | None = None, rate: float = 100.0,
                 config_home: Path | None = None, speed: float | None = None):
        """`speed`: `serve --speed X` (where the process boundary is tested, not the mission's real time)."""
        self.tmp = tmp
        self.port = free_port() if port is None else port
        self.recordings = tmp / "recordings" if recordings is None else recordings
        self.base = f"http://127.0.0.1:{self.port}"
        env = {k: v for k, v in os.environ.items() if k != "TUGSWARM_TOKEN"}
        env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        if token is not None:
            env["TUGSWARM_TOKEN"] = token
        # serve keeps a generated token in $XDG_CONFIG_HOME/tugswarm/token: never the real user's config dir.
        self.config_home = tmp / "config" if config_home is None else config_home
        env["XDG_CONFIG_HOME"] = str(self.config_home)
        self.out_path, self.err_path = tmp / "stdout.txt", tmp / "stderr.txt"
        # open while the server runs (its stdout and stderr), closed by stop()
        self._out, self._err = open(self.out_path, "wb"), open(self.err_path, "wb")  # noqa: SIM115
        cmd = [sys.executable, "-m", "console.cli", "serve", "--api-port", str(self.port),
               "--recordings", str(self.recordings), "--rate", f"{rate:g}", *([] if viewer else ["--no-viewer"]),
               *([] if speed is None else ["--speed", f"{speed:g}"]), *args]
        self.t_start = time.monotonic()
        # SIGINT at its default disposition in the child, whatever the runner's (a shell's `&` ignores it).
        self.proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdout=self._out, stderr=self._err,
                                     stdin=subprocess.DEVNULL,
                                     preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.client = httpx.Client(base_url=self.base, headers={"Authorization": f"Bearer {token or TOKEN}"},
                                   timeout=5)

    def wait_ready(self, timeout: float = 30.0) -> dict:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if self.proc.poll() is not None:
                pytest.fail(f"serve exited with {self.proc.returncode} before answering:\n{self.stderr()}")
            try:
                r = self.client.get("/api/state")
                if r.status_code == 200:
                    return r.json()
            except httpx.TransportError:
                pass
            time.sleep(0.05)
        pytest.fail(f"serve did not answer GET /api/state within {timeout} s:\n{self.stderr()}")

    def wait(self, timeout: float = 15.0) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            pytest.fail(f"serve did not exit within {timeout} s:\n{self.stderr()}")

    def stdout(self) -> str:
        self._out.flush()
        return self.out_path.read_text(errors="replace")

    def stderr(self) -> str:
        self._err.flush()
        return self.err_path.read_text(errors="replace")

    def recording(self) -> Path:
        files = sorted(self.recordings.glob("*.mcap"))
        assert len(files) == 1, f"expected one recording in {self.recordings}, found {files}"
        return files[0]

    def close(self) -> None:
        self.client.close()
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._out.close()
        self._err.close()


def run_async(coro, timeout: float = 120.0):
    """asyncio.run(coro) on a thread of its own: playwright's sync API (the session's browser fixture) keeps an
    event loop running in the main thread, where asyncio.run refuses to start."""
    import threading

    box: dict = {}

    def target():
        try:
            box["value"] = asyncio.run(coro)
        except BaseException as e:  # handed to the caller
            box["error"] = e

    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(timeout)
    if th.is_alive():
        raise AssertionError(f"the coroutine did not finish within {timeout} s")
    if "error" in box:
        raise box["error"]
    return box.get("value")
