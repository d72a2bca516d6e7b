"""The API token `serve` generates, kept across restarts in the user's config dir (a browser's session survives
a restart of the console only if the token does).

The file is $XDG_CONFIG_HOME/tugswarm/token (default ~/.config/tugswarm/token), mode 0600 in a 0700 folder,
one line. `serve --new-token` writes a fresh one. $TUGSWARM_TOKEN and --token-file take precedence and never
touch the file. Beside it, `sessions.json` (0600 too) keeps the signed-in stations across a restart (restored only
beside the same token: console.door.auth.Auth.export / restore).
"""

from __future__ import annotations

import os
import secrets
import stat
from collections.abc import Mapping
from pathlib import Path

__all__ = [
    "MIN_LEN",
    "TokenFileError",
    "load_or_create",
    "read_secret",
    "sessions_path",
    "token_path",
    "write_secret",
]

MIN_LEN = 8


class TokenFileError(Exception):
    """The kept token cannot be read or written (the message names the file and why)."""


def token_path(env: Mapping[str, str] | None = None) -> Path:
    """Where the kept token lives: $XDG_CONFIG_HOME/tugswarm/token, else ~/.config/tugswarm/token."""
    env = os.environ if env is None else env
    base = env.get("XDG_CONFIG_HOME") or ""
    # The XDG spec: a relative $XDG_CONFIG_HOME is invalid and is ignored.
    root = Path(base) if base and os.path.isabs(base) else Path(env.get("HOME") or Path.home()) / ".config"
    return root / "tugswarm" / "token"


def sessions_path(env: Mapping[str, str] | None = None) -> Path:
    """Where serve keeps its signed-in stations across a restart: beside the kept token."""
    return token_path(env).with_name("sessions.json")


def write_secret(path: Path, text: str) -> None:
    """Write `text` to `path` as a secret (0600 from the start, in a 0700 folder, replaced atomically)."""
    _write(path, text.rstrip("\n"))


def read_secret(path: Path) -> str | None:
    """The text of a secret file, or None when there is none or it cannot be read."""
    try:
        return Path(path).read_text()
    except OSError:
        return None


def _write(path: Path, token: str) -> None:
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    # Created 0600 from the start (never readable by others, not even for a moment), then renamed into place.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(token + "\n")
        os.chmod(tmp, 0o600)  # whatever the umask
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def load_or_create(path: Path | None = None, *, new: bool = False) -> tuple[str, str]:
    """(token, how): the kept token ("kept in PATH"), or a fresh one written there ("generated, kept in PATH")
    when there is none yet or `new` is set. A file others may read is made 0600 again (the token is a secret)."""
    path = token_path() if path is None else Path(path)
    try:
        if not new and path.exists():
            tok = path.read_text().strip()
            if len(tok) >= MIN_LEN:
                if stat.S_IMODE(path.stat().st_mode) & 0o077:
                    os.chmod(path, 0o600)
                return tok, f"kept in {path}"
        tok = secrets.token_urlsafe(24)
        _write(path, tok)
    except OSError as e:
        raise TokenFileError(f"the kept token {path}: {e.strerror or e} (set $TUGSWARM_TOKEN or --token-file "
                             f"instead)") from None
    return tok, f"generated, kept in {path}"
