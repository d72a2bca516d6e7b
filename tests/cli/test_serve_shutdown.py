"""Ctrl-C (SIGINT) of `tugswarm serve` while dashboards hold state streams and the viewer's websocket open: a
clean exit, no traceback (issue 13 item 7)."""

from __future__ import annotations

import signal
import threading
import time

import httpx
import pytest
from serverutil import TOKEN
from viserclient import ViserTestClient

pytestmark = pytest.mark.process


def _open_stream(base: str, lines: list, stop: threading.Event) -> threading.Thread:
    """A dashboard's /api/stream, read on a thread until the server ends it."""

    def run():
        try:
            with httpx.stream("GET", f"{base}/api/stream?hz=10", headers={"Authorization": f"Bearer {TOKEN}"},
                              timeout=httpx.Timeout(30.0, read=30.0)) as r:
                for line in r.iter_lines():
                    if line.startswith("data: "):
                        lines.append(line)
                    if stop.is_set():
                        return
        except httpx.HTTPError as e:  # the server went away: what the test looks at is the server's side
            lines.append(f"client: {type(e).__name__}")

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def test_sigint_with_streams_open_exits_cleanly(serve):
    s = serve("--no-record", viewer=True)
    s.wait_ready()
    stop = threading.Event()
    streams = [([], None) for _ in range(3)]
    streams = [(lines, _open_stream(s.base, lines, stop)) for lines, _ in streams]
    t0 = time.monotonic()
    while time.monotonic() - t0 < 20 and not all(sum(1 for x in lines if x.startswith("data: ")) >= 3
                                                  for lines, _ in streams):
        time.sleep(0.05)
    assert all(len(lines) >= 3 for lines, _ in streams), "the streams did not start"
    viewer = ViserTestClient(s.base.replace("http://", "ws://") + "/viewer",
                             headers={"Authorization": f"Bearer {TOKEN}"}).wait_connected()
    viewer.wait_for("FrameMessage", lambda m: m.get("name") == "/barge")
    t_sig = time.monotonic()
    s.proc.send_signal(signal.SIGINT)
    code = s.wait(timeout=15)
    took = time.monotonic() - t_sig
    print(f"\nserve stopped {took:.2f} s after SIGINT with 3 streams and a viewer open")
    stop.set()
    err = s.stderr()
    assert code == 0, err
    assert "Traceback" not in err and "CancelledError" not in err, err
    assert took < 5.0, f"{took:.1f} s to stop"   # streams end at once, not at uvicorn's 2 s graceful timeout
    for _, th in streams:
        th.join(5)
        assert not th.is_alive()
    assert viewer.done.wait(5), "the viewer's websocket was left open"
