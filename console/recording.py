"""Recording a run to MCAP, and reading it back.

Recording contract (public; other modules and later tools rely on it)
--------------------------------------------------------------------
* MCAP file, profile ``""``, zstd-compressed chunks of 64 KiB, full indexes and
  summary (statistics, chunk and message indexes), openable in Foxglove.
* All ``log_time`` / ``publish_time`` values are nanoseconds of SIM time,
  ``int(round(t * 1e9))``.
* Topics (all JSON message encoding, ``jsonschema`` schema encoding):

  ``/config``   schema ``tugswarm.Config`` (permissive object). One message at the
                start (log_time = ``config_time_s``, default 0): the dict the caller
                gave (scenario, hull polygon, tug contacts, limits, gains, ...).
  ``/tf``       schema ``foxglove.FrameTransform``. One per control tick:
                world -> barge, translation (x, y, 0), rotation = yaw quaternion
                (0, 0, sin(psi/2), cos(psi/2)).
  ``/control``  schema ``tugswarm.Control``. One per control tick, fields
                ``t`` [s], ``pose`` [x, y, psi], ``pose_desired`` [x, y, psi],
                ``velocity`` [u, v, r] (body frame), ``wrench_command`` [Fx, Fy, Mz],
                ``wrench_allocated`` [Fx, Fy, Mz], ``thrust`` [u_1..u_N],
                ``drag_estimate`` [Xu, Yv, Nr]; extra fields are allowed (e.g.
                saturation flags, contact mask). Plot in Foxglove as
                ``/control.thrust[0]``. Non-finite floats are written as ``null``.
  ``/scene``    schema ``foxglove.SceneUpdate``: the hull and the tugs, at the start and on every layout
                change. Its ``tugs`` entity's metadata says which tug each per-tick column is:
                ``layout`` (JSON: one {id, name, x, y, alpha_deg, u_max, enabled} per column, in
                column order) and ``tug_ids`` (JSON: the ids in column order).
  ``/events``   schema ``foxglove.Log``: timestamp, level (1 DEBUG, 2 INFO,
                3 WARNING, 4 ERROR, 5 FATAL), message, ``name`` = machine-readable
                kind ("goal", "refusal", "saturation", "closure", "info", ...),
                file "", line 0.

* The /config chunk is flushed right after the file is opened, and the writer
  flushes (closes the open chunk and flushes the file) at least every
  ``flush_interval_s`` of wall time, so a killed process loses at most about
  that much; :meth:`Recording.open` reads such an unfinished file (``damaged``).

Threading: the mcap ``Writer`` is not thread-safe, so one writer thread owns it
and is fed through a ``collections.deque``.  The producer (the control loop) only
copies its arguments into a tuple of floats/lists and appends it; JSON encoding
(msgspec) and MCAP chunking/compression happen in the writer thread.
"""

from __future__ import annotations

import atexit
import collections
import datetime as _dt
import io
import json
import math
import os
import sys
import threading
import time
import warnings
import weakref
from pathlib import Path
from typing import Any, Iterator

import msgspec
import numpy as np
from mcap.reader import make_reader
from mcap.records import Channel, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

__all__ = [
    "RecordingError",
    "Recorder",
    "Recording",
    "open_output",
    "default_recording_path",
    "CHUNK_SIZE",
    "TOPIC_CONFIG",
    "TOPIC_TF",
    "TOPIC_CONTROL",
    "TOPIC_EVENTS",
    "TOPIC_SCENE",
    "SCENE_UPDATE_SCHEMA",
    "scene_update",
    "recover",
    "CONTROL_FIELDS",
    "FRAME_TRANSFORM_SCHEMA",
    "LOG_SCHEMA",
    "CONTROL_SCHEMA",
    "CONFIG_SCHEMA",
    "encode_json",
    "control_message",
    "tf_message",
    "log_message",
    "scene_from_config",
]

FORMAT_ID = "tugswarm-recording/1"
CHUNK_SIZE = 64 * 1024
MCAP_MAGIC = b"\x89MCAP0\r\n"

TOPIC_CONFIG = "/config"
TOPIC_TF = "/tf"
TOPIC_CONTROL = "/control"
TOPIC_EVENTS = "/events"
TOPIC_SCENE = "/scene"

WORLD_FRAME = "world"
BARGE_FRAME = "barge"

#: the per-tick vector fields of /control, in order, with their row width (None = N)
CONTROL_FIELDS: dict[str, int | None] = {
    "pose": 3,
    "pose_desired": 3,
    "velocity": 3,
    "wrench_command": 3,
    "wrench_allocated": 3,
    "thrust": None,
    "drag_estimate": 3,
}

LEVELS = {"DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}


class RecordingError(OSError, ValueError):
    """A recording cannot be written or read. Message is one line naming the path."""


# --------------------------------------------------------------------------- schemas

_TIME_SCHEMA = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}

#: Foxglove's JSON schema for foxglove.FrameTransform
FRAME_TRANSFORM_SCHEMA: dict[str, Any] = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "$comment": "Generated by https://github.com/foxglove/foxglove-sdk",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "Timestamp of transform"},
        "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
        "child_frame_id": {"type": "string", "description": "Name of the child frame"},
        "translation": {
            "title": "foxglove.Vector3",
            "description": "Translation component of the transform",
            "type": "object",
            "properties": {
                "x": {"type": "number", "description": "x coordinate length"},
                "y": {"type": "number", "description": "y coordinate length"},
                "z": {"type": "number", "description": "z coordinate length"},
            },
            "required": ["x", "y", "z"],
        },
        "rotation": {
            "title": "foxglove.Quaternion",
            "description": "Rotation component of the transform",
            "type": "object",
            "properties": {
                "x": {"type": "number", "description": "x value"},
                "y": {"type": "number", "description": "y value"},
                "z": {"type": "number", "description": "z value"},
                "w": {"type": "number", "description": "w value"},
            },
            "required": ["x", "y", "z", "w"],
        },
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}

#: Foxglove's JSON schema for foxglove.Log
LOG_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Log",
    "description": "A log message",
    "$comment": "Generated by https://github.com/foxglove/foxglove-sdk",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "Timestamp of log message"},
        "level": {
            "title": "foxglove.LogLevel",
            "description": "Log level",
            "oneOf": [
                {"title": "UNKNOWN", "const": 0, "description": "Unknown log level"},
                {"title": "DEBUG", "const": 1, "description": "Debug log level"},
                {"title": "INFO", "const": 2, "description": "Info log level"},
                {"title": "WARNING", "const": 3, "description": "Warning log level"},
                {"title": "ERROR", "const": 4, "description": "Error log level"},
                {"title": "FATAL", "const": 5, "description": "Fatal log level"},
            ],
        },
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}


def _vec(description: str, n: int | None = 3) -> dict[str, Any]:
    s: dict[str, Any] = {"type": "array", "items": {"type": "number"}, "description": description}
    if n is not None:
        s["minItems"] = s["maxItems"] = n
    return s


CONTROL_SCHEMA: dict[str, Any] = {
    "title": "tugswarm.Control",
    "description": "One control tick of the tug swarm (sim time); non-finite numbers are null",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "sim time [s]"},
        "pose": _vec("barge pose [x m, y m, psi rad] in world frame"),
        "pose_desired": _vec("desired pose [x m, y m, psi rad] in world frame"),
        "velocity": _vec("body-frame velocity [u m/s, v m/s, r rad/s]"),
        "wrench_command": _vec("commanded body wrench [Fx N, Fy N, Mz N m]"),
        "wrench_allocated": _vec("wrench produced by the allocated thrusts [Fx N, Fy N, Mz N m]"),
        "thrust": _vec("tug thrusts u_1..u_N [N]", None),
        "drag_estimate": _vec("drag coefficient estimate [Xu, Yv, Nr]"),
    },
    "required": ["t", "pose", "pose_desired", "velocity", "wrench_command",
                 "wrench_allocated", "thrust", "drag_estimate"],
    "additionalProperties": True,
}

_COLOR = {"title": "foxglove.Color", "type": "object",
          "properties": {k: {"type": "number", "minimum": 0, "maximum": 1} for k in ("r", "g", "b", "a")}}
_VEC3 = {"title": "foxglove.Vector3", "type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_POINT3 = {"title": "foxglove.Point3", "type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"title": "foxglove.Quaternion", "type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"title": "foxglove.Pose", "type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}

#: Foxglove's foxglove.SceneUpdate, restricted to the primitives written here (arrows, cubes, lines, texts)
SCENE_UPDATE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {"title": "foxglove.SceneEntityDeletion", "type": "object",
                                                   "properties": {"timestamp": _TIME_SCHEMA,
                                                                  "type": {"type": "integer"},
                                                                  "id": {"type": "string"}}}},
        "entities": {"type": "array", "items": {
            "title": "foxglove.SceneEntity", "type": "object",
            "properties": {
                "timestamp": _TIME_SCHEMA, "frame_id": {"type": "string"}, "id": {"type": "string"},
                "lifetime": {"title": "duration", "type": "object",
                             "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                "frame_locked": {"type": "boolean"},
                "metadata": {"type": "array", "items": {"type": "object", "properties": {
                    "key": {"type": "string"}, "value": {"type": "string"}}}},
                "arrows": {"type": "array", "items": {"title": "foxglove.ArrowPrimitive", "type": "object",
                                                       "properties": {"pose": _POSE, "shaft_length": {"type": "number"},
                                                                      "shaft_diameter": {"type": "number"},
                                                                      "head_length": {"type": "number"},
                                                                      "head_diameter": {"type": "number"},
                                                                      "color": _COLOR}}},
                "cubes": {"type": "array", "items": {"title": "foxglove.CubePrimitive", "type": "object",
                                                      "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR}}},
                "lines": {"type": "array", "items": {"title": "foxglove.LinePrimitive", "type": "object",
                                                      "properties": {"type": {"type": "integer"}, "pose": _POSE,
                                                                     "thickness": {"type": "number"},
                                                                     "scale_invisible": {"type": "boolean"},
                                                                     "points": {"type": "array", "items": _POINT3},
                                                                     "color": _COLOR,
                                                                     "colors": {"type": "array", "items": _COLOR},
                                                                     "indices": {"type": "array",
                                                                                 "items": {"type": "integer"}}}}},
                "texts": {"type": "array", "items": {"title": "foxglove.TextPrimitive", "type": "object",
                                                      "properties": {"pose": _POSE, "billboard": {"type": "boolean"},
                                                                     "font_size": {"type": "number"},
                                                                     "scale_invisible": {"type": "boolean"},
                                                                     "color": _COLOR, "text": {"type": "string"}}}},
                "spheres": {"type": "array"}, "cylinders": {"type": "array"}, "triangles": {"type": "array"},
                "models": {"type": "array"},
            }}},
    },
}


def scene_update(t: float, hull, tugs) -> dict:
    """A foxglove.SceneUpdate drawing the hull (a line loop) and each tug (an arrow ending at its contact,
    along its push) in the barge frame. `hull`: [[x, y], ...] body frame; `tugs`: dicts with x, y, alpha_deg,
    and optionally id, name, u_max (in the /control arrays' column order)."""
    ns = _ns(t)
    ts = {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
    ident = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
    pts = [[float(a) for a in p] for p in hull]
    size = max(max(abs(p[0]) for p in pts), max(abs(p[1]) for p in pts), 1e-3)
    length = 0.5 * size
    base = {"timestamp": ts, "frame_id": BARGE_FRAME, "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True,
            "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
            "triangles": [], "texts": [], "models": []}
    hull_e = base | {"id": "hull", "lines": [{
        "type": 1, "pose": ident, "thickness": 0.02 * size, "scale_invisible": False,
        "points": [{"x": p[0], "y": p[1], "z": 0.0} for p in pts],
        "color": {"r": 0.85, "g": 0.65, "b": 0.2, "a": 1.0}, "colors": [], "indices": []}]}
    arrows, texts = [], []
    for i, tg in enumerate(tugs):
        a = math.radians(float(tg["alpha_deg"]))
        x0, y0 = float(tg["x"]) - length * math.cos(a), float(tg["y"]) - length * math.sin(a)
        q = {"x": 0.0, "y": 0.0, "z": math.sin(a / 2), "w": math.cos(a / 2)}
        arrows.append({"pose": {"position": {"x": x0, "y": y0, "z": 0.0}, "orientation": q},
                       "shaft_length": 0.7 * length, "shaft_diameter": 0.08 * length,
                       "head_length": 0.3 * length, "head_diameter": 0.2 * length,
                       "color": {"r": 0.2, "g": 0.5, "b": 0.95, "a": 1.0}})
        texts.append({"pose": {"position": {"x": x0, "y": y0, "z": 0.1 * size}, "orientation": q},
                      "billboard": True, "font_size": 14.0, "scale_invisible": True,
                      "color": {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}, "text": tug_label(tg, i)})
    # The layout itself rides along as metadata, so a replay can redraw the tugs exactly; tug_ids says which
    # tug each per-tick column (/control thrust, available, link, ...) is.
    layout = [{k: tg[k] for k in ("id", "name", "x", "y", "alpha_deg", "u_max", "enabled") if k in tg}
              for tg in tugs]
    ids = [tg.get("id", i + 1) for i, tg in enumerate(tugs)]
    tugs_e = base | {"id": "tugs", "arrows": arrows, "texts": texts,
                     "metadata": [{"key": "layout", "value": json.dumps(layout)},
                                  {"key": "tug_ids", "value": json.dumps(ids)}]}
    return {"deletions": [], "entities": [hull_e, tugs_e]}


CONFIG_SCHEMA: dict[str, Any] = {
    "title": "tugswarm.Config",
    "description": "Run configuration: scenario, hull polygon, tug contacts, limits, gains",
    "type": "object",
    "additionalProperties": True,
}


# --------------------------------------------------------------------------- helpers

def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (Path, os.PathLike)):
        return os.fspath(obj)
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    raise NotImplementedError(f"cannot encode {type(obj).__name__} as JSON")


_encoder = msgspec.json.Encoder(enc_hook=_enc_hook)
_decode = msgspec.json.decode
_ndarray = np.ndarray


# --------------------------------------------------------------------------- messages
# The one definition of each topic's message, for the file (Recorder) and the live feed (console.foxglove_live).

#: JSON bytes of a message, as the recording writes them (msgspec; numpy arrays and scalars, paths, sets)
encode_json = _encoder.encode


def control_message(t, pose, pose_desired, velocity, wrench_command, wrench_allocated, thrust, drag_estimate,
                    extra: dict | None = None) -> dict:
    """/control (tugswarm.Control) for one tick: lists of floats, `extra` fields appended."""
    d = {
        "t": float(t),
        "pose": pose,
        "pose_desired": pose_desired,
        "velocity": velocity,
        "wrench_command": wrench_command,
        "wrench_allocated": wrench_allocated,
        "thrust": thrust,
        "drag_estimate": drag_estimate,
    }
    if extra:
        d.update(extra)
    return d


def tf_message(ns: int, pose) -> dict:
    """/tf (foxglove.FrameTransform) world -> barge at `ns` nanoseconds of sim time: yaw as a quaternion."""
    half = 0.5 * float(pose[2])
    return {
        "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": BARGE_FRAME,
        "translation": {"x": float(pose[0]), "y": float(pose[1]), "z": 0.0},
        "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
    }


def log_message(ns: int, message: str, kind: str, level: int) -> dict:
    """/events (foxglove.Log): `kind` goes to `name`."""
    return {
        "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
        "level": int(level),
        "message": str(message),
        "name": str(kind),
        "file": "",
        "line": 0,
    }


def _first(item):
    return item[0]


def _ns(t: float) -> int:
    return int(round(float(t) * 1e9))


def _deep_copy(v: Any) -> Any:
    """Detach a value from caller-owned mutable storage (cheap for the common cases)."""
    if type(v) is _ndarray:
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_deep_copy(x) for x in v]
    if isinstance(v, dict):
        return {k: _deep_copy(x) for k, x in v.items()}
    if isinstance(v, np.generic):
        return v.item()
    return v


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    if isinstance(e, OSError) and e.strerror:
        text = e.strerror
    return text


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

_CONTROL, _BLOCK, _EVENT, _SCENE = 0, 1, 2, 3


def scene_from_config(config: dict, t: float) -> dict | None:
    """The initial /scene from a /config that carries hull.polygon and tugs (points, alpha_deg, ids, names)."""
    try:
        hull = config["hull"]["polygon"]
        tg = config["tugs"]
        n = len(tg["points"])
        um = tg.get("u_max") or [None] * n
        ids, names = config_tug_ids(config) or (list(range(1, n + 1)), [f"tug-{i}" for i in range(1, n + 1)])
        tugs = [{"id": ids[i], "name": names[i], "x": p[0], "y": p[1], "alpha_deg": a, "u_max": u,
                 "enabled": True} for i, (p, a, u) in enumerate(zip(tg["points"], tg["alpha_deg"], um))]
        return scene_update(t, hull, tugs)
    except (KeyError, TypeError, IndexError, ValueError):
        return None


# --------------------------------------------------------------------------- tug identities
# Every tug has one id (1-based in a scenario's order for simulated tugs, the MAVLink system id for a live
# fleet's) and a name. A recording says which id each per-tick column is: /config `tugs.ids` / `tugs.names`
# for the starting layout, /scene `tug_ids` (and `layout`) from each layout change on. Recordings made before
# this (no `tugs.ids` in /config) named tugs by their 0-based layout index on /scene; `Recording.layouts()`
# reads those as id = index + 1 (what the same scenario or a fleet numbered 1..N gets now).

def tug_label(tg: dict, i: int = 0) -> str:
    """ "tug 2", or "tug 2 (bow)" when the name is not just tug-<id>."""
    tid = tg.get("id", i + 1)
    name = tg.get("name")
    return f"tug {tid}" if not name or name == f"tug-{tid}" else f"tug {tid} ({name})"


def config_tug_ids(config: dict) -> tuple[list[int], list[str]] | None:
    """(ids, names) of the starting layout from a /config, or None (a recording made before tug ids)."""
    tg = config.get("tugs") if isinstance(config, dict) else None
    if not isinstance(tg, dict) or not isinstance(tg.get("ids"), list):
        return None
    ids = [int(i) for i in tg["ids"]]
    names = tg.get("names") if isinstance(tg.get("names"), list) and len(tg["names"]) == len(ids) else None
    return ids, [str(x) for x in names] if names is not None else [f"tug-{i}" for i in ids]


def with_tug_ids(config: dict) -> dict:
    """`config` with `tugs.ids` and `tugs.names` (1..N, tug-<id>, in the layout's order) unless it has them."""
    tg = config.get("tugs")
    if not isinstance(tg, dict) or "ids" in tg or not isinstance(tg.get("points"), list):
        return config
    n = len(tg["points"])
    return config | {"tugs": tg | {"ids": list(range(1, n + 1)), "names": [f"tug-{i}" for i in range(1, n + 1)]}}

_live_recorders: "weakref.WeakSet[Recorder]" = weakref.WeakSet()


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
        try:
            self._file = open(self.path, "wb")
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
            sid = w.register_schema(SCENE_UPDATE_SCHEMA["title"], "jsonschema", _encoder.encode(SCENE_UPDATE_SCHEMA))
            self._ch_scene = w.register_channel(TOPIC_SCENE, "json", sid)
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
        if self._error is not None and not self._error_reported:
            self._error_reported = True
            raise self._error

    def __enter__(self) -> "Recorder":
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
                    elif kind == _SCENE:
                        ns = _ns(item[1])
                        w.add_message(self._ch_scene, ns, _encoder.encode(item[2]), ns, 0)
                        self._messages += 1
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
        except BaseException as e:  # noqa: BLE001 - kept and re-raised to the producer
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

class Recording:
    """A recording read back.  Use :meth:`Recording.open`.

    A finished file is read through its summary and indexes.  A truncated or
    unfinished file (no footer / broken summary) is scanned record by record up to
    the first incomplete record: ``damaged`` is True and the messages of all
    complete chunks are available.
    """

    def __init__(self, path: Path):
        self.path = path
        self.config: dict = {}
        self.damaged = False
        self.indexed = False
        self.message_count = 0
        self.start_s: float | None = None
        self.end_s: float | None = None
        #: topic -> {"message_encoding", "schema_name", "schema_encoding", "message_count"}
        self.topics: dict[str, dict[str, Any]] = {}
        self.library = ""
        self._cache: dict[str, list[tuple[int, bytes]]] | None = None

    @classmethod
    def open(cls, path: str | os.PathLike) -> "Recording":
        p = Path(os.fspath(path)).expanduser()
        rec = cls(p)
        try:
            size = p.stat().st_size
            with open(p, "rb") as f:
                head = f.read(8)
                tail = b""
                if size >= 16:
                    f.seek(-8, io.SEEK_END)
                    tail = f.read(8)
        except OSError as e:
            raise RecordingError(f"cannot read recording {p}: {_one_line(e)}") from None
        if head != MCAP_MAGIC:
            raise RecordingError(f"{p} is not an MCAP file")
        summary = None
        if tail == MCAP_MAGIC:
            try:
                with open(p, "rb") as f:
                    reader = make_reader(f)
                    rec.library = reader.get_header().library
                    summary = reader.get_summary()
                    if summary is not None and summary.chunk_indexes:
                        rec._load_summary(summary)
                        cfg = next(iter(rec._raw(TOPIC_CONFIG, None, None, reader)), None)
                        rec._set_config(cfg)
                        rec.indexed = True
                        return rec
            except Exception:
                rec.damaged = True
        rec._scan()
        return rec

    # ---------------------------------------------------------------- loading

    def _load_summary(self, summary) -> None:
        stats = summary.statistics
        counts = dict(stats.channel_message_counts) if stats is not None else {}
        for cid, ch in summary.channels.items():
            sch = summary.schemas.get(ch.schema_id)
            self.topics[ch.topic] = {
                "message_encoding": ch.message_encoding,
                "schema_name": sch.name if sch is not None else "",
                "schema_encoding": sch.encoding if sch is not None else "",
                "message_count": int(counts.get(cid, 0)),
            }
        if stats is not None:
            self.message_count = int(stats.message_count)
            if stats.message_count:
                self.start_s = stats.message_start_time / 1e9
                self.end_s = stats.message_end_time / 1e9
        else:
            self.message_count = sum(t["message_count"] for t in self.topics.values())
            idx = summary.chunk_indexes
            self.start_s = min(c.message_start_time for c in idx) / 1e9
            self.end_s = max(c.message_end_time for c in idx) / 1e9

    def _set_config(self, raw: tuple[int, bytes] | None) -> None:
        if raw is None:
            self.config = {}
            return
        try:
            cfg = _decode(raw[1])
        except msgspec.DecodeError:
            cfg = {}
        self.config = cfg if isinstance(cfg, dict) else {"value": cfg}

    def _scan(self) -> None:
        """Sequential read of everything up to the first broken record."""
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        cache: dict[str, list[tuple[int, bytes]]] = {}
        finished = False
        try:
            with open(self.path, "rb") as f:
                for record in StreamReader(f).records:
                    if isinstance(record, Message):
                        ch = channels.get(record.channel_id)
                        if ch is None:
                            continue
                        cache[ch.topic].append((record.log_time, record.data))
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                        cache.setdefault(record.topic, [])
                        sch = schemas.get(record.schema_id)
                        self.topics[record.topic] = {
                            "message_encoding": record.message_encoding,
                            "schema_name": sch.name if sch is not None else "",
                            "schema_encoding": sch.encoding if sch is not None else "",
                            "message_count": 0,
                        }
                    elif isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Footer):
                        finished = True
                    elif isinstance(record, Header):
                        self.library = record.library
        except Exception:  # truncated / unfinished file: keep what was complete
            finished = False
        if not finished:
            self.damaged = True
        for topic, msgs in cache.items():
            msgs.sort(key=_first)  # stable: file order among equal times
            self.topics[topic]["message_count"] = len(msgs)
        self._cache = cache
        times = [m[0] for msgs in cache.values() if msgs for m in (msgs[0], msgs[-1])]
        self.message_count = sum(len(m) for m in cache.values())
        if times:
            self.start_s = min(times) / 1e9
            self.end_s = max(times) / 1e9
        cfg = cache.get(TOPIC_CONFIG)
        self._set_config(cfg[0] if cfg else None)

    # ---------------------------------------------------------------- queries

    def _raw(self, topic: str, start_s, end_s, reader=None) -> Iterator[tuple[int, bytes]]:
        """(log_time ns, data) of ``topic`` with ``start_s <= t < end_s``, in time order."""
        lo = None if start_s is None else _ns(start_s)
        hi = None if end_s is None else _ns(end_s)
        if self._cache is not None:
            for lt, data in self._cache.get(topic, ()):
                if (lo is None or lt >= lo) and (hi is None or lt < hi):
                    yield lt, data
            return
        if topic not in self.topics:
            return
        # file order, then a stable sort: faster than mcap's log-time-ordered merge
        if reader is not None:
            found = [(m.log_time, m.data) for _, _, m in reader.iter_messages(
                topics=[topic], starting_at=lo, ending_before=hi, log_time_order=False)]
        else:
            with open(self.path, "rb") as f:
                found = [(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages(
                    topics=[topic], starting_at=lo, ending_before=hi, log_time_order=False)]
        found.sort(key=_first)
        yield from found

    def messages(self, topic: str, start_s: float | None = None,
                 end_s: float | None = None) -> Iterator[tuple[float, dict]]:
        """``(t, decoded message)`` of ``topic`` with ``start_s <= t < end_s`` (sim
        seconds, from log_time), in time order; uses the chunk index when available."""
        for lt, data in self._raw(topic, start_s, end_s):
            yield lt / 1e9, _decode(data)

    def control_arrays(self, start_s: float | None = None, end_s: float | None = None) -> dict[str, np.ndarray]:
        """/control stacked: ``t`` (K,), ``pose`` (K, 3), ..., ``thrust`` (K, N).
        Extra fields present in every tick and stackable are included too."""
        datas = [d for _, d in self._raw(TOPIC_CONTROL, start_s, end_s)]
        msgs = _decode(b"[" + b",".join(datas) + b"]") if datas else []
        out: dict[str, np.ndarray] = {"t": np.array([m["t"] for m in msgs], dtype=float)}
        for name, width in CONTROL_FIELDS.items():
            if msgs and width is None:
                # The tug count can change during a live run: pad shorter rows with NaN.
                n = max(len(m[name]) for m in msgs)
                a = np.full((len(msgs), n), np.nan)
                for i, m in enumerate(msgs):
                    row = m[name]
                    a[i, :len(row)] = row
                out[name] = a
            elif msgs:
                out[name] = np.array([m[name] for m in msgs], dtype=float)
            else:
                out[name] = np.zeros((0, width if width is not None else 0))
        if msgs:
            extra_keys = set(msgs[0]).difference(out)
            for m in msgs[1:]:
                extra_keys.intersection_update(m)
                if not extra_keys:
                    break
            for key in sorted(extra_keys):
                try:
                    arr = np.array([m[key] for m in msgs])
                except (ValueError, TypeError):
                    continue
                if arr.dtype != object:
                    out[key] = arr
        return out

    def layouts(self) -> list[tuple[float, list[dict]]]:
        """The tug layouts over time: ``(t, [{id, name, x, y, alpha_deg, u_max, enabled}, ...])`` from /scene (in
        the per-tick arrays' column order), else the /config's starting layout. Ids are the tugs' ids (see "tug
        identities" above); a recording made before them (0-based layout indices on /scene) reads as index + 1."""
        legacy = config_tug_ids(self.config) is None
        out = []
        for t, m in self.messages(TOPIC_SCENE):
            for e in m.get("entities", []) or []:
                for kv in e.get("metadata", []) or []:
                    if kv.get("key") != "layout":
                        continue
                    try:
                        tugs = [dict(x) for x in json.loads(kv["value"])]
                    except (ValueError, TypeError, KeyError):
                        continue
                    for i, tg in enumerate(tugs):
                        tid = int(tg["id"]) + 1 if legacy and "id" in tg else int(tg.get("id", i + 1))
                        tg["id"] = tid
                        tg.setdefault("name", f"tug-{tid}")
                    out.append((t, tugs))
        if not out:
            tg = self.config.get("tugs") or {}
            pts = tg.get("points") or []
            um = tg.get("u_max") or [1.0] * len(pts)
            ids, names = config_tug_ids(self.config) or (list(range(1, len(pts) + 1)),
                                                         [f"tug-{i}" for i in range(1, len(pts) + 1)])
            out.append((0.0, [{"id": ids[i], "name": names[i], "x": p[0], "y": p[1], "alpha_deg": a, "u_max": u,
                               "enabled": True}
                              for i, (p, a, u) in enumerate(zip(pts, tg.get("alpha_deg") or [], um))]))
        out.sort(key=lambda x: x[0])
        return out

    def tug_ids(self, t: float | None = None) -> list[int]:
        """The tug id of each per-tick column (/control thrust, available, ...) at sim time t (default: the
        start)."""
        lay = self.layouts()
        if t is None:
            return [tg["id"] for tg in lay[0][1]]
        cur = lay[0][1]
        for ta, tugs in lay:
            if ta <= t + 1e-9:
                cur = tugs
        return [tg["id"] for tg in cur]

    def events(self) -> list[dict]:
        """/events as dicts ``{t, level, kind, message}`` in time order."""
        out = []
        for t, m in self.messages(TOPIC_EVENTS):
            out.append({"t": t, "level": m.get("level", 0), "kind": m.get("name", ""),
                        "message": m.get("message", "")})
        return out

    def __repr__(self) -> str:
        flag = " damaged" if self.damaged else ""
        return f"<Recording {self.path}{flag} {self.message_count} messages {self.start_s}..{self.end_s} s>"


# --------------------------------------------------------------------------- recovery

def recover(src: str | os.PathLike, dst: str | os.PathLike) -> dict:
    """Copy every readable message of a truncated or unfinished MCAP file into a valid, indexed one.

    Reads record by record up to the first incomplete record (the messages of every complete chunk) and writes
    them, with their schemas and channels, to `dst`. Returns {"kept": messages, "topics": {topic: count},
    "damaged": whether `src` was damaged, "end_s": last message time}.
    """
    src_p = Path(os.fspath(src)).expanduser()
    dst_p = open_output(Path(os.fspath(dst)).expanduser())
    if src_p.resolve() == dst_p.resolve():
        raise RecordingError(f"recover: the output {dst_p} must differ from the input")
    try:
        with open(src_p, "rb") as f:
            if f.read(8) != MCAP_MAGIC:
                raise RecordingError(f"{src_p} is not an MCAP file")
    except OSError as e:
        raise RecordingError(f"cannot read recording {src_p}: {_one_line(e)}") from None
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    msgs: list[Message] = []
    finished = False
    library = ""
    try:
        with open(src_p, "rb") as f:
            for record in StreamReader(f).records:
                if isinstance(record, Message):
                    if record.channel_id in channels:
                        msgs.append(record)
                elif isinstance(record, Channel):
                    channels.setdefault(record.id, record)
                elif isinstance(record, Schema):
                    schemas.setdefault(record.id, record)
                elif isinstance(record, Header):
                    library = record.library
                elif isinstance(record, Footer):
                    finished = True
    except Exception:
        finished = False
    msgs.sort(key=lambda m: m.log_time)
    counts: dict[str, int] = {}
    try:
        with open(dst_p, "wb") as out:
            w = Writer(out, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
            w.start(profile="", library=library or f"{FORMAT_ID}; {LIBRARY_IDENTIFIER}")
            sid_map = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in schemas.items()}
            cid_map = {cid: w.register_channel(c.topic, c.message_encoding, sid_map.get(c.schema_id, 0),
                                               dict(c.metadata)) for cid, c in channels.items()}
            for m in msgs:
                w.add_message(cid_map[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
                topic = channels[m.channel_id].topic
                counts[topic] = counts.get(topic, 0) + 1
            w.finish()
    except OSError as e:
        raise RecordingError(f"cannot write recording to {dst_p}: {_one_line(e)}") from None
    return {"kept": len(msgs), "topics": counts, "damaged": not finished,
            "end_s": msgs[-1].log_time / 1e9 if msgs else None}
