"""Recordings: every run to MCAP, read back, kept in a folder, turned into reports.

    schema.py         the recording contract: topics, JSON schemas, message builders (shared by writer, reader
                      and the live Foxglove server)
    writer.py         Recorder: one writer thread owns the mcap Writer; flushes at least every second
    reader.py         Recording: reads a whole or an unfinished (killed) file
    recover.py        rewrites an unfinished file into a whole one
    store.py          the recordings folder: names checked, nothing outside it ever served
    report.py         `tugswarm report`: figures and metrics of a recording
    reallocate.py     re-run a recording's demands through another allocator
    foxglove_live.py  `serve --foxglove`: the recording's topics live over the Foxglove WebSocket protocol
"""

from .reader import Recording
from .recover import recover
from .schema import (
                     CHUNK_SIZE,
                     CONFIG_SCHEMA,
                     CONTROL_FIELDS,
                     CONTROL_SCHEMA,
                     FRAME_TRANSFORM_SCHEMA,
                     LOG_SCHEMA,
                     SCENE_UPDATE_SCHEMA,
                     TOPIC_CONFIG,
                     TOPIC_CONTROL,
                     TOPIC_EVENTS,
                     TOPIC_ROUTE,
                     TOPIC_ROUTE_LINES,
                     TOPIC_SCENE,
                     TOPIC_TF,
                     RecordingError,
                     control_message,
                     encode_json,
                     log_message,
                     scene_from_config,
                     scene_update,
                     tf_message,
)
from .writer import Recorder, default_recording_path, open_output

__all__ = [
                     "CHUNK_SIZE",
                     "CONFIG_SCHEMA",
                     "CONTROL_FIELDS",
                     "CONTROL_SCHEMA",
                     "FRAME_TRANSFORM_SCHEMA",
                     "LOG_SCHEMA",
                     "SCENE_UPDATE_SCHEMA",
                     "TOPIC_CONFIG",
                     "TOPIC_CONTROL",
                     "TOPIC_EVENTS",
                     "TOPIC_ROUTE",
                     "TOPIC_ROUTE_LINES",
                     "TOPIC_SCENE",
                     "TOPIC_TF",
                     "Recorder",
                     "Recording",
                     "RecordingError",
                     "control_message",
                     "default_recording_path",
                     "encode_json",
                     "log_message",
                     "open_output",
                     "recover",
                     "scene_from_config",
                     "scene_update",
                     "tf_message",
]
