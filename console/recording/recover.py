"""Rewriting an unfinished (killed) recording into a whole one."""

from __future__ import annotations

import os
from pathlib import Path

from mcap.records import Channel, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from .schema import (
    CHUNK_SIZE,
    FORMAT_ID,
    MCAP_MAGIC,
    RecordingError,
    _one_line,
)
from .writer import open_output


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
