"""Shared test fixtures.

Browser fixtures (for tests that drive a real page, e.g. tests/test_scene.py):

  * `chromium` (session): Debian's /usr/bin/chromium (override with $TUGSWARM_CHROMIUM) launched headless by
    playwright's sync API with the flags in CHROMIUM_ARGS. Never `playwright install` (it downloads, and fails
    offline). A missing chromium or playwright FAILS the test with a clear message, it never skips: CI installs
    them (apt-get install chromium; pip install playwright).
  * `page` (function): a fresh 1280 x 800 page in its own browser context, closed afterwards.

Software WebGL renders viser's scene (the page shows a "Software WebGL rendering detected" notice).
"""

from __future__ import annotations

import gc
import os
import shutil

import pytest

# One BLAS thread per process, set before anything loads NumPy (the consoles and tools the tests start inherit
# it): the workers already fill the cores, and OpenBLAS's extra threads spin while they wait for work, taking a
# core from another worker (beside one busy process, test_osqp_large_n[1000] took 3.1 s with two BLAS threads
# and 0.6 s with one).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

CHROMIUM_PATH = os.environ.get("TUGSWARM_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]


_GC_EVERY = 20          # tests between two full collections of the test process's heap
_gc_count = [0]


@pytest.fixture(autouse=True)
def _gc_out_of_the_way():
    """Each test starts with what earlier tests left frozen out of the cyclic GC's reach (as `serve` freezes its
    start-up, console.server.build): late in the suite a full collection of this process's heap pauses every
    thread for up to a second, enough for an in-process live link to miss its heartbeats and go LOST. Every
    _GC_EVERY tests, between tests, the heap is thawed and collected once, so the suite's garbage is freed."""
    gc.freeze()
    yield
    _gc_count[0] += 1
    if _gc_count[0] % _GC_EVERY == 0:
        gc.unfreeze()
        gc.collect()


@pytest.fixture(scope="session", autouse=True)
def _private_config_home(tmp_path_factory):
    """$XDG_CONFIG_HOME (and so the token `serve` keeps, console.door.tokenstore) in a folder of the session for
    every test and every process it starts: tests never read or write the real user's ~/.config."""
    d = tmp_path_factory.mktemp("xdg-config")
    old = os.environ.get("XDG_CONFIG_HOME")
    os.environ["XDG_CONFIG_HOME"] = str(d)
    try:
        yield d
    finally:
        if old is None:
            os.environ.pop("XDG_CONFIG_HOME", None)
        else:
            os.environ["XDG_CONFIG_HOME"] = old


@pytest.fixture(scope="session")
def chromium():
    if not (os.path.isfile(CHROMIUM_PATH) and os.access(CHROMIUM_PATH, os.X_OK)):
        found = shutil.which("chromium")
        pytest.fail(f"browser tests need Chromium at {CHROMIUM_PATH} (found on PATH: {found}); install Debian's "
                    f"package with `apt-get install chromium` or set $TUGSWARM_CHROMIUM", pytrace=False)
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as e:
        pytest.fail(f"browser tests need playwright (pip install playwright; never `playwright install`): {e}",
                    pytrace=False)
    pw = sync_playwright().start()
    try:
        browser = pw.chromium.launch(executable_path=CHROMIUM_PATH, args=CHROMIUM_ARGS, headless=True)
    except Exception as e:
        pw.stop()
        pytest.fail(f"could not launch {CHROMIUM_PATH}: {e}", pytrace=False)
    try:
        yield browser
    finally:
        browser.close()
        pw.stop()


@pytest.fixture
def page(chromium):
    ctx = chromium.new_context(viewport={"width": 1280, "height": 800})
    pg = ctx.new_page()
    try:
        yield pg
    finally:
        ctx.close()


@pytest.fixture(scope="session")
def artifacts():
    """The folder for screenshots and other test artifacts (git-ignored)."""
    from pathlib import Path

    d = Path(__file__).resolve().parent / "artifacts"
    d.mkdir(exist_ok=True)
    return d


@pytest.fixture
def serve(tmp_path):
    """`serve(*args, **kw)` starts a real `tugswarm serve` process (tests/serverutil.Serve); all are killed after."""
    from serverutil import Serve

    started = []

    def start(*args, **kw):
        d = tmp_path / f"run{len(started)}"
        d.mkdir()
        s = Serve(d, *args, **kw)
        started.append(s)
        return s

    yield start
    for s in started:
        s.close()


# Test tiers (markers; `./dev test -m unit` runs the fast ones). Every test module says its tier explicitly,
# `pytestmark = pytest.mark.<tier>` (or, in a module whose tests differ, a marker on each test); the collection
# check below fails the run when a test has no tier or more than one.
#   unit     in-process logic: numerics, the loop stepped by hand or on the lockstep clock, files, parsers
#   process  real servers and processes: uvicorn, viser, `tugswarm serve`, the CLI, a wheel
#   browser  a real page in Debian's chromium (any test using the page/chromium fixtures)
#   hil      hardware-in-the-loop stand-ins: MAVLink links to tugsim, MAVProxy, ptys
TIERS = ("unit", "process", "browser", "hil")
_BROWSER_FIXTURES = {"page", "chromium"}


def tier_problem(item) -> str | None:
    """Why `item` does not have exactly one tier (None: it does); a test driving a browser must be `browser`."""
    tiers = sorted({m.name for m in item.iter_markers() if m.name in TIERS})
    if len(tiers) != 1:
        return (f"{item.nodeid}: no tier marker (set `pytestmark = pytest.mark.<tier>` in its module, one of "
                f"{', '.join(TIERS)})" if not tiers else f"{item.nodeid}: more than one tier: {', '.join(tiers)}")
    if _BROWSER_FIXTURES & set(getattr(item, "fixturenames", ())) and tiers != ["browser"]:
        return f"{item.nodeid}: uses a browser fixture but its tier is {tiers[0]}, not browser"
    return None


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    problems = [p for p in map(tier_problem, items) if p is not None]
    if problems:
        raise pytest.UsageError("test tiers:\n  " + "\n  ".join(problems))
