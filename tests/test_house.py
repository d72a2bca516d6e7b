"""The house's rooms stay small (issue 19 item 6): no product module (console/, engine/) over 700 lines and no
class over 500, read from the source.

The rooms not yet split are listed below with the size they have today: a ceiling, so they can only shrink (a
split lowers or removes its entry; growing past it, or a new oversized room, fails). Each names what it is to
become.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parent.parent
MODULE_MAX = 700
CLASS_MAX = 500

#: module -> its ceiling in lines (to be split: what into)
MODULES_TO_SPLIT: dict[str, int] = {}
#: "module:Class" -> its ceiling in lines
CLASSES_TO_SPLIT: dict[str, int] = {}


def _modules():
    for top in ("console", "engine"):
        yield from sorted((REPO / top).rglob("*.py"))


def _rel(p: Path) -> str:
    return p.relative_to(REPO).as_posix()


def test_no_module_over_700_lines():
    over = {}
    for p in _modules():
        n = len(p.read_text().splitlines())
        limit = MODULES_TO_SPLIT.get(_rel(p), MODULE_MAX)
        if n > limit:
            over[_rel(p)] = (n, limit)
    assert not over, f"modules over their limit (lines, limit): {over}"


def test_no_class_over_500_lines():
    over = {}
    for p in _modules():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ClassDef):
                key = f"{_rel(p)}:{node.name}"
                n = node.end_lineno - node.lineno + 1
                limit = CLASSES_TO_SPLIT.get(key, CLASS_MAX)
                if n > limit:
                    over[key] = (n, limit)
    assert not over, f"classes over their limit (lines, limit): {over}"


def test_the_lists_name_only_rooms_that_still_need_them():
    """A room split below the house limit leaves the list (so the list is the true state of the house)."""
    sizes = {_rel(p): len(p.read_text().splitlines()) for p in _modules()}
    stale = [m for m in MODULES_TO_SPLIT if sizes.get(m, 0) <= MODULE_MAX]
    classes = {}
    for p in _modules():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ClassDef):
                classes[f"{_rel(p)}:{node.name}"] = node.end_lineno - node.lineno + 1
    stale += [c for c in CLASSES_TO_SPLIT if classes.get(c, 0) <= CLASS_MAX]
    assert not stale, f"split already: take them off the lists: {stale}"
