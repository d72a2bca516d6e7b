"""Reading validated TOML tables: every error names the file and the field, unknown keys are refused.

One reader serves every data file of the project (scenarios, campaigns, fleets); each passes its own error
class so callers can tell a bad scenario from a bad fleet.
"""

from __future__ import annotations

import builtins
import math
import tomllib
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import Any

__all__ = ["FieldReader", "parse_toml", "read_toml_file"]


def read_toml_file(path: str | PathLike[str], error: type[Exception], label: str) -> tuple[dict, str]:
    """(parsed data, text) of a TOML file; `error` names `label` when it cannot be read, the path when it
    is not TOML."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{label}: cannot read it ({e})") from None
    return parse_toml(text, str(p), error), text


def parse_toml(text: str, where: str, error: type[Exception]) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{where}: not valid TOML: {e}") from None


class FieldReader:
    """A TOML table being read. `path` is its dotted name in the file, `where` the file (for messages)."""

    def __init__(self, data: object, path: str, where: str, error: type[Exception] = ValueError) -> None:
        if not isinstance(data, dict):
            raise error(f"{where}: {path or 'file'}: expected a table")
        self.data, self.path, self.where, self.error = data, path, where, error
        self.used: set = set()

    def name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else str(key)

    def err(self, key: str, msg: str) -> Exception:
        return self.error(f"{self.where}: {self.name(key)}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, default: object = ...) -> Any:  # a TOML value, of any type (callers check it)
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self.err(key, "missing")
            return default
        return self.data[key]

    def num(self, key: str, default: object = ..., *, positive: bool = False, nonneg: bool = False,
            lo: float | None = None, hi: float | None = None) -> float:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.err(key, f"must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.err(key, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            raise self.err(key, f"must be >= 0, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.err(key, f"must be between {lo:g} and {hi:g}, got {v!r}" if lo is not None and hi is not None
                           else f"must be {f'>= {lo:g}' if lo is not None else f'<= {hi:g}'}, got {v!r}")
        return float(v)

    def int(self, key: str, default: object = ..., *, lo: int | None = None, hi: int | None = None) -> int:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or (lo is not None and v < lo) or (hi is not None and v > hi):
            rng = (f" {lo}-{hi}" if lo is not None and hi is not None else
                   f" >= {lo}" if lo is not None else f" <= {hi}" if hi is not None else "")
            raise self.err(key, f"must be an integer{rng}, got {v!r}")
        return v

    def vec(self, key: str, n: builtins.int, default: object = ..., *, positive: bool = False,
            nonneg: bool = False) -> tuple[float, ...]:
        v = self.get(key, default)
        if not isinstance(v, (list, tuple)) or len(v) != n:
            raise self.err(key, f"expected a list of {n} numbers, got {v!r}")
        out = []
        for i, a in enumerate(v):
            if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a):
                raise self.err(f"{key}[{i}]", f"must be a finite number, got {a!r}")
            if positive and a <= 0:
                raise self.err(f"{key}[{i}]", f"must be > 0, got {a!r}")
            if nonneg and a < 0:
                raise self.err(f"{key}[{i}]", f"must be >= 0, got {a!r}")
            out.append(float(a))
        return tuple(out)

    def text(self, key: str, default: object = ..., choices: Sequence[str] | None = None) -> str:
        v = self.get(key, default)
        if not isinstance(v, str):
            raise self.err(key, f"must be a string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.err(key, f"must be one of {', '.join(choices)}; got {v!r}")
        return v

    # Self, or None when optional and absent: Any, as subclasses (console's campaign and fleet readers) make
    # sub-tables optional by default, and a required table is used without a None check.
    def table(self, key: str, *, optional: bool = False) -> Any:
        """A sub-table (None if optional and absent), read with the same error class."""
        if optional and key not in self.data:
            self.used.add(key)
            return None
        return type(self)(self.get(key), self.name(key), self.where, self.error)

    def done(self, hint: str = "") -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise self.err(extra[0], "unknown field" + (f" ({hint})" if hint else ""))
