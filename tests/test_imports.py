"""Who may import whom, checked from the source (every import, also those inside functions).

Each part of the console is a package; the table below is the whole list of what each part may import from the
others (besides the package root `console`: __version__, data_dir). Anything else is a failure.

    engine              pure numerics: no console, no servers, sockets, threads or clocks
    console.state       the snapshots: nothing of the console
    console.loop        the loop and its contract: the state only
    console.live        the MAVLink ground station: the loop's Plant contract
    console.door        the front door (credentials, limits, the viewer's relay, the kept token): the loop's
                        alarm conditions only (the throttle's warning)
    console.recording   writer, reader, tools, Foxglove live: the front door's loopback check only
    console.api         the loop's commands, the state, the recordings folder, the front door
    console.viewer      the loop, the state, recordings, the front door, and the wire's models (api.models: what
                        a tug's answer says)
    console.client      the API's response models only (it talks HTTP, nothing in-process)
    console.campaign    console.machine (the machine line) only
    console.tugsim      the live wire, fleet files and signing (it is a fleet, speaking the same MAVLink)
    console.server, console.cli   may wire everything
And no import cycle among the console's modules, lazy imports (inside functions) included.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parent.parent

FORBIDDEN_IN_ENGINE = {"console", "fastapi", "uvicorn", "viser", "mcap", "pymavlink", "websockets", "httpx",
                       "socket", "asyncio", "time", "subprocess", "concurrent"}
#: part -> the other parts (or single modules) it may import
ALLOWED: dict[str, set[str]] = {
    "console.state": set(),
    "console.loop": {"console.state"},
    "console.live": {"console.loop", "console.state"},
    "console.door": {"console.loop.alarms"},
    "console.recording": {"console.door.auth"},
    "console.api": {"console.loop", "console.state", "console.recording.store", "console.door"},
    "console.viewer": {"console.loop", "console.state", "console.recording", "console.door", "console.api.models"},
    "console.client": {"console.api.models"},
    "console.campaign": {"console.machine"},
    "console.tugsim": {"console.live.wire", "console.live.fleet", "console.live.signing"},
}
WIRING = {"console.server", "console.cli", "console.machine"}


def _modules():
    for top in ("engine", "console"):
        for p in (REPO / top).rglob("*.py"):
            parts = list(p.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            yield ".".join(parts), p


def _imports(name: str, path: Path, run_time_only: bool = False) -> set[str]:
    """What a module imports, lazy imports included; `run_time_only` leaves out `if TYPE_CHECKING:` blocks (the
    layers count them: a type is a dependency too; a cycle does not: they never run)."""
    tree = ast.parse(path.read_text(), str(path))
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in _import_nodes(tree, run_time_only):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)  # `from . import x` may name a module
    return out


def _type_checking(node: ast.AST) -> bool:
    t = getattr(node, "test", None)
    return isinstance(node, ast.If) and ((isinstance(t, ast.Name) and t.id == "TYPE_CHECKING")
                                         or (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"))


def _import_nodes(tree: ast.AST, run_time_only: bool):
    todo = list(ast.iter_child_nodes(tree))
    while todo:
        node = todo.pop()
        if run_time_only and _type_checking(node):
            todo.extend(node.orelse)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        else:
            todo.extend(ast.iter_child_nodes(node))


def _hits(imported: set[str], banned: set[str]) -> set[str]:
    return {i for i in imported for b in banned if i == b or i.startswith(b + ".")}


def test_engine_is_pure():
    bad = {n: sorted(_hits(_imports(n, p), FORBIDDEN_IN_ENGINE)) for n, p in _modules() if n.startswith("engine")}
    assert not {n: v for n, v in bad.items() if v}, bad
    # A lock makes a cache safe to share between a caller's threads; the engine never starts one.
    starts = [n for n, p in _modules() if n.startswith("engine") and "Thread(" in p.read_text()]
    assert not starts, starts


def _part(module: str) -> str:
    return ".".join(module.split(".")[:2])


def test_console_layers():
    problems = {}
    for name, path in _modules():
        part = _part(name)
        if not name.startswith("console.") or part in WIRING:
            continue
        assert part in ALLOWED, f"{name}: a new part of the console: add it to ALLOWED with what it may import"
        bad = set()
        for m in _imports(name, path):
            if not m.startswith("console.") or _part(m) == part or m.startswith(("console.__version__",
                                                                                 "console.data_dir")):
                continue
            if not any(m == a or m.startswith(a + ".") for a in ALLOWED[part]):
                bad.add(m)
        if bad:
            problems[name] = sorted(bad)
    assert not problems, problems


def test_every_part_has_a_package_map():
    for part in ALLOWED:
        init = REPO / part.replace(".", "/") / "__init__.py"
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc, f"{init}: no package map"
        for mod in (init.parent).glob("*.py"):
            if mod.stem not in ("__init__", "__main__"):
                assert f"{mod.stem}.py" in doc, f"{init}: the package map does not name {mod.name}"


def test_no_import_cycles_in_the_console():
    mods = {n: p for n, p in _modules() if n.startswith("console")}
    # Lazy imports count: one inside a function closes a cycle as surely, only later (the day it runs).
    graph = {n: {m for m in _imports(n, p, run_time_only=True) if m in mods and m != n} for n, p in mods.items()}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in graph[n]:
            if state.get(m) == 1:
                cycles.append([*stack[stack.index(m):], m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in graph:
        if n not in state:
            visit(n)
    assert not cycles, cycles
