"""The recordings folder: listing, safe name resolution, deletion.

Nothing outside the folder is ever read or deleted: a name is a plain file name (letters, digits, `.`, `_`, `-`,
ending in `.mcap`), never a path; `..`, separators (also percent-encoded ones, which arrive decoded), absolute
paths, hidden files and symbolic links are refused, and the resolved path must still lie inside the folder.
"""

from __future__ import annotations

import os
import re
import stat as _st
import threading
from dataclasses import dataclass
from pathlib import Path

from .reader import Recording
from .schema import RecordingError

__all__ = ["BadName", "NotFound", "RecordingInfo", "RecordingStore"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,200}\.mcap$")


class BadName(ValueError):
    """A name that is not a plain recording file name (HTTP 400)."""


class NotFound(LookupError):
    """No such recording (HTTP 404)."""


@dataclass(frozen=True)
class RecordingInfo:
    name: str
    size_bytes: int
    start_s: float | None
    end_s: float | None
    duration_s: float | None
    scenario: str | None
    message_count: int
    damaged: bool
    modified: float  # POSIX time of the last write

    def as_dict(self) -> dict:
        return self.__dict__.copy()


class RecordingStore:
    def __init__(self, directory: str | os.PathLike) -> None:
        self.dir = Path(directory)
        self._cache: dict[str, tuple[tuple[int, int], RecordingInfo]] = {}
        self._lock = threading.Lock()

    def resolve(self, name: str) -> Path:
        """The path of recording `name`, or BadName / NotFound. Never leaves the folder."""
        if not isinstance(name, str) or not _NAME.match(name) or ".." in name:
            raise BadName(f"invalid recording name {name!r}: use a plain file name ending in .mcap")
        root = self.dir.resolve()
        p = root / name
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            raise NotFound(f"no recording named {name}") from None
        if _st.S_ISLNK(st.st_mode) or not _st.S_ISREG(st.st_mode):
            raise BadName(f"{name} is not a regular file in the recordings folder")
        if p.resolve().parent != root:
            raise BadName(f"{name} resolves outside the recordings folder")
        return p

    def info(self, name: str) -> RecordingInfo:
        p = self.resolve(name)
        st = p.stat()
        key = (st.st_size, st.st_mtime_ns)
        with self._lock:
            hit = self._cache.get(name)
            if hit is not None and hit[0] == key:
                return hit[1]
        try:
            rec = Recording.open(p)
            cfg = rec.config
            scen = cfg.get("name") if isinstance(cfg, dict) else None
            info = RecordingInfo(name, st.st_size, rec.start_s, rec.end_s,
                                 None if rec.start_s is None or rec.end_s is None else rec.end_s - rec.start_s,
                                 scen, rec.message_count, rec.damaged, st.st_mtime)
        except RecordingError:
            info = RecordingInfo(name, st.st_size, None, None, None, None, 0, True, st.st_mtime)
        with self._lock:
            self._cache[name] = (key, info)
        return info

    def list(self) -> list[RecordingInfo]:
        if not self.dir.is_dir():
            return []
        out = []
        for entry in sorted(os.scandir(self.dir), key=lambda e: e.name):
            if entry.name.endswith(".mcap") and _NAME.match(entry.name) and entry.is_file(follow_symlinks=False):
                try:
                    out.append(self.info(entry.name))
                except (BadName, NotFound, OSError):
                    continue
        return out

    def delete(self, name: str, *, protect: set[str] | None = None) -> None:
        p = self.resolve(name)
        if protect and name in protect:
            raise PermissionError(f"{name} is being recorded now")
        p.unlink()
        with self._lock:
            self._cache.pop(name, None)
