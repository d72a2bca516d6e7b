"""The recorder: one writer thread owns the mcap Writer (the contract: console.recording.schema)."""

from __future__ import annotations

import atexit
import collections
import contextlib
import datetime as _dt
import os
import sys
import threading
import time
import warnings
import weakref
from pathlib import Path

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from .schema import (
    CHUNK_SIZE,
    CONFIG_SCHEMA,
    CONTROL_SCHEMA,
    ENVIRONMENT_SCHEMA,
    FORMAT_ID,
    FRAME_TRANSFORM_SCHEMA,
    LEVELS,
    LOG_SCHEMA,
    ROUTE_SCHEMA,
    SCENE_UPDATE_SCHEMA,
    TOPIC_CONFIG,
    TOPIC_CONTROL,
    TOPIC_ENVIRONMENT,
    TOPIC_EVENTS,
    TOPIC_ROUTE,
    TOPIC_ROUTE_LINES,
    TOPIC_SCENE,
    TOPIC_TF,
    RecordingError,
    _deep_copy,
    _encoder,
    _ndarray,
    _ns,
    _one_line,
    control_message,
    environment_message,
    log_message,
    route_lines,
    route_message,
    scene_from_config,
    scene_update,
    tf_message,
    with_tug_ids,
)


def open_output(path: str | os.PathLike) -> Path:
    """Check that a recording can be written at ``path`` before a run starts.

    Creates missing parent directories. Returns the path (a ``Path``). Raises
    :class:`RecordingError` with a one-line message naming the path otherwise. An
    existing file is not modified (it will be overwritten by :class:`Recorder`).
    """
    p = Path(os.fspath(path)).expanduser()
    if str(p) in ("", "."):
        raise RecordingError(f"cannot write recording to {str(path)!r}: empty path")
    if p.is_dir():
        raise RecordingError(f"cannot write recording to {p}: it is a directory")
    parent = p.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RecordingError(
            f"cannot write recording to {p}: cannot create directory {parent}: {_one_line(e)}"
        ) from None
    if not parent.is_dir():
        raise RecordingError(f"cannot write recording to {p}: {parent} is not a directory")
    existed = p.exists()
    try:
        with open(p, "ab"):
            pass
    except OSError as e:
        raise RecordingError(f"cannot write recording to {p}: {_one_line(e)}") from None
    if not existed:
        try:
            p.unlink()
        except OSError:
            pass
    return p


def default_recording_path(directory: str | os.PathLike = "recordings", prefix: str = "sim") -> Path:
    """``<directory>/<prefix>-YYYYmmdd-HHMMSS.mcap`` (local time); ``-2``, ``-3``... is
    appended if that name is taken. Does not create anything."""
    d = Path(os.fspath(directory)).expanduser()
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    candidate = d / f"{prefix}-{stamp}.mcap"
    k = 2
    while candidate.exists():
        candidate = d / f"{prefix}-{stamp}-{k}.mcap"
        k += 1
    return candidate


# --------------------------------------------------------------------------- writer

_CONTROL, _BLOCK, _EVENT, _SCENE, _ENV, _ROUTE = 0, 1, 2, 3, 4, 5


_live_recorders: weakref.WeakSet[Recorder] = weakref.WeakSet()


@atexit.register
def _close_live_recorders() -> None:  # pragma: no cover - interpreter shutdown
    for rec in list(_live_recorders):
        try:
            rec.close()
        except Exception as e:
            print(f"tugswarm: {e}", file=sys.stderr)


class Recorder:
    """Record a run to an MCAP file (see the module docstring for the contract).

    ``control()``, ``control_block()`` and ``event()`` only copy their arguments and
    append to a queue; a writer thread encodes and writes.  They may be called from
    any thread.  An error of the writer thread (e.g. disk full) is kept and raised,
    as :class:`RecordingError` naming the path, by the next call (and by ``close``).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        config: dict,
        *,
        flush_interval_s: float = 1.0,
        queue_max: int = 50_000,
        config_time_s: float = 0.0,
        chunk_size: int = CHUNK_SIZE,
    ):
        if not (flush_interval_s > 0):
            raise ValueError("flush_interval_s must be > 0")
        if queue_max < 1:
            raise ValueError("queue_max must be >= 1")
        if not isinstance(config, dict):
            raise TypeError(f"config must be a dict, not {type(config).__name__}")
        p = Path(os.fspath(path)).expanduser()
        config = with_tug_ids(config)   # which tug each per-tick column is (see config_tug_ids)
        try:
            config_bytes = _encoder.encode(config)
        except (TypeError, NotImplementedError, ValueError, OverflowError) as e:
            raise RecordingError(f"config for recording {p} is not JSON-serializable: {_one_line(e)}") from None
        self.path = open_output(p)
        self._flush_interval = float(flush_interval_s)
        self._queue_max = int(queue_max)
        self._q: collections.deque = collections.deque()
        self._stop = threading.Event()
        self._close_lock = threading.Lock()
        self._closed = False
        self._error: RecordingError | None = None
        self._error_reported = False
        self._messages = 0
        self._ticks = 0
        self._events = 0
        self._bytes = 0
        self._seq = 0
        self._created = False   # only a file this recorder created is ever removed (never /dev/full, say)
        try:
            try:
                self._file = open(self.path, "xb")  # noqa: SIM115 (open for the recording's life; closed by close())
                self._created = True
            except FileExistsError:
                self._file = open(self.path, "wb")  # noqa: SIM115 (an existing file is overwritten, never removed)
            w = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD,
                       index_types=IndexType.ALL)
            w.start(profile="", library=f"{FORMAT_ID}; {LIBRARY_IDENTIFIER}")
            sid = w.register_schema(CONFIG_SCHEMA["title"], "jsonschema", _encoder.encode(CONFIG_SCHEMA))
            self._ch_config = w.register_channel(TOPIC_CONFIG, "json", sid)
            sid = w.register_schema(FRAME_TRANSFORM_SCHEMA["title"], "jsonschema",
                                    _encoder.encode(FRAME_TRANSFORM_SCHEMA))
            self._ch_tf = w.register_channel(TOPIC_TF, "json", sid)
            sid = w.register_schema(CONTROL_SCHEMA["title"], "jsonschema", _encoder.encode(CONTROL_SCHEMA))
            self._ch_control = w.register_channel(TOPIC_CONTROL, "json", sid)
            sid = w.register_schema(LOG_SCHEMA["title"], "jsonschema", _encoder.encode(LOG_SCHEMA))
            self._ch_events = w.register_channel(TOPIC_EVENTS, "json", sid)
            sid = scene_sid = w.register_schema(SCENE_UPDATE_SCHEMA["title"], "jsonschema",
                                                _encoder.encode(SCENE_UPDATE_SCHEMA))
            self._ch_scene = w.register_channel(TOPIC_SCENE, "json", sid)
            sid = w.register_schema(ENVIRONMENT_SCHEMA["title"], "jsonschema", _encoder.encode(ENVIRONMENT_SCHEMA))
            self._ch_env = w.register_channel(TOPIC_ENVIRONMENT, "json", sid)
            sid = w.register_schema(ROUTE_SCHEMA["title"], "jsonschema", _encoder.encode(ROUTE_SCHEMA))
            self._ch_route = w.register_channel(TOPIC_ROUTE, "json", sid)
            self._ch_route_lines = w.register_channel(TOPIC_ROUTE_LINES, "json", scene_sid)
            ns = _ns(config_time_s)
            w.add_message(self._ch_config, ns, config_bytes, ns, 0)
            scene0 = scene_from_config(config, config_time_s)
            if scene0 is not None:
                w.add_message(self._ch_scene, ns, _encoder.encode(scene0), ns, 0)
            w.flush()  # schemas, channels and config reach disk in a chunk of their own
            self._bytes = self._file.tell()
        except OSError as e:
            try:
                self._file.close()
            except Exception:
                pass
            if self._created:   # a partial header is no recording (disk full)
                with contextlib.suppress(OSError):
                    os.unlink(self.path)
            raise RecordingError(f"cannot write recording to {self.path}: {_one_line(e)}") from None
        self._messages = 1
        self._writer = w
        self._thread = threading.Thread(target=self._run, name=f"mcap-writer:{self.path.name}", daemon=True)
        self._thread.start()
        _live_recorders.add(self)

    # ---------------------------------------------------------------- producer side

    def control(self, t, pose, pose_desired, velocity, wrench_command, wrench_allocated,
                thrust, drag_estimate, **extra) -> None:
        """Record one control tick (writes /control and /tf). Arrays or sequences."""
        if self._error is not None or self._closed:
            self._raise_state()
        if not t >= 0.0:
            raise ValueError(f"sim time must be finite and >= 0, got {t!r}")
        q = self._q
        if len(q) >= self._queue_max:
            self._backpressure()
        nd = _ndarray
        q.append((
            _CONTROL, t,
            pose.tolist() if type(pose) is nd else list(pose),
            pose_desired.tolist() if type(pose_desired) is nd else list(pose_desired),
            velocity.tolist() if type(velocity) is nd else list(velocity),
            wrench_command.tolist() if type(wrench_command) is nd else list(wrench_command),
            wrench_allocated.tolist() if type(wrench_allocated) is nd else list(wrench_allocated),
            thrust.tolist() if type(thrust) is nd else list(thrust),
            drag_estimate.tolist() if type(drag_estimate) is nd else list(drag_estimate),
            {k: _deep_copy(v) for k, v in extra.items()} if extra else None,
        ))

    def control_block(self, t, pose, pose_desired, velocity, wrench_command, wrench_allocated,
                      thrust, drag_estimate, **extra) -> None:
        """Record K ticks at once: ``t`` has shape (K,), every other argument has a
        leading axis of length K (``pose`` (K, 3), ``thrust`` (K, N), ...; extra fields
        too).  Same file content as K ``control()`` calls."""
        if self._error is not None or self._closed:
            self._raise_state()
        ta = np.array(t, dtype=float).reshape(-1)
        k = ta.shape[0]
        if k == 0:
            return
        if not np.all(ta >= 0.0):
            raise ValueError("sim times must be finite and >= 0")
        arrays = []
        for name, a in (("pose", pose), ("pose_desired", pose_desired), ("velocity", velocity),
                        ("wrench_command", wrench_command), ("wrench_allocated", wrench_allocated),
                        ("thrust", thrust), ("drag_estimate", drag_estimate)):
            a = np.array(a, dtype=float)  # copy
            if a.ndim != 2 or a.shape[0] != k:
                raise ValueError(f"{name} must have shape ({k}, n), got {a.shape}")
            arrays.append(a)
        ex = None
        if extra:
            ex = {}
            for name, a in extra.items():
                a = np.array(a)
                if a.ndim < 1 or a.shape[0] != k:
                    raise ValueError(f"{name} must have a leading axis of length {k}, got {a.shape}")
                ex[name] = a
        if len(self._q) >= self._queue_max:
            self._backpressure()
        self._q.append((_BLOCK, ta, arrays, ex))

    def event(self, t, message: str, *, kind: str = "info", level: int | str = 2) -> None:
        """Record an event on /events (foxglove.Log; ``kind`` goes to ``name``)."""
        if self._error is not None or self._closed:
            self._raise_state()
        if isinstance(level, str):
            try:
                level = LEVELS[level.upper()]
            except KeyError:
                raise ValueError(f"unknown log level {level!r}") from None
        level = int(level)
        if not 0 <= level <= 5:
            raise ValueError(f"log level must be 0..5, got {level}")
        if not t >= 0.0:
            raise ValueError(f"sim time must be finite and >= 0, got {t!r}")
        self._q.append((_EVENT, float(t), str(message), str(kind), level))

    def scene(self, t, hull, tugs) -> None:
        """Record the hull and tug layout on /scene (foxglove.SceneUpdate); call when the layout changes.
        `tugs`: dicts with x, y, alpha_deg (body frame), optionally id."""
        if self._error is not None or self._closed:
            self._raise_state()
        self._q.append((_SCENE, float(t), scene_update(t, hull, [dict(x) for x in tugs])))

    def environment(self, t, env: dict, true_load=None) -> None:
        """Record the environment estimate on /environment (tugswarm.Environment): `env` an
        engine.capability.environment_report dict, `true_load` the simulated plant's (Fx, Fy, Mz) or None."""
        if self._error is not None or self._closed:
            self._raise_state()
        if not t >= 0.0:
            raise ValueError(f"sim time must be finite and >= 0, got {t!r}")
        self._q.append((_ENV, float(t), environment_message(t, env, true_load)))
    def route(self, t, state: dict) -> None:
        """Record a route's state (a JSON-ready dict: GET /api/route's fields and `change`) on /route."""
        if self._error is not None or self._closed:
            self._raise_state()
        self._q.append((_ROUTE, float(t), route_message(t, _deep_copy(state))))

    def stats(self) -> dict[str, int]:
        """Counters: messages written to the writer, ticks, events, bytes on disk
        (as of the last flush), items still queued."""
        return {
            "messages": self._messages,
            "ticks": self._ticks,
            "events": self._events,
            "bytes": self._bytes,
            "queued": len(self._q),
        }

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Drain the queue, write the summary and footer, close the file. Idempotent.
        Raises the writer thread's error if it has not been raised yet."""
        with self._close_lock:
            already = self._closed
            self._closed = True
        if not already:
            self._stop.set()
            self._thread.join()
            _live_recorders.discard(self)
            if self._error is not None and self._ticks == 0 and self._created:
                # It failed before its first tick (the disk was full): nothing worth keeping, an empty file
                # would only be listed as damaged.
                with contextlib.suppress(OSError):
                    os.unlink(self.path)
        if self._error is not None and not self._error_reported:
            self._error_reported = True
            raise self._error

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
            return
        try:
            self.close()
        except RecordingError as e:  # the original exception matters more
            warnings.warn(str(e), RuntimeWarning, stacklevel=2)

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"<Recorder {self.path} {state} {self._ticks} ticks>"

    def _raise_state(self) -> None:
        if self._error is not None:
            self._error_reported = True
            raise self._error
        raise RecordingError(f"recording {self.path} is closed")

    def _backpressure(self) -> None:
        low = self._queue_max // 2
        while len(self._q) > low:
            if self._error is not None:
                self._raise_state()
            if not self._thread.is_alive():
                break
            time.sleep(0.001)

    # ---------------------------------------------------------------- writer thread

    def _run(self) -> None:
        q = self._q
        popleft = q.popleft
        w = self._writer
        poll = min(0.01, self._flush_interval / 4.0)
        flush_interval = self._flush_interval
        last_flush = time.monotonic()
        dirty = False
        mono = time.monotonic
        try:
            while True:
                stopping = self._stop.is_set()  # read before draining: nothing queued before close() is missed
                n = 0
                while q:
                    item = popleft()
                    kind = item[0]
                    if kind == _CONTROL:
                        self._write_control(*item[1:])
                    elif kind == _BLOCK:
                        self._write_block(*item[1:])
                    elif kind in (_SCENE, _ENV):
                        ns = _ns(item[1])
                        w.add_message(self._ch_scene if kind == _SCENE else self._ch_env, ns,
                                      _encoder.encode(item[2]), ns, 0)
                        self._messages += 1
                    elif kind == _ROUTE:
                        ns = _ns(item[1])
                        w.add_message(self._ch_route, ns, _encoder.encode(item[2]), ns, 0)
                        w.add_message(self._ch_route_lines, ns, _encoder.encode(route_lines(item[1], item[2])), ns, 0)
                        self._messages += 2
                    else:
                        self._write_event(*item[1:])
                    n += 1
                    if (n & 255) == 0 and mono() - last_flush >= flush_interval:
                        w.flush()
                        self._bytes = self._file.tell()
                        last_flush = mono()
                if n:
                    dirty = True
                if stopping:
                    break
                now = mono()
                if dirty and now - last_flush >= flush_interval:
                    w.flush()
                    self._bytes = self._file.tell()
                    last_flush = now
                    dirty = False
                self._stop.wait(poll)
            w.finish()
            self._file.flush()
            self._bytes = self._file.tell()
            self._file.close()
        except BaseException as e:
            self._error = RecordingError(
                f"recording {self.path} failed in the writer thread: {type(e).__name__}: {_one_line(e)}"
            )
            self._error.__cause__ = e
            try:
                self._file.close()
            except Exception:
                pass

    def _write_control(self, t, pose, pose_desired, velocity, wrench_command, wrench_allocated,
                       thrust, drag_estimate, extra) -> None:
        t = float(t)
        ns = int(round(t * 1e9))
        enc = _encoder.encode
        seq = self._seq = self._seq + 1
        w = self._writer
        w.add_message(self._ch_control, ns, enc(control_message(t, pose, pose_desired, velocity, wrench_command,
                                                                wrench_allocated, thrust, drag_estimate, extra)),
                      ns, seq)
        w.add_message(self._ch_tf, ns, enc(tf_message(ns, pose)), ns, seq)
        self._messages += 2
        self._ticks += 1

    def _write_block(self, ta, arrays, extra) -> None:
        cols = [a.tolist() for a in arrays]
        names = list(extra) if extra else []
        ecols = [extra[k].tolist() for k in names] if extra else []
        ts = ta.tolist()
        wc = self._write_control
        for i, t in enumerate(ts):
            ex = {k: c[i] for k, c in zip(names, ecols)} if names else None
            wc(t, cols[0][i], cols[1][i], cols[2][i], cols[3][i], cols[4][i], cols[5][i], cols[6][i], ex)

    def _write_event(self, t, message, kind, level) -> None:
        ns = int(round(t * 1e9))
        self._writer.add_message(self._ch_events, ns, _encoder.encode(log_message(ns, message, kind, level)), ns, 0)
        self._messages += 1
        self._events += 1


# --------------------------------------------------------------------------- reader
