"""`serve` keeps its generated token across restarts (console.door.tokenstore): a 0600 file in
$XDG_CONFIG_HOME/tugswarm/token, rotated by --new-token; $TUGSWARM_TOKEN and --token-file win over it.
Every test here points XDG_CONFIG_HOME at its own tmp folder (conftest also does so for the whole session)."""

import os
import re
import stat
import subprocess
import sys

import httpx
import pytest
from serverutil import REPO

from console.door.tokenstore import load_or_create, token_path
from console.server import ServeError, resolve_token

LINE = re.compile(r"^\s*token \((?P<source>.*)\): (?P<token>\S+)\s*$", re.M)


def _printed(s) -> tuple[str, str]:
    m = LINE.search(s.stdout())
    assert m, f"no token line in serve's output:\n{s.stdout()}"
    return m["token"], m["source"]


def _mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def _works(base: str, token: str) -> int:
    return httpx.get(base + "/api/session", headers={"Authorization": f"Bearer {token}"}, timeout=5).status_code


@pytest.mark.unit
def test_token_path_follows_xdg_config_home(tmp_path):
    assert token_path({"XDG_CONFIG_HOME": str(tmp_path)}) == tmp_path / "tugswarm" / "token"
    assert token_path({"HOME": str(tmp_path)}) == tmp_path / ".config" / "tugswarm" / "token"
    # The XDG spec: a relative $XDG_CONFIG_HOME is ignored.
    assert token_path({"XDG_CONFIG_HOME": "rel/dir", "HOME": str(tmp_path)}) == tmp_path / ".config/tugswarm/token"


@pytest.mark.unit
def test_kept_token_created_0600_reused_and_rotated(tmp_path):
    p = tmp_path / "cfg" / "tugswarm" / "token"
    tok, how = load_or_create(p)
    assert how == f"generated, kept in {p}" and len(tok) >= 24
    assert p.read_text() == tok + "\n"
    assert _mode(p) == 0o600 and _mode(p.parent) == 0o700
    assert load_or_create(p) == (tok, f"kept in {p}")
    new, how = load_or_create(p, new=True)
    assert new != tok and how.startswith("generated") and p.read_text().strip() == new and _mode(p) == 0o600
    # A kept file others could read is made private again; a short (damaged) one is replaced.
    os.chmod(p, 0o644)
    assert load_or_create(p)[0] == new and _mode(p) == 0o600
    p.write_text("short\n")
    again, how = load_or_create(p)
    assert again not in ("short", new) and how.startswith("generated")
    assert not [f for f in p.parent.iterdir() if f.name != "token"]   # no temporary file left behind


@pytest.mark.unit
def test_environment_and_token_file_win_over_the_kept_token(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "cfg"))
    kept = tmp_path / "cfg" / "tugswarm" / "token"
    monkeypatch.delenv("TUGSWARM_TOKEN", raising=False)
    tok, src = resolve_token()
    assert src == f"generated, kept in {kept}" and kept.read_text().strip() == tok
    tf = tmp_path / "tok.txt"
    tf.write_text("file-token-0123456\n")
    assert resolve_token(str(tf), new_token=True)[0] == "file-token-0123456"
    monkeypatch.setenv("TUGSWARM_TOKEN", "env-token-0123456")
    assert resolve_token(str(tf), new_token=True)[0] == "env-token-0123456"
    assert kept.read_text().strip() == tok                     # neither touched the kept token
    monkeypatch.delenv("TUGSWARM_TOKEN")
    # Where the token cannot be kept (here "tugswarm" is a file, not a folder): one line naming the file.
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    (blocked / "tugswarm").write_text("not a folder")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(blocked))
    with pytest.raises(ServeError, match=re.escape(str(blocked / "tugswarm" / "token"))):
        resolve_token()


@pytest.mark.process
def test_serve_keeps_its_token_across_restarts_and_new_token_rotates(serve, tmp_path):
    cfg = tmp_path / "xdg"
    kept = cfg / "tugswarm" / "token"
    a = serve("--no-record", token=None, config_home=cfg)
    a.wait_ready()
    tok1, src1 = _printed(a)
    assert src1 == f"generated, kept in {kept}", src1
    assert kept.read_text().strip() == tok1 and _mode(kept) == 0o600
    assert _works(a.base, tok1) == 200
    a.proc.terminate()
    assert a.wait() == 0
    # A second serve process: the same token, read from the file (the browser's saved token still signs in).
    b = serve("--no-record", token=None, config_home=cfg)
    b.wait_ready()
    tok2, src2 = _printed(b)
    assert (tok2, src2) == (tok1, f"kept in {kept}")
    assert _works(b.base, tok1) == 200
    b.proc.terminate()
    assert b.wait() == 0
    # --new-token: a fresh one, kept; the old one is refused.
    c = serve("--no-record", "--new-token", token=None, config_home=cfg)
    c.wait_ready()
    tok3, src3 = _printed(c)
    assert tok3 != tok1 and src3 == f"generated, kept in {kept}"
    assert kept.read_text().strip() == tok3 and _mode(kept) == 0o600
    assert _works(c.base, tok3) == 200 and _works(c.base, tok1) == 401
    c.proc.terminate()
    assert c.wait() == 0
    # $TUGSWARM_TOKEN wins and leaves the kept token alone.
    d = serve("--no-record", token="env-token-abcdefgh", config_home=cfg)
    d.wait_ready()
    assert _printed(d) == ("env-token-abcdefgh", "TUGSWARM_TOKEN")
    assert kept.read_text().strip() == tok3


@pytest.mark.process
def test_help_documents_the_kept_token():
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-m", "console.cli", "serve", "--help"], capture_output=True, text=True,
                         env=env, timeout=60).stdout
    flat = " ".join(out.split())
    assert "--new-token" in flat and "tugswarm/token" in flat and "0600" in flat, out
    assert "--token-file" in flat and "TUGSWARM_TOKEN" in flat


@pytest.mark.unit
def test_tests_run_with_a_private_config_dir(_private_config_home):  # noqa: PT019 (its value is checked)
    """The session's XDG_CONFIG_HOME (conftest) is a temporary folder: a test that starts serve without a token,
    or calls resolve_token, never reads or writes the real user's ~/.config/tugswarm/token."""
    assert os.environ["XDG_CONFIG_HOME"] == str(_private_config_home)
    assert token_path() == _private_config_home / "tugswarm" / "token"
    assert not str(token_path()).startswith(os.path.expanduser("~/.config"))
