"""The loop's recording, supervised: one part composed into ControlLoop (`loop.recording`).

It holds the current Recorder (None while recording is stopped), the factory that opens new ones and the live
taps (Foxglove) that get every message too. Every call into them is contained: a failing write, a writer that
stopped draining, or a recordings folder that was deleted, replaced or turned unwritable stops the recording
with an alarm ("recording stopped: <reason>"), and the loop goes on without it; given a factory, a new recording
file is tried every RECORDER_RETRY_S, or DISK_FULL_RETRY_S while the disk is full. A recorder let go of is closed
on a thread of its own (its writer may be stuck on a sick disk; the loop never waits for it). Deleting a recording
(DeleteRecording, a command of the station in command) is refused for the file being written.

Runs on the loop thread only, except `close()` (after the loop stopped).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .clock import Clock
from .commands import DeleteRecording, Refused

__all__ = [
    "DISK_FULL_RETRY_S",
    "FOLDER_CHECK_S",
    "RECORDER_RETRY_S",
    "WRITER_BACKLOG_S",
    "RecorderSupervisor",
    "reason_of",
]

RECORDER_RETRY_S = 5.0   # after a recording failure, try the factory again this often
DISK_FULL_RETRY_S = 60.0  # ... but while the disk is full, a new recording file at most once a minute
_DISK_FULL = ("No space left on device", "Disk quota exceeded")
FOLDER_CHECK_S = 1.0     # how often the recording's folder is checked (exists, same folder, writable)
WRITER_BACKLOG_S = 30.0  # a recording writer this many seconds behind counts as stuck


def reason_of(e: BaseException) -> str:
    """One line for an alarm: the OS's words for an OSError (also behind a RecordingError), else the message."""
    for x in (e, e.__cause__, e.__context__):
        if isinstance(x, OSError) and x.strerror:
            return x.strerror
    text = " ".join(str(e).split())
    return text or type(e).__name__


def _retry_s(reason: str) -> float:
    return DISK_FULL_RETRY_S if any(d in reason for d in _DISK_FULL) else RECORDER_RETRY_S


def _close_quietly(rec: Any) -> None:
    try:
        rec.close()
    except Exception:
        pass


class RecorderSupervisor:
    """`record(method, ...)` for every message; `check()` once a tick; `alarm` while recording is stopped.

    `event(kind, message, level)` is the loop's event log (it records through `record`); `write_scene()` writes
    the scene header into a new recording file; `rate_hz` sizes the backlog that counts as a stuck writer."""

    def __init__(self, clock: Clock, rate_hz: float, *, event: Callable[[str, str, int], None],
                 write_scene: Callable[[], None], recorder: Any = None,
                 factory: Callable[[], Any] | None = None) -> None:
        self.clock = clock
        self.rate_hz = float(rate_hz)
        self._event = event
        self._write_scene = write_scene
        self.recorder = recorder
        self.factory = factory
        self.taps: list = []          # live feeds with the Recorder's control/event/scene methods (Foxglove)
        self.alarm: str | None = None
        self.retry_at = 0.0           # clock.now() of the next factory() attempt
        self._check_at = 0.0          # ... of the next recordings-folder check
        self._where: tuple[int, int, int, int] | None = None   # (st_dev, st_ino) of the folder, then of the file
        self._closers: list[threading.Thread] = []

    def record(self, method: str, *args: Any, **kw: Any) -> None:
        for tap in self.taps:  # live feeds (Foxglove): O(1) appends that never block; a fault in one is dropped
            try:
                getattr(tap, method)(*args, **kw)
            except Exception:
                pass
        rec = self.recorder
        if rec is None:
            return
        try:
            getattr(rec, method)(*args, **kw)
        except Exception as e:
            self.failed(reason_of(e))

    def failed(self, reason: str) -> None:
        """Stop recording (the alarm, an event; the recorder closed aside); the factory is tried again later."""
        rec, self.recorder = self.recorder, None
        self._where = None
        self.alarm = f"recording stopped: {reason}"
        every = _retry_s(reason)
        self.retry_at = self.clock.now() + every
        path = getattr(rec, "path", None)
        retry = (f"; trying a new recording file every {every:g} s" if self.factory is not None
                 else "; the console goes on without recording")
        self._event("recording", self.alarm + (f" ({path})" if path is not None else "") + retry, 4)
        if rec is not None:
            self._close_later(rec)

    def _close_later(self, rec: Any) -> None:
        th = threading.Thread(target=_close_quietly, args=(rec,), name="recorder-close", daemon=True)
        th.start()
        self._closers = [t for t in self._closers if t.is_alive()] + [th]

    def open(self, why: str) -> bool:
        """A new recording from the factory ("start", "retry", "reset"). False (alarm kept or raised) if it
        cannot be opened."""
        self.retry_at = self.clock.now() + RECORDER_RETRY_S
        assert self.factory is not None   # callers check
        try:
            rec = self.factory()
        except Exception as e:
            reason = reason_of(e)
            self.retry_at = self.clock.now() + _retry_s(reason)
            alarm = f"recording stopped: {reason}"
            if self.alarm != alarm:
                self.alarm = alarm
                self._event("recording", f"{alarm}: cannot open a new recording file", 4)
            return False
        self.recorder = rec
        self._where = None
        self._check_at = 0.0
        if why != "start":
            self._write_scene()
        if self.recorder is not rec:  # failed at once
            return False
        was, self.alarm = self.alarm, None
        path = getattr(rec, "path", None)
        if was is not None:
            self._event("recording", f"recording resumed in {path} (after: {was})", 2)
        elif why == "reset":
            self._event("recording", f"recording continues in a new file: {path}", 2)
        return True

    def new_timeline(self) -> None:
        """A sim reset: this recording ends; the next file starts with the new timeline (or, without a factory,
        recording stops rather than mix two timelines in one file)."""
        old, self.recorder = self.recorder, None
        if old is not None:
            self._close_later(old)
        if self.factory is not None:
            self.open("reset")
        elif old is not None:
            self.alarm = "recording stopped: sim reset (no recorder factory to open a new file)"

    def check(self) -> None:
        """Once a tick: retry a stopped recording; about once a second, check the recording's folder (a deleted
        folder's open file takes writes silently, so the writer would never notice)."""
        now = self.clock.now()
        rec = self.recorder
        if rec is None:
            if self.factory is not None and self.alarm is not None and now >= self.retry_at:
                self.open("retry")
            return
        if now < self._check_at:
            return
        self._check_at = now + FOLDER_CHECK_S
        try:  # a writer that stopped draining would soon block the loop in the recorder's backpressure
            queued = int(rec.stats()["queued"]) if hasattr(rec, "stats") else 0
        except Exception:
            queued = 0
        if queued > WRITER_BACKLOG_S * self.rate_hz * 2:
            return self.failed(f"the recording's writer is stuck ({queued} messages queued)")
        path = getattr(rec, "path", None)
        if path is None:
            return
        folder = os.path.dirname(os.path.abspath(os.fspath(path)))
        try:
            st = os.stat(folder)
            fst = os.stat(path)
        except FileNotFoundError:
            return self.failed(f"the recordings folder {folder} or the file in it was deleted")
        except OSError as e:
            return self.failed(f"recordings folder {folder}: {reason_of(e)}")
        where = (st.st_dev, st.st_ino, fst.st_dev, fst.st_ino)
        if self._where is None:
            self._where = where
        elif where != self._where:
            return self.failed(f"the recordings folder {folder} was replaced or the file was moved")
        if not os.access(folder, os.W_OK):
            return self.failed(f"the recordings folder {folder} is not writable")

    def delete(self, c: DeleteRecording) -> dict:
        """DeleteRecording (authority checked by the loop before): any recording but the one being written."""
        rec = self.recorder
        p = Path(c.path)
        if rec is not None and not getattr(rec, "closed", True):
            try:
                same = Path(rec.path).resolve() == p.resolve()
            except OSError:
                same = False
            if same:
                raise Refused(409, f"{c.name} is being recorded now")
        try:
            os.unlink(p)
        except FileNotFoundError:
            raise Refused(404, f"no recording named {c.name}") from None
        except OSError as e:
            raise Refused(500, f"cannot delete {c.name}: {e.strerror or e}") from None
        self._event("recording", f"recording {c.name} deleted by {c.station}", 3)
        return {"deleted": c.name, "station": c.station}

    def close(self, timeout: float = 10.0) -> None:
        """Close the current recording and wait (up to `timeout`) for those let go of to be closed (after the
        loop stopped; errors are swallowed: they were alarms already)."""
        rec, self.recorder = self.recorder, None
        if rec is not None:
            _close_quietly(rec)
        end = time.monotonic() + timeout
        for th in self._closers:
            th.join(max(0.0, end - time.monotonic()))
