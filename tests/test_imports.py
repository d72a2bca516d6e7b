"""Who may import whom, checked from the source (every import, also those inside functions).

    engine              pure numerics: no console, no servers, sockets, threads or clocks
    console.loop ...    the loop and its contract (loop, commands, plant, watchdog, state of the mission):
                        nothing of the API, the viewer, the CLI or the server wiring
    console.live        the MAVLink ground station: the loop's Plant contract, never the API or the viewer
    api                 (api, recordings_api, auth, guard, api_models): the loop's commands and snapshots,
                        the viewer only through its front door (viewer_proxy)
    viewer              (scene, replay, viewer_proxy): the loop's commands and snapshots, never the API
    server, cli         may wire everything
And no import cycle among the console's modules at module level.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

FORBIDDEN_IN_ENGINE = {"console", "fastapi", "uvicorn", "viser", "mcap", "pymavlink", "websockets", "httpx",
                       "socket", "asyncio", "time", "subprocess", "concurrent"}
LOOP = {"console.loop", "console.commands", "console.plant", "console.watchdog"}
API = {"console.api", "console.recordings_api", "console.auth", "console.guard", "console.api_models"}
VIEWER = {"console.scene", "console.replay", "console.viewer_proxy"}
WIRING = {"console.server", "console.cli"}


def _modules():
    for top in ("engine", "console"):
        for p in (REPO / top).rglob("*.py"):
            parts = list(p.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            yield ".".join(parts), p


def _imports(name: str, path: Path, top_level_only: bool = False) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out: set[str] = set()
    nodes = tree.body if top_level_only else ast.walk(tree)
    for node in nodes:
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


def _hits(imported: set[str], banned: set[str]) -> set[str]:
    return {i for i in imported for b in banned if i == b or i.startswith(b + ".")}


def test_engine_is_pure():
    bad = {n: sorted(_hits(_imports(n, p), FORBIDDEN_IN_ENGINE)) for n, p in _modules() if n.startswith("engine")}
    assert not {n: v for n, v in bad.items() if v}, bad
    # A lock makes a cache safe to share between a caller's threads; the engine never starts one.
    starts = [n for n, p in _modules() if n.startswith("engine") and "Thread(" in p.read_text()]
    assert not starts, starts


def test_console_layers():
    rules = [
        (LOOP, API | VIEWER | WIRING | {"console.live"}),
        ({"console.live"}, API | VIEWER | WIRING),
        (API, {"console.scene", "console.replay"} | WIRING | {"console.live"}),
        (VIEWER, API - {"console.auth", "console.guard"} | WIRING),
    ]
    problems = {}
    for name, path in _modules():
        for who, banned in rules:
            if any(name == w or name.startswith(w + ".") for w in who):
                hits = _hits(_imports(name, path), banned)
                if hits:
                    problems[name] = sorted(hits)
    assert not problems, problems


def test_no_import_cycles_in_the_console():
    mods = {n: p for n, p in _modules() if n.startswith("console")}
    graph = {n: {m for m in _imports(n, p, top_level_only=True) if m in mods and m != n} for n, p in mods.items()}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in graph[n]:
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in graph:
        if n not in state:
            visit(n)
    assert not cycles, cycles
