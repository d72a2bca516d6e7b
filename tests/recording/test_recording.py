"""Tests of console.recording: real MCAP files written to tmp_path and read back."""

from __future__ import annotations

import json
import math
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.decoder import DecoderFactory
from mcap.reader import NonSeekingReader, make_reader
from serverutil import wait_until

from console.recording import (
    CHUNK_SIZE,
    Recorder,
    Recording,
    RecordingError,
    default_recording_path,
    open_output,
)

CONFIG = {
    "scenario": "test",
    "hull": [[-10.0, -3.0], [10.0, -3.0], [10.0, 3.0], [-10.0, 3.0]],
    "contacts": np.array([[10.0, 0.0, math.pi], [-10.0, 0.0, 0.0]]),  # numpy in config is fine
    "limits": {"u_max": 5000.0},
    "gains": {"kp": [1.0, 1.0, 2.0]},
}


class JsonDecoderFactory(DecoderFactory):
    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json":
            return lambda data: json.loads(data)
        return None


def make_ticks(k: int, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(k) * 0.01
    pose = np.column_stack([np.cos(t), np.sin(t), np.linspace(-3.0, 3.0, k)])
    return {
        "t": t,
        "pose": pose,
        "pose_desired": pose + 0.5,
        "velocity": rng.normal(size=(k, 3)),
        "wrench_command": rng.normal(size=(k, 3)) * 1e3,
        "wrench_allocated": rng.normal(size=(k, 3)) * 1e3,
        "thrust": rng.uniform(0, 5000, size=(k, n)),
        "drag_estimate": rng.uniform(size=(k, 3)),
    }


FIELDS = ["pose", "pose_desired", "velocity", "wrench_command", "wrench_allocated", "thrust", "drag_estimate"]


def record(path, ticks, events=(), block=None, **kw):
    with Recorder(path, CONFIG, **kw) as rec:
        k = len(ticks["t"])
        if block:
            for s in range(0, k, block):
                rec.control_block(ticks["t"][s:s + block], *(ticks[f][s:s + block] for f in FIELDS))
        else:
            for i in range(k):
                rec.control(ticks["t"][i], *(ticks[f][i] for f in FIELDS))
        for ev in events:
            rec.event(*ev[:2], **ev[2])
    return rec


EVENTS = [
    (0.05, "goal set to (10, 5, 0.3)", {"kind": "goal"}),
    (0.10, "goal refused: outside workspace", {"kind": "refusal", "level": 3}),
    (0.20, "tug 2 saturated", {"kind": "saturation", "level": 3}),
    (0.30, "closure lost", {"kind": "closure", "level": 4}),
]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "small.mcap"
    ticks = make_ticks(300, 4)
    rec = record(path, ticks, EVENTS)
    return path, ticks, rec


@pytest.fixture(scope="module")
def big(tmp_path_factory):
    """Many chunks: 3000 ticks, N = 6."""
    path = tmp_path_factory.mktemp("rec") / "big.mcap"
    ticks = make_ticks(3000, 6, seed=1)
    record(path, ticks, block=100)
    return path, ticks


# --------------------------------------------------------------------------- round trip

@pytest.mark.unit
def test_own_reader_round_trip(small):
    path, ticks, rec = small
    r = Recording.open(path)
    assert not r.damaged and r.indexed
    k = len(ticks["t"])
    assert r.message_count == 1 + 2 * k + len(EVENTS)
    assert rec.stats()["messages"] == r.message_count
    assert rec.stats()["bytes"] == os.path.getsize(path)
    assert r.start_s == 0.0 and r.end_s == pytest.approx(ticks["t"][-1])
    assert r.config["scenario"] == "test"
    assert r.config["contacts"] == CONFIG["contacts"].tolist()
    assert r.config["hull"] == CONFIG["hull"]
    a = r.control_arrays()
    np.testing.assert_array_equal(a["t"], ticks["t"])
    for f in FIELDS:
        np.testing.assert_array_equal(a[f], ticks[f], err_msg=f)  # JSON floats round-trip exactly
    assert a["thrust"].shape == (k, 4)
    assert r.topics["/tf"]["schema_name"] == "foxglove.FrameTransform"
    assert r.topics["/events"]["schema_name"] == "foxglove.Log"
    assert r.topics["/control"]["message_count"] == k


@pytest.mark.unit
def test_mcap_library_reads_it(small):
    path, ticks, _ = small
    k = len(ticks["t"])
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[JsonDecoderFactory()])
        assert reader.get_header().profile == ""
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {"tugswarm.Config", "foxglove.FrameTransform", "tugswarm.Control", "foxglove.Log",
                                "foxglove.SceneUpdate", "tugswarm.Environment", "tugswarm.Route"}
        assert all(s.encoding == "jsonschema" for s in schemas.values())
        assert json.loads(schemas["foxglove.FrameTransform"].data)["title"] == "foxglove.FrameTransform"
        log_schema = json.loads(schemas["foxglove.Log"].data)
        assert set(log_schema["required"]) == {"timestamp", "level", "message", "name", "file", "line"}
        control_schema = json.loads(schemas["tugswarm.Control"].data)
        assert control_schema["properties"]["thrust"]["type"] == "array"
        assert control_schema["additionalProperties"] is True
        by_topic = {c.topic: c for c in summary.channels.values()}
        assert set(by_topic) == {"/config", "/tf", "/control", "/events", "/scene", "/environment", "/route",
                                 "/route_lines"}
        for topic, name in [("/config", "tugswarm.Config"), ("/tf", "foxglove.FrameTransform"),
                            ("/control", "tugswarm.Control"), ("/events", "foxglove.Log"),
                            ("/environment", "tugswarm.Environment"), ("/route", "tugswarm.Route")]:
            assert by_topic[topic].message_encoding == "json"
            assert summary.schemas[by_topic[topic].schema_id].name == name
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        assert all(c.uncompressed_size < CHUNK_SIZE + 4096 for c in summary.chunk_indexes)

        control, tf, config, events = [], [], [], []
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            assert message.publish_time == message.log_time
            {"/control": control, "/tf": tf, "/config": config, "/events": events}[channel.topic].append(
                (message.log_time, decoded))
    assert len(config) == 1 and config[0][1]["limits"] == {"u_max": 5000.0}
    assert len(control) == k and len(tf) == k
    for i, ((lt, c), (lt_tf, tr)) in enumerate(zip(control, tf)):
        t = ticks["t"][i]
        ns = int(round(t * 1e9))
        assert lt == ns and lt_tf == ns
        assert c["t"] == t
        assert c["pose"] == ticks["pose"][i].tolist()
        assert c["thrust"] == ticks["thrust"][i].tolist()
        assert c["drag_estimate"] == ticks["drag_estimate"][i].tolist()
        assert tr["parent_frame_id"] == "world" and tr["child_frame_id"] == "barge"
        assert tr["timestamp"] == {"sec": ns // 10**9, "nsec": ns % 10**9}
        x, y, psi = ticks["pose"][i]
        assert tr["translation"] == {"x": x, "y": y, "z": 0.0}
        q = tr["rotation"]
        assert (q["x"], q["y"]) == (0.0, 0.0)
        assert q["z"] == pytest.approx(math.sin(psi / 2)) and q["w"] == pytest.approx(math.cos(psi / 2))
        assert math.atan2(2 * q["w"] * q["z"], 1 - 2 * q["z"] ** 2) == pytest.approx(psi)
        assert q["z"] ** 2 + q["w"] ** 2 == pytest.approx(1.0)
    assert [e[1]["name"] for e in events] == ["goal", "refusal", "saturation", "closure"]
    assert events[1][0] == 100_000_000
    assert events[1][1]["timestamp"] == {"sec": 0, "nsec": 100_000_000}
    assert events[3][1]["level"] == 4 and events[3][1]["message"] == "closure lost"
    assert events[0][1]["file"] == "" and events[0][1]["line"] == 0


@pytest.mark.unit
def test_events_read_back(small):
    path, _, _ = small
    ev = Recording.open(path).events()
    assert ev == [{"t": pytest.approx(t), "level": kw.get("level", 2), "kind": kw["kind"], "message": m}
                  for t, m, kw in EVENTS]


@pytest.mark.unit
def test_time_window_uses_index(big):
    path, ticks = big
    r = Recording.open(path)
    got = list(r.messages("/control", 10.0, 11.0))
    assert [round(t, 6) for t, _ in got] == [round(t, 6) for t in ticks["t"][1000:1100]]
    assert all(10.0 <= t < 11.0 for t, _ in got)
    assert got[0][1]["thrust"] == ticks["thrust"][1000].tolist()
    a = r.control_arrays(10.0, 11.0)
    np.testing.assert_array_equal(a["pose"], ticks["pose"][1000:1100])
    assert list(r.messages("/nonexistent")) == []


@pytest.mark.unit
def test_control_block_equals_per_tick(tmp_path):
    ticks = make_ticks(250, 3, seed=5)
    record(tmp_path / "a.mcap", ticks)
    record(tmp_path / "b.mcap", ticks, block=64)
    ra, rb = Recording.open(tmp_path / "a.mcap"), Recording.open(tmp_path / "b.mcap")
    for topic in ("/control", "/tf"):
        assert list(ra.messages(topic)) == list(rb.messages(topic))
    assert ra.message_count == rb.message_count == 1 + 2 * 250


@pytest.mark.unit
def test_extra_fields_numpy_scalars_nan_and_copy(tmp_path):
    path = tmp_path / "extra.mcap"
    pose = np.array([1.0, 2.0, 0.5])
    thrust = np.array([1.0, 2.0, 3.0])
    with Recorder(path, {"n": 3}) as rec:
        for i in range(5):
            rec.control(np.float64(i * 0.1), pose, [0.0, 0.0, np.float64(0.5)], (0.1, 0.2, 0.3),
                        [1.0, float("nan"), 3.0], np.zeros(3), thrust, np.ones(3),
                        saturated=thrust > 2.0, mask=[True, True, False], mode="hold")
            pose[0] += 100.0  # mutate after enqueue: the recording must hold the old value
            thrust[:] = 7.0
        rec.control_block(np.array([0.5, 0.6]), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)),
                          np.zeros((2, 3)), np.zeros((2, 3)), np.full((2, 3), 9.0), np.zeros((2, 3)),
                          saturated=np.ones((2, 3), bool), mask=np.ones((2, 3), bool), mode=["a", "b"])
    a = Recording.open(path).control_arrays()
    np.testing.assert_allclose(a["t"], [0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    np.testing.assert_array_equal(a["pose"][:5, 0], [1.0, 101.0, 201.0, 301.0, 401.0])
    np.testing.assert_array_equal(a["thrust"][0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(a["thrust"][1], [7.0, 7.0, 7.0])
    assert np.isnan(a["wrench_command"][:5, 1]).all()  # NaN -> JSON null -> NaN
    assert a["saturated"].dtype == bool
    np.testing.assert_array_equal(a["saturated"][0], [False, False, True])
    np.testing.assert_array_equal(a["saturated"][1], [True, True, True])
    assert list(a["mode"]) == ["hold"] * 5 + ["a", "b"]


@pytest.mark.unit
def test_bad_arguments(tmp_path):
    with Recorder(tmp_path / "bad.mcap", {}) as rec:
        with pytest.raises(ValueError, match="sim time must be finite"):
            rec.control(-1.0, [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [1], [0, 0, 0])
        with pytest.raises(ValueError, match="sim time must be finite"):
            rec.event(float("nan"), "x")
        with pytest.raises(ValueError, match=r"log level must be 0..5"):
            rec.event(1.0, "x", level=9)
        with pytest.raises(ValueError, match="must have"):
            rec.control_block(np.zeros(3), np.zeros((2, 3)), *[np.zeros((3, 3))] * 6)
        rec.event(1.0, "warned", level="warning", kind="saturation")
    assert Recording.open(tmp_path / "bad.mcap").events()[0]["level"] == 3
    with pytest.raises(RecordingError, match="not JSON-serializable"):
        Recorder(tmp_path / "cfg.mcap", {"f": object()})
    assert not (tmp_path / "cfg.mcap").exists()


@pytest.mark.unit
def test_close_idempotent_and_closed_calls(tmp_path):
    rec = Recorder(tmp_path / "c.mcap", {})
    rec.event(0.0, "start")
    rec.close()
    rec.close()
    assert rec.closed
    with pytest.raises(RecordingError, match="closed"):
        rec.event(1.0, "late")
    r = Recording.open(tmp_path / "c.mcap")
    assert not r.damaged and r.message_count == 2
    assert r.control_arrays()["thrust"].shape == (0, 0)


# --------------------------------------------------------------------------- damaged files

@pytest.mark.unit
def test_truncated_files_open_damaged(big, tmp_path):
    path, ticks = big
    data = path.read_bytes()
    counts = {}
    for frac in (0.1, 0.5, 0.9):
        cut = tmp_path / f"cut{int(frac * 100)}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        r = Recording.open(cut)
        assert r.damaged
        assert r.config["scenario"] == "test"
        a = r.control_arrays()
        k = len(a["t"])
        counts[frac] = k
        assert 0 < k < len(ticks["t"])
        # a prefix of the run, values intact
        np.testing.assert_array_equal(a["t"], ticks["t"][:k])
        np.testing.assert_array_equal(a["thrust"], ticks["thrust"][:k])
        tf = list(r.messages("/tf"))
        assert len(tf) in (k, k - 1, k + 1)  # /control and /tf of one tick may straddle a chunk end
        assert r.message_count == 1 + k + len(tf)
        assert r.end_s == pytest.approx(max(a["t"][-1], tf[-1][0]))
        assert list(r.messages("/control", 1.0, 2.0))  # window works on the scanned data
    assert counts[0.1] < counts[0.5] < counts[0.9]
    assert counts[0.9] > 0.8 * len(ticks["t"])


@pytest.mark.unit
@pytest.mark.parametrize("nbytes", [8, 9, 40, 200, -1, -9])
def test_tiny_or_nearly_complete_truncations_never_raise(big, tmp_path, nbytes):
    path, ticks = big
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:nbytes])
    r = Recording.open(cut)
    assert r.damaged
    assert len(r.control_arrays()["t"]) <= len(ticks["t"])
    r.events()


@pytest.mark.unit
def test_not_mcap_raises(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(RecordingError, match=re.escape(str(junk))):
        Recording.open(junk)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(RecordingError, match="not an MCAP"):
        Recording.open(empty)
    with pytest.raises(RecordingError, match=r"missing.mcap"):
        Recording.open(tmp_path / "missing.mcap")


# --------------------------------------------------------------------------- output paths

@pytest.mark.unit
def test_unwritable_output_path(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    bad = blocker / "sub" / "run.mcap"
    with pytest.raises(RecordingError) as ei:
        open_output(bad)
    msg = str(ei.value)
    assert str(bad) in msg and "\n" not in msg
    assert isinstance(ei.value, OSError) and isinstance(ei.value, ValueError)
    with pytest.raises(RecordingError, match=re.escape(str(bad))):
        Recorder(bad, {})
    with pytest.raises(RecordingError, match="directory"):
        open_output(tmp_path)


@pytest.mark.unit
def test_open_output_creates_parent_and_leaves_no_file(tmp_path):
    p = tmp_path / "new" / "dir" / "run.mcap"
    assert open_output(p) == p
    assert p.parent.is_dir() and not p.exists()
    p.write_bytes(b"keep")
    open_output(p)
    assert p.read_bytes() == b"keep"


@pytest.mark.unit
def test_default_recording_path(tmp_path):
    p = default_recording_path(tmp_path / "recs")
    assert re.fullmatch(r"sim-\d{8}-\d{6}\.mcap", p.name) and p.parent == tmp_path / "recs"
    p.parent.mkdir()
    p.write_bytes(b"")
    q = default_recording_path(tmp_path / "recs")
    if q.name[:19] == p.name[:19]:  # same second: must not collide
        assert q != p and re.fullmatch(r"sim-\d{8}-\d{6}-2\.mcap", q.name)
    assert default_recording_path(tmp_path, prefix="live").name.startswith("live-")


# --------------------------------------------------------------------------- writer thread

def _nonseeking_count(path, topic):
    n = 0
    with open(path, "rb") as f:
        try:
            for _, channel, _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                n += channel.topic == topic
        except Exception:
            pass  # no footer yet: the stream just ends
    return n


@pytest.mark.unit
def test_periodic_flush_without_close(tmp_path):
    path = tmp_path / "live.mcap"
    ticks = make_ticks(40, 2)
    rec = Recorder(path, CONFIG, flush_interval_s=0.1)
    try:
        size0 = os.path.getsize(path)
        assert size0 > 0 and _nonseeking_count(path, "/config") == 1  # config is on disk at once
        for i in range(20):
            rec.control(ticks["t"][i], *(ticks[f][i] for f in FIELDS))
        # The writer flushes every 0.1 s on its own: poll the file, never race its thread.
        wait_until(lambda: _nonseeking_count(path, "/control") == 20, timeout=10.0, what="20 ticks on disk")
        size1 = os.path.getsize(path)
        assert size1 > size0
        live = Recording.open(path)
        assert live.damaged and len(live.control_arrays()["t"]) == 20
        for i in range(20, 40):
            rec.control(ticks["t"][i], *(ticks[f][i] for f in FIELDS))
        rec.event(0.5, "goal", kind="goal")
        time.sleep(0.4)
        assert os.path.getsize(path) > size1
        assert _nonseeking_count(path, "/control") == 40
        assert rec.stats()["bytes"] == os.path.getsize(path)
    finally:
        rec.close()
    r = Recording.open(path)
    assert not r.damaged and len(r.control_arrays()["t"]) == 40 and len(r.events()) == 1


@pytest.mark.unit
def test_writer_thread_error_is_reraised(tmp_path):
    path = tmp_path / "full.mcap"
    rec = Recorder(path, {}, flush_interval_s=0.05)

    def disk_full(*a, **k):
        raise OSError(28, "No space left on device")

    rec._writer.add_message = disk_full  # simulate a failing disk under the writer thread
    rec.event(0.0, "boom")
    deadline = time.monotonic() + 2.0
    def write_until_it_fails():
        while time.monotonic() < deadline:
            rec.event(0.1, "again")
            time.sleep(0.01)

    with pytest.raises(RecordingError) as ei:
        write_until_it_fails()
    assert str(path) in str(ei.value) and "No space left" in str(ei.value)
    with pytest.raises(RecordingError):  # and stays raised
        rec.control(0.2, [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0], [0, 0, 0])
    rec.close()  # already reported: close does not raise again


@pytest.mark.unit
def test_writer_error_raised_by_close_if_unreported(tmp_path):
    rec = Recorder(tmp_path / "x.mcap", {})
    rec._writer.finish = lambda: (_ for _ in ()).throw(OSError(28, "No space left on device"))
    with pytest.raises(RecordingError, match="No space left"):
        rec.close()
    rec.close()


@pytest.mark.unit
@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_disk_full_at_open():
    with pytest.raises(RecordingError, match="/dev/full"):
        Recorder("/dev/full", {})
    # The device is not the recorder's to remove (as root, an unlink of it succeeds: an earlier recorder took
    # every path it had opened for its own and removed /dev/full from the machine)
    assert os.path.exists("/dev/full")


class _FullDiskWriter:
    """mcap's Writer on a disk that fills at the header."""

    def __init__(self, *a, **kw):
        pass

    def start(self, *a, **kw):
        raise OSError(28, "No space left on device")


@pytest.mark.unit
def test_a_failed_open_removes_only_a_file_it_created(tmp_path, monkeypatch):
    import console.recording.writer as writer

    monkeypatch.setattr(writer, "Writer", _FullDiskWriter)
    new = tmp_path / "new.mcap"
    with pytest.raises(RecordingError, match="No space left"):
        Recorder(new, {})
    assert not new.exists()          # a partial header of its own is no recording
    old = tmp_path / "old.mcap"
    old.write_bytes(b"someone else's")
    with pytest.raises(RecordingError, match="No space left"):
        Recorder(old, {})
    assert old.exists()              # overwritten as asked, never removed


@pytest.mark.unit
def test_13000_ticks_all_written_and_read_back(tmp_path):
    """13,000 ticks, N = 6, through the writer thread: every tick is in the file, in order. (How fast: the
    recordings benchmark, `./dev bench recordings`, not a timed test.)"""
    ticks = make_ticks(13000, 6)
    rows = [tuple(ticks[f][i] for f in FIELDS) for i in range(13000)]
    rec = Recorder(tmp_path / "perf.mcap", CONFIG)
    for t, row in zip(ticks["t"].tolist(), rows):
        rec.control(t, *row)
    rec.close()
    assert rec.stats()["ticks"] == 13000
    a = Recording.open(tmp_path / "perf.mcap").control_arrays()
    assert len(a["t"]) == 13000 and np.all(np.diff(a["t"]) > 0)
    assert np.allclose(a["t"], ticks["t"])


@pytest.mark.process
def test_unclosed_recorder_is_finished_at_exit(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "atexit.mcap"
    code = (
        "from console.recording import Recorder\n"
        f"rec = Recorder({str(path)!r}, {{'a': 1}})\n"
        "for i in range(500):\n"
        "    rec.control(i * 0.01, [i, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 2], [0, 0, 0])\n"
    )
    root = str(Path(__file__).resolve().parents[2])
    subprocess.run([sys.executable, "-c", code], check=True, cwd=root, timeout=30)
    r = Recording.open(path)
    assert not r.damaged and len(r.control_arrays()["t"]) == 500
