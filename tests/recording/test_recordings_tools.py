"""Recordings as files: Foxglove scene topic, crash recovery, the store's name checks and the REST endpoints."""

import json
import math
import os

import httpx
import numpy as np
import pytest
from mcap.reader import make_reader
from serverutil import TOKEN, running_console

from console.recording import Recorder, Recording, RecordingError, recover
from console.recording.store import BadName, NotFound, RecordingStore
from engine import Simulation, load_scenario

pytestmark = pytest.mark.process


def _record(path, seconds=20.0):
    sc = load_scenario("paper-sim")
    sim = Simulation(sc, duration=seconds)
    rec = Recorder(path, sc.to_dict())
    L = sim.log

    def blk(a, b):
        rec.control_block(L.t[a:b], L.pose[a:b], L.pose_desired[a:b], L.velocity[a:b], L.wrench_command[a:b],
                          L.wrench_allocated[a:b], L.thrust[a:b], L.drag_estimate[a:b])

    sim.run(on_block=blk)
    rec.event(1.0, "a goal", kind="goal")
    rec.close()
    return sim


def test_scene_topic_draws_hull_and_tugs(tmp_path):
    p = tmp_path / "a.mcap"
    _record(p, 1.0)
    with open(p, "rb") as f:
        r = make_reader(f)
        msgs = [(s, c, m) for s, c, m in r.iter_messages(topics=["/scene"])]
    assert len(msgs) == 1
    schema, channel, m = msgs[0]
    assert schema.name == "foxglove.SceneUpdate" and channel.message_encoding == "json"
    d = json.loads(m.data)
    ents = {e["id"]: e for e in d["entities"]}
    assert ents["hull"]["frame_id"] == "barge" and len(ents["hull"]["lines"][0]["points"]) == 6
    arrows = ents["tugs"]["arrows"]
    assert len(arrows) == 6
    sc = load_scenario("paper-sim")
    for arr, p_, a in zip(arrows, sc.layout.points, sc.layout.alpha):
        # Arrow tip (start + total length along alpha) ends at the contact.
        q = arr["pose"]["orientation"]
        yaw = 2 * math.atan2(q["z"], q["w"])
        L = arr["shaft_length"] + arr["head_length"]
        tip = np.array([arr["pose"]["position"]["x"], arr["pose"]["position"]["y"]]) + L * np.array(
            [math.cos(yaw), math.sin(yaw)])
        np.testing.assert_allclose(tip, p_, atol=1e-9)
        assert math.cos(yaw - a) == pytest.approx(1.0)


@pytest.mark.parametrize("frac", [0.1, 0.5, 0.9])
def test_recover_cut_file_keeps_complete_chunks(tmp_path, frac):
    full = tmp_path / "full.mcap"
    _record(full)
    data = full.read_bytes()
    cut = tmp_path / f"cut{frac}.mcap"
    cut.write_bytes(data[: int(len(data) * frac)])
    damaged = Recording.open(cut)
    assert damaged.damaged
    n_readable = damaged.message_count
    out = tmp_path / f"fixed{frac}.mcap"
    res = recover(cut, out)
    assert res["damaged"] and res["kept"] == n_readable
    fixed = Recording.open(out)
    assert not fixed.damaged and fixed.message_count == n_readable
    # Every message of the complete chunks: compare with the intact file's first messages.
    ref = Recording.open(full).control_arrays()
    got = fixed.control_arrays()
    k = got["t"].size
    assert k > 0 or frac < 0.2
    np.testing.assert_array_equal(got["pose"], ref["pose"][:k])
    assert fixed.config["name"] == "paper-sim"
    # Independently: the chunks that lie wholly before the cut hold exactly the recoverable messages.
    with open(full, "rb") as f:
        summ = make_reader(f).get_summary()
    cutoff = int(len(data) * frac)
    complete = [c for c in summ.chunk_indexes if c.chunk_start_offset + c.chunk_length <= cutoff]
    with open(full, "rb") as f:
        times = sorted(m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=False))
    end = max(c.message_end_time for c in complete)
    incomplete = [c for c in summ.chunk_indexes if c.chunk_start_offset + c.chunk_length > cutoff]
    start_next = min(c.message_start_time for c in incomplete)
    lower = sum(1 for t in times if t < start_next)
    upper = sum(1 for t in times if t <= end)
    assert lower <= res["kept"] <= upper
    if frac == 0.9:
        assert res["kept"] > 0.8 * Recording.open(full).message_count


def test_recover_refuses_non_mcap(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"hello world" * 10)
    with pytest.raises(RecordingError, match="not an MCAP"):
        recover(bad, tmp_path / "y.mcap")


def test_store_name_checks(tmp_path):
    d = tmp_path / "recordings"
    d.mkdir()
    (d / "good.mcap").write_bytes(b"x")
    outside = tmp_path / "secret.mcap"
    outside.write_bytes(b"secret")
    os.symlink(outside, d / "link.mcap")
    st = RecordingStore(d)
    assert st.resolve("good.mcap") == (d / "good.mcap").resolve()
    for bad in ["../secret.mcap", "/etc/passwd", "..", "a/b.mcap", "link.mcap", ".hidden.mcap", "x.txt",
                "..%2Fsecret.mcap", "good.mcap/..", "", "a\\..\\b.mcap"]:
        with pytest.raises((BadName, NotFound)):
            st.resolve(bad)
    with pytest.raises(NotFound):
        st.resolve("missing.mcap")
    with pytest.raises(BadName):
        st.delete("link.mcap")
    assert outside.exists() and (d / "link.mcap").is_symlink()
    assert [i.name for i in st.list()] == ["good.mcap"]
    assert st.list()[0].damaged  # not an MCAP at all: listed as damaged, never crashes


def test_recordings_rest_endpoints(tmp_path):
    with running_console(tmp_path, rate_hz=50) as (svc, c, base):
        d = tmp_path / "recordings"
        _record(d / "old-run.mcap", 5.0)
        data = (d / "old-run.mcap").read_bytes()
        (d / "cut.mcap").write_bytes(data[: len(data) // 2])
        secret = tmp_path / "secret.mcap"
        secret.write_bytes(b"top secret")
        os.symlink(secret, d / "escape.mcap")
        lst = c.get("/api/recordings").json()
        by = {r["name"]: r for r in lst}
        assert by["old-run.mcap"]["damaged"] is False and by["old-run.mcap"]["scenario"] == "paper-sim"
        assert by["old-run.mcap"]["duration_s"] == pytest.approx(5.0) and by["old-run.mcap"]["message_count"] > 500
        assert by["cut.mcap"]["damaged"] is True
        assert "escape.mcap" not in by
        live = [r for r in lst if r["recording_now"]]
        assert len(live) == 1 and live[0]["name"] == svc.recorder.path.name
        r = c.get("/api/recordings/old-run.mcap")
        assert r.status_code == 200 and r.content == data
        # Traversal attempts on every endpoint: 400 or 404, nothing read or deleted.
        for name in ["..%2Fsecret.mcap", "%2e%2e%2fsecret.mcap", "escape.mcap", "..", "%2Fetc%2Fpasswd",
                     "..%5Csecret.mcap", "old-run.mcap%00.txt", "....%2F%2Fsecret.mcap"]:
            for method in ("GET", "DELETE"):
                r = c.request(method, f"/api/recordings/{name}")
                assert r.status_code in (400, 404), (method, name, r.status_code)
                assert b"top secret" not in r.content
            r = c.post(f"/api/replay/{name}")
            assert r.status_code in (400, 404, 409)
        for raw in ["/api/recordings/../../secret.mcap", "/api/recordings/..%2F..%2Fsecret.mcap"]:
            r = httpx.get(base + raw, headers={"Authorization": f"Bearer {TOKEN}"})
            assert r.status_code in (400, 404) and b"top secret" not in r.content
        assert secret.read_bytes() == b"top secret" and (d / "escape.mcap").is_symlink()
        # Delete needs the token; the live recording cannot be deleted.
        assert httpx.delete(base + "/api/recordings/cut.mcap").status_code == 401
        assert c.delete(f"/api/recordings/{svc.recorder.path.name}").status_code == 409
        assert c.delete("/api/recordings/cut.mcap").status_code == 200
        assert not (d / "cut.mcap").exists() and (d / "old-run.mcap").exists()


def test_report_writes_figures_and_summary(tmp_path):
    from console.recording.report import write_report
    p = tmp_path / "r.mcap"
    sim = _record(p, 20.0)
    s = write_report(p, tmp_path / "rep")
    for f in ("pose.png", "path.png", "wrench.png", "drag.png", "thrust.png", "summary.md", "summary.json"):
        assert (tmp_path / "rep" / f).stat().st_size > 1000 or f.endswith(".json") or f.endswith(".md")
    assert (tmp_path / "rep" / "pose.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ref = sim.summary()
    assert s["peak_tracking_error_m"] == pytest.approx(ref["peak_tracking_error_m"], rel=1e-9)
    assert s["effort_ns"] == pytest.approx(ref["effort_ns"], rel=1e-9)
    assert s["time_saturated_s"] == pytest.approx(ref["time_saturated_s"])
    assert s["final_drag_estimate"] == pytest.approx(ref["final_drag_estimate"])


def test_report_on_damaged_file(tmp_path):
    from console.recording.report import write_report
    p = tmp_path / "r.mcap"
    _record(p, 20.0)
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    s = write_report(cut, tmp_path / "rep")
    assert s["damaged"] is True and 0 < s["ticks"] < 2001


def test_reallocate_compares_strategies(tmp_path):
    from console.recording.reallocate import reallocate
    p = tmp_path / "r.mcap"
    _record(p, 20.0)
    same = reallocate(p, "daqp")
    assert same["new"]["effort_ns"] == pytest.approx(same["recorded"]["effort_ns"], rel=1e-6)
    assert same["new"]["peak_residual"] < 1e-6
    com = reallocate(p, "commutation")
    assert com["new"]["peak_residual"] < 1e-9
    # A weaker layout (u_max 5 N) cannot produce the recorded wrenches: residual and saturation appear.
    weak = tmp_path / "weak.toml"
    from importlib import resources
    weak.write_text((resources.files("engine") / "scenarios" / "paper-sim.toml").read_text()
                    .replace("u_max = 50.0", "u_max = 5.0"))
    w = reallocate(p, "daqp", str(weak))
    assert w["new"]["peak_residual"] > 1.0 and w["new"]["time_saturated_s"] > 0
    assert w["difference"]["peak_residual"] > 1.0
