"""Reading a recording back, also an unfinished one (the contract: console.recording.schema)."""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from mcap.reader import make_reader
from mcap.records import Channel, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader

from .schema import (
    CONTROL_FIELDS,
    MCAP_MAGIC,
    TOPIC_CONFIG,
    TOPIC_CONTROL,
    TOPIC_ENVIRONMENT,
    TOPIC_EVENTS,
    TOPIC_SCENE,
    RecordingError,
    _decode,
    _first,
    _ns,
    _one_line,
    config_tug_ids,
)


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
    def open(cls, path: str | os.PathLike) -> Recording:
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
                    arr = None
                if arr is None or arr.dtype == object:
                    arr = _rows_or_nan([m[key] for m in msgs])   # e.g. `goal`: a row, or null while none
                if arr is not None:
                    out[key] = arr
        return out

    def environment_arrays(self) -> dict[str, np.ndarray]:
        """/environment stacked: ``t`` (K,), ``force_n`` (K, 2), ``moment_nm`` (K,), ``body`` (K, 3),
        ``current_mps`` and ``current_dir_deg`` (K,; NaN where null), and ``true_force_n`` (K, 2),
        ``true_moment_nm`` (K,) when every message has them (a simulated run). Empty arrays when the recording
        has none (recordings made before the channel existed)."""
        msgs = [m for _, m in self.messages(TOPIC_ENVIRONMENT)]
        nan = float("nan")
        out = {"t": np.array([m["t"] for m in msgs], dtype=float),
               "force_n": np.array([m["force_n"] for m in msgs], dtype=float).reshape(-1, 2),
               "moment_nm": np.array([m["moment_nm"] for m in msgs], dtype=float),
               "body": np.array([m["body"] for m in msgs], dtype=float).reshape(-1, 3),
               "current_mps": np.array([nan if m["current_mps"] is None else m["current_mps"] for m in msgs]),
               "current_dir_deg": np.array([nan if m["current_dir_deg"] is None else m["current_dir_deg"]
                                            for m in msgs])}
        if msgs and all("true_force_n" in m for m in msgs):
            out["true_force_n"] = np.array([m["true_force_n"] for m in msgs], dtype=float).reshape(-1, 2)
            out["true_moment_nm"] = np.array([m.get("true_moment_nm", 0.0) for m in msgs], dtype=float)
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


def _rows_or_nan(values: list) -> np.ndarray | None:
    """Per-tick values that are number rows of one length or null: a float (K, L) array, NaN rows for null
    (None when they are anything else)."""
    width = None
    for v in values:
        if v is None:
            continue
        if not isinstance(v, list) or (width is not None and len(v) != width):
            return None
        width = len(v)
    if width is None:
        return None
    out = np.full((len(values), width), np.nan)
    for i, v in enumerate(values):
        if v is not None:
            try:
                out[i] = [np.nan if x is None else float(x) for x in v]
            except (TypeError, ValueError):
                return None
    return out
