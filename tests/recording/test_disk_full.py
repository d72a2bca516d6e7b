"""Disk full (issue 18, item 5b): while the disk is full no new recording file is opened more often than once a
minute (console.loop.control.DISK_FULL_RETRY_S; other failures retry every RECORDER_RETRY_S), and a recording that
failed before its first tick, or while writing its header, leaves no empty file behind.

The pacing on the loop stepped by hand (an injected factory that fails as a full disk does); the files with a real
Recorder and a real `tugswarm serve` on a 2 MB tmpfs (this machine's tests run as root: `mount -t tmpfs`)."""

import os
import subprocess
import threading
import time

import pytest

import console.loop.control as loop_mod
from console.loop.control import ControlLoop
from console.recording import Recorder, RecordingError
from engine import load_scenario


class _Failing:
    path = None

    def __init__(self, err):
        self.err = err

    def control(self, *a, **k):
        raise self.err

    def event(self, *a, **k):
        raise self.err

    def scene(self, *a, **k):
        raise self.err

    def close(self):
        pass


@pytest.mark.parametrize(("err", "every"), [(OSError(28, "No space left on device"), loop_mod.DISK_FULL_RETRY_S),
                                        (OSError(13, "Permission denied"), loop_mod.RECORDER_RETRY_S)])
@pytest.mark.unit
def test_new_files_at_most_once_a_minute_while_the_disk_is_full(err, every):
    assert loop_mod.DISK_FULL_RETRY_S >= 60.0
    calls = []

    def factory():
        calls.append(time.monotonic())
        raise err

    loop = ControlLoop(load_scenario("paper-sim"), rate_hz=50.0, recorder=_Failing(err), recorder_factory=factory)
    loop.step()
    assert loop.recorder is None and any(a.startswith("recording stopped") for a in loop.snapshot.alarms)
    ahead = loop.recording.retry_at - loop.clock.now()   # the loop's own clock (console.loop.clock)
    assert every - 1.0 < ahead <= every
    assert any(f"every {every:g} s" in e["message"] for e in loop.snapshot.events)
    for _ in range(20):
        loop.step()
    assert calls == []
    loop.recording.retry_at = 0.0                  # the minute is up
    loop.step()
    assert len(calls) == 1
    ahead = loop.recording.retry_at - loop.clock.now()   # the loop's own clock (console.loop.clock)
    assert every - 1.0 < ahead <= every       # the failed open waits as long again
    for _ in range(20):
        loop.step()
    assert len(calls) == 1


def _mount_tmpfs(path, size="2m"):
    path.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True,
                       text=True)
    assert p.returncode == 0, f"mount -t tmpfs (these tests run as root here): {p.stderr.strip()}"
    return path


def _fill(folder, leave: int) -> None:
    st = os.statvfs(folder)
    free = st.f_bavail * st.f_frsize
    with open(folder / "filler.bin", "wb") as f:
        f.write(b"\0" * max(0, free - leave))


@pytest.fixture
def tmpfs(tmp_path):
    mp = _mount_tmpfs(tmp_path / "small")
    try:
        yield mp
    finally:
        subprocess.run(["umount", "-l", str(mp)], capture_output=True)


@pytest.mark.unit
def test_a_recorder_that_cannot_write_its_header_leaves_no_file(tmpfs):
    _fill(tmpfs, leave=0)
    sc = load_scenario("paper-sim")
    with pytest.raises(RecordingError, match="No space left on device"):
        Recorder(tmpfs / "full.mcap", sc.to_dict())
    assert not (tmpfs / "full.mcap").exists()


@pytest.mark.process
def test_serve_on_a_full_disk_opens_no_new_file_within_the_minute_and_leaves_no_empty_one(serve, tmpfs):
    _fill(tmpfs, leave=96 * 1024)
    srv = serve(recordings=tmpfs, rate=50.0, speed=10)   # the retry pacing runs on mission time: 10x here
    srv.wait_ready()
    c = srv.client
    seen: set[str] = set()
    stop = threading.Event()

    def watch():                              # every name that appears in the folder, however briefly
        while not stop.is_set():
            seen.update(p.name for p in tmpfs.glob("*.mcap"))
            time.sleep(0.01)

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:
            s = c.get("/api/state").json()
            if any("No space left on device" in a for a in s["alarms"]):
                break
            time.sleep(0.1)
        else:
            pytest.fail("the recording never filled the 96 KiB left")
        assert any("every 60 s" in e["message"] for e in s["events"] if e["kind"] == "recording"), s["events"]
        t1 = s["t"]
        # 40 s of mission (4 s here): the old pacing opened a new file every few seconds; the loop goes on.
        t2 = t1
        while t2 < t1 + 40.0 and time.monotonic() - t0 < 120:
            time.sleep(0.2)
            t2 = c.get("/api/state").json()["t"]
        s = c.get("/api/state").json()
        assert s["t"] > t1 + 40.0
        assert any("No space left on device" in a for a in s["alarms"])
    finally:
        stop.set()
        th.join(2)
    assert len(seen) == 1, seen               # the first recording only: no new file within the minute
    empty = [p.name for p in tmpfs.glob("*.mcap") if p.stat().st_size == 0]
    assert not empty, empty
