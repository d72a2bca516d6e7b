"""The suite's tiers are explicit (issue 19 item 8): the collection check of tests/conftest.py refuses a test with no
tier, with two, or driving a browser outside the browser tier; and every collected test has exactly one."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import TIERS, tier_problem

pytestmark = pytest.mark.unit

TESTS = Path(__file__).resolve().parent


class FakeItem:
    def __init__(self, marks, fixtures=()):
        self.nodeid = "tests/x.py::test_x"
        self.fixturenames = list(fixtures)
        self._marks = [getattr(pytest.mark, m).mark for m in marks]

    def iter_markers(self):
        return iter(self._marks)


@pytest.mark.parametrize(("marks", "fixtures", "needle"), [
    ((), (), "no tier marker"),
    (("parametrize",), (), "no tier marker"),
    (("unit", "process"), (), "more than one tier: process, unit"),
    (("process",), ("page",), "uses a browser fixture but its tier is process"),
])
def test_tier_problems_are_named(marks, fixtures, needle):
    assert needle in tier_problem(FakeItem(marks, fixtures))


@pytest.mark.parametrize("tier", TIERS)
def test_one_tier_passes(tier):
    assert tier_problem(FakeItem((tier,), ("page",) if tier == "browser" else ())) is None


def test_a_module_without_a_tier_fails_the_collection(tmp_path):
    d = tmp_path / "t"
    d.mkdir()
    (d / "conftest.py").write_text(  # the suite's own hook, loaded from tests/conftest.py
        "import importlib.util\n"
        f"spec = importlib.util.spec_from_file_location('suite_conftest', {str(TESTS / 'conftest.py')!r})\n"
        "mod = importlib.util.module_from_spec(spec)\nspec.loader.exec_module(mod)\n"
        "pytest_collection_modifyitems = mod.pytest_collection_modifyitems\n")
    (d / "test_a.py").write_text("import pytest\npytestmark = pytest.mark.unit\n\ndef test_ok():\n    pass\n")
    (d / "test_b.py").write_text("def test_untiered():\n    pass\n")
    p = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", str(d)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode != 0
    assert "test_b.py::test_untiered: no tier marker" in p.stdout + p.stderr
    assert "test_a.py::test_ok" not in (p.stdout + p.stderr).split("test tiers:")[-1]
