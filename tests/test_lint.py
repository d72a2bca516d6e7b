"""Lint and types (issue 11): `ruff check` and `mypy` over PATHS are clean, with the settings in pyproject.toml
([tool.ruff], [tool.mypy]). Both run as the venv's own modules (`sys.executable -m ...`, from the test extra); a
missing tool FAILS with a clear message, it never skips. mypy keeps its incremental cache in .mypy_cache, so a
re-run takes about a second."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.process

REPO = Path(__file__).resolve().parent.parent

#: The packages each tool holds clean.
PATHS = {"ruff": ["engine", "console", "benchmarks", "tests"], "mypy": ["engine", "console"]}

TOOLS = {
    "ruff": ["ruff", "check", "--no-fix", *PATHS["ruff"]],
    "mypy": ["mypy", *PATHS["mypy"]],
}


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_clean(tool):
    if importlib.util.find_spec(tool) is None:
        pytest.fail(f"{tool} is not installed in {sys.prefix}: pip install -e '.[test]' (or run ./dev test)")
    r = subprocess.run([sys.executable, "-m", *TOOLS[tool]], cwd=REPO, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, f"{tool} over {', '.join(PATHS[tool])} is not clean:\n{r.stdout}{r.stderr}"
