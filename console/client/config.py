"""What a client of the console needs before it talks to one: the console's URL, the bearer token, the station
header and `ConsoleError`. Kept apart from the client (console/client/client.py and the API's models) so
`tugswarm ctl` parses its arguments, and `--help` answers, without loading either."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_URL",
    "STATION_HEADER",
    "ConsoleError",
    "check_station",
    "default_url",
    "kept_token_path",
    "resolve_client_token",
]

DEFAULT_URL = "http://127.0.0.1:8000"
STATION_HEADER = "X-Tugswarm-Station"
_STATION = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


class ConsoleError(Exception):
    """One failure of a console call. `status`: HTTP status (None: not an HTTP answer); `error`: the API's reason;
    `kind`: "http", "unreachable", "estop", "superseded", "safe", "timeout"; `body`: the parsed error body."""

    def __init__(self, status: int | None, error: str, *, kind: str = "http", body: Any = None) -> None:
        super().__init__(f"{status}: {error}" if status is not None else error)
        self.status = status
        self.error = error
        self.kind = kind
        self.body = body


def resolve_client_token(token: str | None = None, token_file: str | os.PathLike | None = None, *,
                         kept: bool = True) -> str | None:
    """The bearer token: `token`, else $TUGSWARM_TOKEN, else the first line of `token_file` (serve's
    `--token-file`), else (`kept`) the token `serve` keeps ($XDG_CONFIG_HOME/tugswarm/token) if there is one,
    else None (reads only, from loopback)."""
    if token:
        return token
    env = os.environ.get("TUGSWARM_TOKEN")
    if env:
        return env
    if token_file:
        try:
            tok = Path(token_file).expanduser().read_text().strip()
        except OSError as e:
            raise ConsoleError(None, f"token file {token_file}: {e.strerror or e}", kind="token") from None
        if len(tok) < 8:
            raise ConsoleError(None, f"token file {token_file}: the token must be at least 8 characters", kind="token")
        return tok
    if kept:
        try:
            tok = kept_token_path().read_text().strip()
        except OSError:
            return None
        return tok if len(tok) >= 8 else None
    return None


def kept_token_path() -> Path:
    """Where `serve` keeps its generated token: $XDG_CONFIG_HOME/tugswarm/token, else ~/.config/tugswarm/token
    (console.door.tokenstore.token_path, which the client may not import: tests check the two agree)."""
    base = os.environ.get("XDG_CONFIG_HOME") or ""
    root = Path(base) if base and os.path.isabs(base) else Path(os.environ.get("HOME") or Path.home()) / ".config"
    return root / "tugswarm" / "token"


def default_url() -> str:
    """$TUGSWARM_URL, else DEFAULT_URL."""
    return os.environ.get("TUGSWARM_URL") or DEFAULT_URL


def check_station(station: str | None) -> None:
    if station is not None and not _STATION.match(station):
        raise ValueError(f"station name {station!r}: 1 to 32 letters, digits, '-' or '_'")
