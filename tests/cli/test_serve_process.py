"""`tugswarm serve` as a real process: crash safety of its recording, clean shutdown on signals, start-up refusals,
the token; and a smoke run of the serve benchmark (benchmarks.serve)."""

from __future__ import annotations

import signal
import socket
import time

import httpx
import pytest
from serverutil import TOKEN, Serve  # noqa: F401  (the `serve` fixture is in conftest)

from console.recording import Recording

pytestmark = pytest.mark.process


def test_sigkill_leaves_a_readable_recording_up_to_the_kill(serve):
    s = serve()
    s.wait_ready()
    r = s.client.post("/api/goal", json={"x": 3.0, "y": 2.0, "psi_deg": 10.0})
    assert r.status_code == 200, r.text
    t_end = time.monotonic() + 4.0
    last = None
    while time.monotonic() < t_end:
        last = s.client.get("/api/state").json()
        time.sleep(0.1)
    last = s.client.get("/api/state").json()  # the last state read, right before the kill
    s.proc.send_signal(signal.SIGKILL)
    assert s.wait() == -signal.SIGKILL
    assert last["t"] > 2.0, last["t"]  # it really ran at about real time
    rec = Recording.open(s.recording())
    assert rec.damaged  # no footer after a SIGKILL: read by scanning its complete chunks
    ctl = rec.control_arrays()
    assert ctl["t"].size > 0 and rec.config.get("mode") == "serve"
    t_rec = float(ctl["t"][-1])
    assert abs(t_rec - last["t"]) <= 1.5, (t_rec, last["t"])
    assert (ctl["t"][1:] > ctl["t"][:-1]).all()
    # What it recorded is the run we drove: the goal event, and the barge on its way there.
    assert any(e["kind"] == "goal" for e in rec.events())
    assert ctl["pose"][-1][0] > ctl["pose"][0][0]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_shuts_down_cleanly_with_an_undamaged_recording(serve, sig):
    s = serve()
    s.wait_ready()
    assert s.client.post("/api/goal", json={"x": 2.0, "y": 1.0}).status_code == 200
    time.sleep(1.0)
    t_last = s.client.get("/api/state").json()["t"]
    s.proc.send_signal(sig)
    code = s.wait()
    # SIGINT is Ctrl-C: 130 after "interrupted" (or 0); SIGTERM is a service manager's stop: 0.
    assert code in ((0,) if sig == signal.SIGTERM else (0, 130)), (code, s.stderr())
    assert "Traceback" not in s.stderr(), s.stderr()
    rec = Recording.open(s.recording())
    assert not rec.damaged and rec.indexed, rec
    t = rec.control_arrays()["t"]
    assert t[-1] >= t_last  # everything up to the shutdown, nothing lost in the writer's queue
    assert any(e["kind"] == "goal" for e in rec.events())


def test_busy_api_port_fails_fast_with_one_line_and_status_2(serve):
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen(1)
    port = blocker.getsockname()[1]
    try:
        s = serve(port=port)
        code = s.wait(timeout=20)
        took = time.monotonic() - s.t_start
    finally:
        blocker.close()
    err = s.stderr().strip()
    assert code == 2, (code, err)
    assert len(err.splitlines()) == 1 and str(port) in err and "api" in err, err
    assert took < 15, took  # python start-up and imports only: it gives up before starting anything
    assert not list(s.recordings.glob("*.mcap")), "nothing should be recorded by a serve that did not start"


def test_remote_host_needs_allow_remote(serve):
    s = serve("--host", "0.0.0.0")
    code = s.wait(timeout=20)
    err = s.stderr().strip()
    assert code == 2, (code, err)
    assert len(err.splitlines()) == 1 and "--allow-remote" in err and "0.0.0.0" in err, err
    assert not list(s.recordings.glob("*.mcap"))


def test_token_from_the_environment_is_printed_and_enforced(serve):
    tok = "env-token-" + "k" * 12
    s = serve(token=tok)
    s.wait_ready()
    out = s.stdout()
    lines = [ln for ln in out.splitlines() if "token (" in ln]
    assert lines and lines[0].split(":", 1)[1].strip() == tok and "TUGSWARM_TOKEN" in lines[0], out
    goal = {"x": 1.0, "y": 1.0}
    assert httpx.post(s.base + "/api/goal", json=goal, headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 401
    assert httpx.post(s.base + "/api/goal", json=goal, headers={"Authorization": f"Bearer {tok}x"}).status_code == 401
    assert httpx.post(s.base + "/api/goal", json=goal).status_code == 401
    assert s.client.get("/api/state").json()["goal"] is None  # the refused ones changed nothing
    assert httpx.post(s.base + "/api/goal", json=goal, headers={"Authorization": f"Bearer {tok}"}).status_code == 200


def test_serve_bench_smoke():
    """A 3 s run of the serve benchmark: the result has every figure (not a timed test: no targets asserted)."""
    from benchmarks.serve import run_serve_bench

    res = run_serve_bench(rate_hz=100, viewers=2, duration_s=3, goal_rps=50, goal_requests=100)
    for k in ("machine", "rate_hz", "viewers", "scene", "idle", "goals"):
        assert k in res, res
    for phase in ("idle", "goals"):
        p = res[phase]
        # late ticks count every missed period too (the loop's own rule), so on an overloaded box they can
        # outnumber the ticks that ran
        assert p["ticks"] > 0 and p["late_ticks"] >= 0
        assert p["late_pct"] == pytest.approx(100.0 * p["late_ticks"] / p["ticks"])
        assert 0 < p["tick_ms_p50"] <= p["tick_ms_p99"]
    g = res["goals"]
    # Goals that land in the same tick are coalesced: the older ones answered 409 "superseded by a newer goal".
    assert g["requests"] == 100 and g["ok"] + g["coalesced"] == 100 and g["ok"] >= 50, g
    assert 0 < g["latency_ms_p50"] <= g["latency_ms_p99"]
    if res["scene"]["available"]:
        assert len(res["viewer_stats"]) == 2 and all(v["frames"] > 0 for v in res["viewer_stats"]), res
