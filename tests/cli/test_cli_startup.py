"""CLI start-up (issue 19 item 9): `tugswarm --help` and `tugswarm ctl ...` load no numerics (of the engine only its
heading convention, plain math; no numpy or scipy)
(checked in a fresh interpreter with `python -X importtime`); the names the CLI lists without the engine (the
allocators, the built-in scenarios, the help lines of commands built elsewhere) are the engine's and modules' own."""

from __future__ import annotations

import argparse
import importlib
import re
import subprocess
import sys

import pytest
from serverutil import REPO

import engine

cli = importlib.import_module("console.cli.main")   # (console.cli.main the attribute is the function main)

pytestmark = pytest.mark.process


def _modules(*args: str) -> set[str]:
    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "console.cli", *args], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    mods = {m.group(1).strip() for m in re.finditer(r"^import time:\s+\d+ \|\s+\d+ \|(.*)$", p.stderr, re.M)}
    assert mods, p.stderr[-2000:]
    return mods


def _imported(*args: str) -> set[str]:
    return {m.split(".")[0] for m in _modules(*args)}


@pytest.mark.parametrize("args", [["--help"], ["ctl", "--help"], ["ctl", "state", "--url", "http://127.0.0.1:9"],
                                  ["ctl", "goal", "1", "2", "0", "--url", "http://127.0.0.1:9"]])
def test_help_and_ctl_load_no_numerics(args):
    mods = _modules(*args)
    top = {m.split(".")[0] for m in mods}
    assert "console" in top                        # the measurement saw the CLI's own imports
    assert not {"scipy", "numpy", "osqp", "daqp", "shapely"} & top, sorted(top)
    # Of the engine, at most its lazy package and the heading convention (plain math) that ctl prints with.
    assert {m for m in mods if m.split(".")[0] == "engine"} <= {"engine", "engine.heading"}, sorted(mods)


def test_a_command_that_computes_loads_the_engine_but_not_scipy():
    """The engine imports scipy, osqp and the rest where a law needs them (BVLS, OSQP's fallback, the route
    planner's graph, placement), so a run with the default allocator never loads them."""
    top = _imported("simulate", "--duration", "0.1", "--no-record", "--quiet", "--json")
    assert {"engine", "numpy", "mcap"} <= top, sorted(top)
    assert not {"scipy", "osqp"} & top, sorted(top)


def test_an_allocator_loads_its_solver_when_made_not_in_its_first_solve():
    """The lazy imports stay out of the control tick: making an OSQP or BVLS allocator (a console's start, a layout
    change) loads its solver; OSQP's is otherwise first needed in the tick where the Newton method fails."""
    code = ("import sys; from engine import load_scenario, make_allocator\n"
            "B = load_scenario('paper-sim').layout.B\n"
            "before = {'osqp', 'scipy.sparse', 'scipy.optimize'} & set(sys.modules)\n"
            "make_allocator('osqp', B, 50.0); osqp = {'osqp', 'scipy.sparse'} <= set(sys.modules)\n"
            "make_allocator('bvls', B, 50.0); print(sorted(before), osqp, 'scipy.optimize' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.stdout.split() == ["[]", "True", "True"], p.stdout + p.stderr[-2000:]


def test_the_consoles_modules_load_no_scipy():
    """`tugswarm serve` builds console.server: importing it (the API, the loop) took 0.8 s more when the
    allocators imported scipy.optimize and osqp at the top, paid by every console that starts; viser (a fifth of
    the start-up) loads only when a console with a viewer is built, so `serve --no-viewer` goes without it."""
    code = "import sys, console.server; print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    top = set(p.stdout.split())
    assert {"console", "engine", "numpy", "fastapi"} <= top, p.stderr[-2000:]
    assert not {"scipy", "osqp", "viser"} & top, sorted(top)


def test_the_clis_names_are_the_engines():
    assert list(cli.ALLOCATORS) == sorted(engine.ALLOCATORS)
    assert cli.list_scenarios() == engine.list_scenarios()


def _help_lines(p: argparse.ArgumentParser) -> dict[str, str]:
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: a.help for a in sub._choices_actions}


@pytest.mark.parametrize("name", sorted(cli._ELSEWHERE))
def test_commands_built_elsewhere_have_their_own_help_line_when_not_built(name):
    full = _help_lines(cli._parser([name]))         # this one built by its module
    listed = _help_lines(cli._parser(["--help"]))   # listed by main.py only
    assert listed[name] == full[name] == cli._ELSEWHERE[name][2]
    assert list(listed) == list(full)               # same commands, same order


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["ctl", "--help"], ["ctl", "goal", "nope"]])
def test_help_and_usage_errors_load_neither_httpx_nor_the_models(args):
    """`--help`, `--version` and a bad argument answer before the client is loaded (console.client.config holds
    what the parser needs)."""
    top = _imported(*args)
    assert "console" in top
    assert not {"httpx", "pydantic", "rich", "importlib_metadata"} & top, sorted(top)


def test_ctl_talks_http_without_httpx():
    """The sync client (ctl's) is on the standard library's http.client: neither httpx nor httpcore (nor httpx's
    own command line: rich, click, pygments) is imported."""
    full = _modules("ctl", "state", "--url", "http://127.0.0.1:9")
    mods = {m.split(".")[0] for m in full}
    assert "console.client.transport" in full and "http" in mods  # the client did load
    assert not {"httpx", "httpcore", "h11", "certifi", "rich", "click", "pygments"} & mods, sorted(mods)
    # No answer came (a closed port), so no response model was needed: the models load with the first answer.
    assert not {m for m in full if m == "pydantic" or m.startswith("console.api.models.")}, sorted(full)


def test_version_is_read_when_asked():
    p = subprocess.run([sys.executable, "-m", "console.cli", "--version"], cwd=REPO, capture_output=True,
                       text=True, timeout=60)
    import console

    assert p.returncode == 0 and p.stdout.strip() == f"tugswarm {console.__version__}", p
    assert console.__version__ not in ("", "0+unknown")        # this checkout is installed (./dev test)


def test_plain_http_clients_trust_no_certificate():
    """A client of an http:// console loads no CA bundle: a context without CAs that still demands a verified
    certificate, so a TLS connection from it fails closed; https:// keeps httpx's verification (certifi)."""
    import ssl

    from console.client.client import _tls

    assert _tls("https://console.example:8443") is True and _tls("HTTPS://x") is True
    ctx = _tls("http://127.0.0.1:8000")
    assert isinstance(ctx, ssl.SSLContext)
    assert ctx.verify_mode == ssl.CERT_REQUIRED and ctx.check_hostname and ctx.get_ca_certs() == []
