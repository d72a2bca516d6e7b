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
