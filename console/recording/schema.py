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
  ``/environment`` schema ``tugswarm.Environment``: the controller's estimate of the environmental load
                (engine.controller's b_hat) at 10 Hz: ``t`` [s], ``force_n`` [Fx, Fy] and ``moment_nm`` (world
                frame), ``body`` [Fx, Fy, Mz] (body frame), the equivalent current ``current_mps`` and
                ``current_dir_deg`` (compass, the direction it sets toward; null if undetermined), and in a
                simulated run the true load ``true_force_n`` [Fx, Fy], ``true_moment_nm``.
  ``/events``   schema ``foxglove.Log``: timestamp, level (1 DEBUG, 2 INFO,
                3 WARNING, 4 ERROR, 5 FATAL), message, ``name`` = machine-readable
                kind ("goal", "refusal", "saturation", "closure", "info", ...),
                file "", line 0.
  ``/route``    schema ``tugswarm.Route``: the route's state on every change (loaded, leg started,
                holding, paused, resumed, skipped, done, aborted): ``timestamp``, ``change``, and
                GET /api/route's fields (``name``, ``state``, ``leg``, ``legs``, ``distance_to_go_m``, ``eta_s``).
  ``/route_lines`` schema ``foxglove.SceneUpdate``: the same changes drawn, for Foxglove's 3D panel: entity
                ``route`` in the world frame, a line strip through the legs' ends and a numbered text per
                waypoint while the route is under way; deleted once it is done or aborted.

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

import json
import math
import os
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

__all__ = [
    "CHUNK_SIZE",
    "CONFIG_SCHEMA",
    "CONTROL_FIELDS",
    "CONTROL_SCHEMA",
    "ENVIRONMENT_SCHEMA",
    "FRAME_TRANSFORM_SCHEMA",
    "LOG_SCHEMA",
    "ROUTE_SCHEMA",
    "SCENE_UPDATE_SCHEMA",
    "TOPIC_CONFIG",
    "TOPIC_CONTROL",
    "TOPIC_ENVIRONMENT",
    "TOPIC_EVENTS",
    "TOPIC_ROUTE",
    "TOPIC_ROUTE_LINES",
    "TOPIC_SCENE",
    "TOPIC_TF",
    "RecordingError",
    "control_message",
    "encode_json",
    "environment_message",
    "log_message",
    "route_lines",
    "route_message",
    "route_points",
    "scene_from_config",
    "scene_update",
    "tf_message",
]

FORMAT_ID = "tugswarm-recording/1"
CHUNK_SIZE = 64 * 1024
MCAP_MAGIC = b"\x89MCAP0\r\n"

TOPIC_CONFIG = "/config"
TOPIC_TF = "/tf"
TOPIC_CONTROL = "/control"
TOPIC_EVENTS = "/events"
TOPIC_SCENE = "/scene"
TOPIC_ENVIRONMENT = "/environment"
TOPIC_ROUTE = "/route"
TOPIC_ROUTE_LINES = "/route_lines"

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

_NUM_OR_NULL = {"type": ["number", "null"]}

ENVIRONMENT_SCHEMA: dict[str, Any] = {
    "title": "tugswarm.Environment",
    "description": "The estimated environmental load on the barge (current, wind) and its equivalent current",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "sim time [s]"},
        "force_n": _vec("estimated load force [Fx N, Fy N], world frame", 2),
        "moment_nm": {"type": "number", "description": "estimated load moment [N m]"},
        "body": _vec("estimated load [Fx N, Fy N, Mz N m], body frame"),
        "current_mps": {**_NUM_OR_NULL, "description": "equivalent current speed [m/s] (drag estimate)"},
        "current_dir_deg": {**_NUM_OR_NULL, "description": "its direction, compass deg, setting toward"},
        "true_force_n": _vec("the simulated plant's true load [Fx N, Fy N], world frame", 2),
        "true_moment_nm": {"type": "number", "description": "the true load moment [N m]"},
    },
    "required": ["t", "force_n", "moment_nm", "body", "current_mps", "current_dir_deg"],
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
    ts = _stamp(_ns(t))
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


def route_points(state: dict | None) -> list[tuple[float, float]]:
    """A route's state (GET /api/route, a /route record) as the points to draw: leg 1's start, then every
    waypoint (x, y); [] when there is none under way (no legs, done or aborted)."""
    legs = (state or {}).get("legs") or []
    if not legs or (state or {}).get("state") in ("done", "aborted", None):
        return []
    return [(float(legs[0]["from"]["x"]), float(legs[0]["from"]["y"]))] + \
        [(float(g["to"]["x"]), float(g["to"]["y"])) for g in legs]


def route_message(t: float, state: dict) -> dict:
    """/route (tugswarm.Route): a route's state (GET /api/route's fields and `change`) at sim time t."""
    return {"timestamp": _stamp(_ns(t)), **state}


def route_lines(t: float, state: dict) -> dict:
    """A foxglove.SceneUpdate of a route's state (a /route record): entity "route" in the world frame, a cyan line
    strip from leg 1's start through every waypoint and each waypoint's number, while under way; a deletion of
    that entity once it is done or aborted (or has no legs)."""
    ts = _stamp(_ns(t))
    pts = route_points(state)
    if not pts:
        return {"deletions": [{"timestamp": ts, "type": 0, "id": "route"}], "entities": []}
    ident = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
    cyan = {"r": 0.0, "g": 0.9, "b": 1.0, "a": 1.0}
    texts = [{"pose": {"position": {"x": x, "y": y, "z": 0.05}, "orientation": ident["orientation"]},
              "billboard": True, "font_size": 14.0, "scale_invisible": True, "color": cyan, "text": str(i)}
             for i, (x, y) in enumerate(pts) if i]
    entity = {"timestamp": ts, "frame_id": WORLD_FRAME, "id": "route", "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": False, "metadata": [{"key": "name", "value": str(state.get("name", ""))}],
              "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "triangles": [], "models": [],
              "lines": [{"type": 0, "pose": ident, "thickness": 3.0, "scale_invisible": True,
                         "points": [{"x": x, "y": y, "z": 0.01} for x, y in pts], "color": cyan, "colors": [],
                         "indices": []}], "texts": texts}
    return {"deletions": [], "entities": [entity]}


ROUTE_SCHEMA: dict[str, Any] = {
    "title": "tugswarm.Route",
    "description": "A route's state on every change: GET /api/route's fields plus timestamp and change",
    "type": "object",
    "additionalProperties": True,
}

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


def environment_message(t, env: dict, true_load=None) -> dict:
    """/environment (tugswarm.Environment) from an engine.capability.environment_report dict; `true_load`
    (Fx, Fy, Mz world, the simulated plant's) adds the true_* fields."""
    d = {"t": float(t), "force_n": [float(a) for a in env["force_n"]], "moment_nm": float(env["moment_nm"]),
         "body": [float(a) for a in env["body"]], "current_mps": env["current_mps"],
         "current_dir_deg": env["current_dir_deg"]}
    if true_load is not None:
        d["true_force_n"] = [float(true_load[0]), float(true_load[1])]
        d["true_moment_nm"] = float(true_load[2])
    return d


def tf_message(ns: int, pose) -> dict:
    """/tf (foxglove.FrameTransform) world -> barge at `ns` nanoseconds of sim time: yaw as a quaternion."""
    half = 0.5 * float(pose[2])
    return {
        "timestamp": _stamp(ns),
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": BARGE_FRAME,
        "translation": {"x": float(pose[0]), "y": float(pose[1]), "z": 0.0},
        "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
    }


def log_message(ns: int, message: str, kind: str, level: int) -> dict:
    """/events (foxglove.Log): `kind` goes to `name`."""
    return {
        "timestamp": _stamp(ns),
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


def _stamp(ns: int) -> dict:
    """A foxglove Time of `ns` nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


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


