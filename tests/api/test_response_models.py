"""One declaration of the wire (issue 19 item 3): every JSON route of the API declares its answer as a model of
console.api.models (so /openapi.json, the server's answers and the typed client share one set of field names).
Only three answer something else, each for its reason: the scenario (its file's tables, free-form), the state
stream (server-sent events) and a recording's download (the file)."""

from __future__ import annotations

import tempfile

import pytest

from console.api.app import create_app
from console.loop import LockstepClock
from console.loop.control import ControlLoop
from engine import load_scenario

pytestmark = pytest.mark.unit

NOT_A_MODEL = {("get", "/api/scenario"): "free-form: the scenario file's tables",
               ("get", "/api/stream"): "text/event-stream", ("get", "/api/recordings/{name}"): "the MCAP file"}


@pytest.fixture(scope="module")
def spec():
    loop = ControlLoop(load_scenario("paper-sim"), clock=LockstepClock())
    with tempfile.TemporaryDirectory() as d:
        yield create_app(loop, token="t" * 16, recordings_dir=d).api.openapi()


def _success_schema(op):
    code = next(c for c in op["responses"] if c.startswith("2"))
    return op["responses"][code].get("content", {}).get("application/json", {}).get("schema")


def test_every_json_route_answers_a_declared_model(spec):
    bare = []
    ops = [(m, p, op) for p, item in spec["paths"].items() for m, op in item.items()]
    assert len(ops) >= 50
    for method, path, op in ops:
        if (method, path) in NOT_A_MODEL:
            continue
        sch = _success_schema(op) or {}
        ref = sch.get("$ref") or sch.get("items", {}).get("$ref")
        if not (ref or "").startswith("#/components/schemas/"):
            bare.append(f"{method.upper()} {path}: {sch}")
    assert not bare, "routes without a response model:\n" + "\n".join(bare)


def test_the_exceptions_are_what_they_say(spec):
    assert _success_schema(spec["paths"]["/api/stream"]["get"]) is None
    assert _success_schema(spec["paths"]["/api/recordings/{name}"]["get"]) is None
    assert _success_schema(spec["paths"]["/api/scenario"]["get"])["type"] == "object"


@pytest.mark.parametrize(("model", "cls", "computed"), [
    ("Tug", "TugState", set()), ("LoopStats", "LoopStats", set()), ("Alarm", "Alarm", {"active", "acked"})])
def test_the_state_types_models_are_generated_from_their_fields(model, cls, computed, spec):
    """Tug, LoopStats and Alarm are declared once, in console.state: each field's name, type, default and
    description reach the model and the OpenAPI schema from there (the drift of `name`, str vs str | None, cannot
    come back)."""
    import dataclasses
    import typing

    import console.api.models as m
    import console.state as st

    M, C = getattr(m, model), getattr(st, cls)
    hints = typing.get_type_hints(C)
    fields = dataclasses.fields(C)
    assert set(M.model_fields) == {f.name for f in fields} | computed
    for f in fields:
        mf = M.model_fields[f.name]
        assert mf.annotation == hints[f.name], f.name
        assert mf.description == f.metadata["doc"] and f.metadata["doc"], f.name
        if f.default is dataclasses.MISSING:
            assert mf.is_required(), f.name
        else:
            assert mf.default == f.default, f.name
    props = spec["components"]["schemas"][model]["properties"]
    assert {k: v.get("description") for k, v in props.items() if k not in computed} == \
        {f.name: f.metadata["doc"] for f in fields}


def test_the_state_as_served_is_the_snapshots_fields():
    """Snapshot.as_dict derives from the fields: every field is served (stats as "loop", closure_margin inside
    "closure"), but the planned path (GET /api/plan), and the State model names each key served."""
    import dataclasses

    import console.api.models as m
    from console.state import Snapshot

    loop = ControlLoop(load_scenario("paper-sim"), clock=LockstepClock())
    loop.step()
    d = loop.snapshot.as_dict()
    names = {f.name for f in dataclasses.fields(Snapshot)}
    assert set(d) == (names - {"plan_path", "closure_margin", "stats"}) | {"loop"}
    assert d["closure"] == {"ok": loop.snapshot.closure, "margin": loop.snapshot.closure_margin}
    assert d["tugs"][0] == loop.snapshot.tugs[0].as_dict() and d["hull"][0] == list(loop.snapshot.hull[0])
    m.State.model_validate(d | {"watchdog": {"ok": True, "age_s": 0.0}})
    assert set(d) <= set(m.State.model_fields), set(d) - set(m.State.model_fields)


def test_the_models_package_names_each_model_once_and_loads_a_module_when_asked():
    """console.api.models is one module per resource behind a lazy package: each name has one home module,
    `__all__` is every name, and importing the package (as `tugswarm ctl` does before any answer) loads neither
    pydantic nor a model; asking for `State` loads the state's module and nothing of placement or the requests."""
    import ast
    import pathlib
    import subprocess
    import sys

    import console.api.models as m

    assert sorted(m.__all__) == sorted(m._HOME)
    pkg = pathlib.Path(m.__file__).parent
    defined = {}
    for p in pkg.glob("*.py"):
        tree = ast.parse(p.read_text())
        # Tug, Alarm and LoopStats are generated (assigned in the else of `if TYPE_CHECKING:`).
        nodes = [x for node in tree.body for x in ([node, *node.orelse] if isinstance(node, ast.If) else [node])]
        for node in nodes:
            if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
                names = [node.name]
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                names = [node.target.id]
            else:
                names = [t.id for t in getattr(node, "targets", []) if isinstance(t, ast.Name)]
            for n in names:
                if n in m._HOME:
                    assert n not in defined, f"{n} declared in {defined.get(n)} and {p.stem}"
                    defined[n] = p.stem
    assert defined == m._HOME
    for n, home in m._HOME.items():
        assert getattr(m, n) is getattr(__import__(f"console.api.models.{home}", fromlist=[n]), n), n
    code = ("import sys, console.api.models as m, console.client.calls\n"
            "before = sorted(k for k in sys.modules if k.startswith(('pydantic', 'console.api.models.')))\n"
            "m.State\n"
            "after = sorted(k for k in sys.modules if k.startswith('console.api.models.'))\n"
            "print(before, after)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    before, after = out.stdout.strip().split("] [")
    assert before == "[", before
    assert "'console.api.models.state'" in after and "placement" not in after and "requests" not in after, after


def test_every_model_the_client_names_exists():
    """console.client.calls names its answers' models by name (resolved at the first answer, so ctl starts
    without pydantic): each name is one of console.api.models'."""
    import pathlib
    import re

    import console.api.models as m
    import console.client.calls as calls

    named = set(re.findall(r'_(?:one|many)\("(\w+)"\)', pathlib.Path(calls.__file__).read_text()))
    assert len(named) >= 12, named
    assert named <= set(m._HOME), named - set(m._HOME)
