"""Fuzzing the REST API from its own OpenAPI schema, against a real uvicorn server and the real control loop.

1,000+ malformed (schema-violating) requests -- wrong types, missing and extra fields, NaN/inf, numbers beyond a
double, out-of-range values, wrong content types, garbage bytes, non-object bodies, bad path and query
parameters -- must cause no 5xx and no change of mission state (tug set, goal, plan, mode, gains, e-stop, closure),
compared through GET /api/state. Two generators, both driven by the served /openapi.json:

* schemathesis in negative mode (its own schema mutations), and
* a hypothesis strategy of ours that takes a valid body built from the schema and breaks it one way on purpose.

Each request goes out with the right token (so that it gets past authentication and reaches validation), with
none, or with a wrong one. Whether a request is malformed is decided here, independently of the server, by an
oracle: the body parsed as the server parses JSON and checked against the schema with a JSON Schema validator,
the content type, the path and query parameters. Only requests the oracle calls malformed are sent with the right
token; well-formed ones go out without a valid token and must then get 401 (and change nothing either).

Deterministic (derandomized) so that CI is reproducible; set TUGSWARM_FUZZ_RANDOM=1 to explore new inputs.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import re
import time
import zlib
from collections import Counter
from urllib.parse import parse_qsl, quote, unquote, urlsplit

import fastapi
import httpx
import jsonschema_rs
import pytest
import requests
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.core.control import SkipTest
from serverutil import TOKEN, running_console

from console.door.throttle import SignInThrottle

pytestmark = pytest.mark.process

SCHEMATHESIS_PER_OPERATION = 45    # x every operation that takes parameters or a body (18 now): ~800 requests
OWN_EXAMPLES = 600
MIN_MALFORMED = 1000

_SETTINGS = dict(deadline=None, database=None, derandomize=not os.environ.get("TUGSWARM_FUZZ_RANDOM"),
                 phases=[Phase.generate],  # no shrinking: a failure may have changed the state it shrinks in
                 suppress_health_check=list(HealthCheck))

WRONG_AUTH = [
    None,                                   # no Authorization header at all
    "Bearer " + TOKEN[:-1],                 # one character short
    "Bearer " + TOKEN + "x",
    "Bearer " + TOKEN.upper(),
    "Bearer",                               # scheme without credentials
    "Bearer  " + TOKEN + " trailing",
    "Basic " + TOKEN,                       # right secret, wrong scheme
    TOKEN,                                  # no scheme
    "Bearer null",
]

STREAMING = {"/api/stream"}  # answers forever: not a request/response to fuzz here
# Reads with only optional query parameters: schemathesis' negative cases for them include valid requests (an
# in-range `seconds`), which a read on loopback serves without a token; their validation is tested where they are
# (tests/api/test_alarms_api.py: bad and misspelt parameters answer 422 naming them).
OPTIONAL_QUERY_READS = {"/api/history"}
# Recent FastAPI does not read a body without a Content-Type as JSON (strict_content_type, on by default)
FASTAPI_STRICT_CONTENT_TYPE = "strict_content_type" in inspect.signature(fastapi.FastAPI.__init__).parameters
BOOL_QUERY = {"0", "off", "f", "false", "n", "no", "1", "on", "t", "true", "y", "yes"}  # what FastAPI reads as bool


# --------------------------------------------------------------------------------------------- the server

@pytest.fixture(scope="module")
def live(tmp_path_factory):
    with running_console(tmp_path_factory.mktemp("fuzz"), rate_hz=100.0) as (svc, client, base):
        # An interesting state to preserve: a goal being tracked and non-default gains.
        assert client.post("/api/goal", json={"x": 6.0, "y": 4.0, "psi_deg": 15.0}).status_code == 200
        assert client.post("/api/gains", json={"kp": 7.5, "kr": 1.5}).status_code == 200
        # The fuzzer sends thousands of wrong tokens from this one address, between its own reads with the right
        # token: the sign-in throttle (tested in test_attacks_round2.py) would rightly lock it out. Here it is
        # the validation under test, so this console's throttle never backs off.
        svc.app.throttle = SignInThrottle(free=10**9)
        spec = client.get("/openapi.json").json()
        with httpx.Client(base_url=base, timeout=10) as raw:
            yield Live(svc, client, raw, base, spec)
        assert svc.loop.running, "the control loop died during the fuzzing"


class Live:
    def __init__(self, svc, client, raw, base, spec):
        self.svc, self.client, self.raw, self.base, self.spec = svc, client, raw, base, spec
        self.oracle = Oracle(spec)
        self.baseline = mission_state(client.get("/api/state").json())
        self.counts: Counter = Counter()

    def send(self, method: str, url: str, headers: dict, body: bytes | None, *, source: str) -> httpx.Response:
        """Send one fuzz request (its auth chosen by the oracle) and check the two invariants."""
        path, query = _split(url)
        reason = self.oracle.malformed(method, path, query, headers.get("Content-Type"), body)
        auth = self._auth(reason, f"{method} {url}".encode() + (body or b""))
        h = {k: v for k, v in headers.items() if k.lower() != "authorization"}
        if auth is not None:
            h["Authorization"] = auth
        r = self.raw.request(method, url, headers=h, content=body)
        what = f"{method} {url} body={(body or b'')[:300]!r} content-type={h.get('Content-Type')!r} auth={auth!r}"
        assert r.status_code < 500, f"{what} -> {r.status_code} {r.text[:300]}"
        good = auth == "Bearer " + TOKEN
        if good:
            assert 400 <= r.status_code < 500, f"malformed ({reason}) but {what} -> {r.status_code} {r.text[:300]}"
        elif reason is None:  # well-formed, without a valid token: a command is refused, a read may be served
            if method != "GET":
                assert r.status_code == 401, f"well-formed without a valid token: {what} -> {r.status_code} {r.text[:200]}"
        else:
            assert 400 <= r.status_code < 500, f"{what} -> {r.status_code} {r.text[:300]}"
        if r.headers.get("content-type", "").startswith("application/json"):
            assert "error" in r.json(), f"{what} -> {r.status_code} without an error field: {r.text[:200]}"
        # A command is answered at the start of a tick and the tick's snapshot is published at its end: let that
        # tick finish before reading the state, so that a change is caught by the request that made it.
        seq = self.svc.loop.snapshot.seq
        t0 = time.perf_counter()
        while self.svc.loop.snapshot.seq <= seq and time.perf_counter() - t0 < 1.0:
            time.sleep(0.0005)
        after = mission_state(self.client.get("/api/state").json())
        assert after == self.baseline, (f"state changed by {what} -> {r.status_code} {r.text[:300]}:\n"
                                        f"{_diff(self.baseline, after)}")
        self.counts[source, "malformed+token" if good else ("malformed" if reason else "well-formed"),
                    "no token" if auth is None else ("token" if good else "wrong token")] += 1
        return r

    @staticmethod
    def _auth(reason, request: bytes) -> str | None:
        # Two thirds of the malformed requests carry the right token (they must be stopped by validation);
        # the rest, and every well-formed one, carry none or a wrong one (they must be stopped by auth).
        # Chosen from the request itself, so that hypothesis replays a failing example exactly.
        k = zlib.crc32(request)
        if reason is not None and k % 3:
            return "Bearer " + TOKEN
        return WRONG_AUTH[k % len(WRONG_AUTH)]

    def malformed_with_token(self) -> int:
        return sum(n for (_, kind, _), n in self.counts.items() if kind == "malformed+token")

    def malformed_total(self) -> int:
        return sum(n for (_, kind, _), n in self.counts.items() if kind.startswith("malformed"))


def mission_state(s: dict) -> dict:
    """The parts of GET /api/state that only a command may change (t, pose, thrust, ... evolve by themselves)."""
    keep = ("id", "x", "y", "theta_deg", "alpha_deg", "u_max", "enabled", "link", "available")
    # Arriving turns track / regulate into on_station by itself: one command state (goal and plan tell them apart).
    mode = "following a goal" if s["mode"] in ("track", "regulate", "on_station") else s["mode"]
    return {"goal": s["goal"], "plan": s["plan"], "mode": mode, "estop": s["estop"], "gains": s["gains"],
            "closure": s["closure"], "plant": s["plant"],
            "tugs": [{k: t[k] for k in keep} for t in s["tugs"]]}


def _diff(a: dict, b: dict) -> str:
    return "\n".join(f"  {k}: {a[k]!r} -> {b[k]!r}" for k in a if a[k] != b[k])


def _split(url: str) -> tuple[str, list[tuple[str, str]]]:
    u = urlsplit(url)
    return u.path, parse_qsl(u.query, keep_blank_values=True)


# --------------------------------------------------------------------------------------------- the oracle

class _Reject(ValueError):
    pass


def _no_constants(name):
    raise _Reject(f"non-finite number {name}")


class Oracle:
    """Says whether a request violates the OpenAPI schema, without asking the server."""

    def __init__(self, spec: dict) -> None:
        self.ops = {}  # (METHOD, path template) -> (path regex, params, body validator or None, body required)
        for template, item in spec["paths"].items():
            rx = re.compile("^" + re.sub(r"\\\{(\w+)\\\}", r"(?P<\1>[^/]*)", re.escape(template)) + "$")
            for method, op in item.items():
                params = {p["name"]: p for p in op.get("parameters", [])}
                validator, required = None, False
                rb = op.get("requestBody")
                if rb is not None:
                    schema = rb["content"]["application/json"]["schema"]
                    validator = jsonschema_rs.validator_for({**schema, "components": spec.get("components", {})})
                    required = bool(rb.get("required"))
                self.ops[method.upper(), template] = (rx, params, validator, required)

    def route(self, method: str, path: str):
        for (m, _template), (rx, params, validator, required) in self.ops.items():
            if m == method and (mt := rx.match(path)):
                return mt, params, validator, required
        return None

    def malformed(self, method, path, query, content_type, body) -> str | None:
        """None if the request is well-formed, else the reason it is not."""
        found = self.route(method, path)
        if found is None:
            return f"no operation {method} {path}"
        mt, params, validator, required = found
        for name, raw in mt.groupdict().items():
            try:
                v = unquote(raw, errors="strict")
            except UnicodeDecodeError:
                return f"path {name}={raw!r} is not UTF-8"
            schema = params[name]["schema"]
            if schema.get("type") == "integer" and not re.fullmatch(r"\s*[+-]?[0-9]{1,4000}\s*", v):
                return f"path {name}={v!r} is not an integer"
        last = dict(query)  # the server reads the last of repeated values
        for name, p in params.items():
            if p["in"] != "query" or name not in last:
                continue
            if p["schema"].get("type") == "boolean" and last[name].strip().lower() not in BOOL_QUERY:
                return f"query {name}={last[name]!r} is not a boolean"
        if validator is None:
            return None  # no body expected: FastAPI ignores one
        if not body:
            return "missing body" if required else None
        ct = (content_type or "").split(";")[0].strip().lower()
        if not ct and not FASTAPI_STRICT_CONTENT_TYPE:
            ct = "application/json"  # older FastAPI reads a body without a content type as JSON
        if not (ct == "application/json" or (ct.startswith("application/") and ct.endswith("+json"))):
            return f"content type {content_type!r}"
        try:
            value = json.loads(body, parse_constant=_no_constants)
        except _Reject as e:
            return str(e)
        except ValueError as e:
            return f"not JSON: {type(e).__name__}"
        if not _all_doubles(value):
            return "a number beyond a double"
        if not validator.is_valid(value):
            return "violates the body schema"
        return None


def _all_doubles(v) -> bool:
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return True
    if isinstance(v, int):
        return abs(v) <= 1.7976931348623157e308
    if isinstance(v, float):
        return math.isfinite(v)
    if isinstance(v, list):
        return all(_all_doubles(x) for x in v)
    if isinstance(v, dict):
        return all(_all_doubles(x) for x in v.values())
    return True


# --------------------------------------------------------------------------------------------- schemathesis

def _schemathesis_operations(spec):
    schema = schemathesis.openapi.from_dict(spec)
    # Security parameters are ours to set (right, wrong or no token): schemathesis must not negate them, or a
    # request whose only flaw is its Authorization header becomes valid once we put the right token on it.
    schema.config.generation.update(modes=[GenerationMode.NEGATIVE], with_security_parameters=False)
    for result in schema.get_all_operations():
        op = result.ok()
        if op.path not in STREAMING and op.path not in OPTIONAL_QUERY_READS:
            yield op


_REQUEST_KW = ("method", "url", "headers", "params", "data", "json", "cookies")


def test_schemathesis_negative_cases(live):
    ran = []
    for op in _schemathesis_operations(live.spec):
        strategy = op.as_strategy(generation_mode=GenerationMode.NEGATIVE)

        @settings(max_examples=SCHEMATHESIS_PER_OPERATION, **_SETTINGS)
        @given(case=strategy)
        def one(case):
            kw = case.as_transport_kwargs(base_url=live.base)
            prepared = requests.Request(**{k: v for k, v in kw.items() if k in _REQUEST_KW}).prepare()
            body = prepared.body.encode() if isinstance(prepared.body, str) else prepared.body
            headers = {k: v for k, v in prepared.headers.items()
                       if k.lower() in ("content-type",) or k.lower().startswith("x-")}
            live.send(prepared.method, prepared.url, headers, body, source="schemathesis")

        try:
            one()
        except SkipTest:  # nothing to negate: no parameters and no body (GET /api/state, POST /api/estop, ...)
            continue
        ran.append(f"{op.method.upper()} {op.path}")
    assert set(ran) >= {"POST /api/goal", "POST /api/tugs", "PUT /api/tugs/{tug_id}",
                        "DELETE /api/tugs/{tug_id}", "POST /api/gains"}, ran


# --------------------------------------------------------------------------------------------- our own generator

def _types(prop: dict) -> set[str]:
    if "anyOf" in prop:
        return set().union(*(_types(p) for p in prop["anyOf"]))
    t = prop.get("type")
    return {t} if isinstance(t, str) else set(t or ())


def _branch(prop: dict, typ: str) -> dict:
    for p in prop.get("anyOf", [prop]):
        if typ in _types(p):
            return p
    return prop


#: the spec's component schemas (set by _body_ops): nested models ($ref) in a body (a route's waypoints)
_COMPONENTS: dict = {}


def _valid_value(prop: dict):
    """A strategy of values that satisfy `prop` (a property schema of one of our models)."""
    if "$ref" in prop:
        return _valid_body(_COMPONENTS[prop["$ref"].rsplit("/", 1)[1]])
    types = _types(prop)
    opts = []
    if "number" in types or "integer" in types:
        p = _branch(prop, "number" if "number" in types else "integer")
        lo = p.get("minimum", p.get("exclusiveMinimum", -1e3))
        hi = p.get("maximum", 1e3)
        opts.append(st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False,
                              exclude_min="exclusiveMinimum" in p).map(lambda v: round(v, 6) or p.get("maximum", 1)))
    if "boolean" in types:
        opts.append(st.booleans())
    if "array" in types:
        p = _branch(prop, "array")
        n = p.get("minItems", 0)
        opts.append(st.lists(_valid_value(p["items"]), min_size=n, max_size=p.get("maxItems", n + 3)))
    if "null" in types:
        opts.append(st.none())
    return st.one_of(opts)


_JUNK = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False)
                     | st.text(max_size=8), lambda kids: st.lists(kids, max_size=3)
                     | st.dictionaries(st.text(max_size=5), kids, max_size=3), max_leaves=6)

NAN = "\x00NaN\x00"  # placeholders, replaced in the JSON text (JSON itself has no such numbers)
RAW_NUMBERS = {"NaN": "NaN", "Infinity": "Infinity", "-Infinity": "-Infinity", "1e400": "1e400",
               "-1e999": "-1e999", "bigint": "1" + "0" * 400, "hugeint": "9" * 5000}


def _wrong_type_value(prop: dict):
    types = _types(prop)
    opts = []
    if not types & {"number", "integer"}:
        opts.append(st.integers(-10, 10) | st.floats(-1e3, 1e3))
    if "string" not in types:
        opts.append(st.sampled_from(["1.5", "10", "NaN", "inf", "true", "", "x", "1e3", " 2 "]) | st.text(max_size=6))
    if "boolean" not in types:
        opts.append(st.booleans())
    if "null" not in types:
        opts.append(st.none())
    if "array" not in types:
        opts.append(st.lists(st.floats(-10, 10), min_size=0, max_size=4))
    else:
        p = _branch(prop, "array")
        n = p.get("minItems", 0)
        opts.append(st.lists(st.floats(0, 10), max_size=8).filter(lambda v: not n <= len(v) <= p.get("maxItems", 9)))
        opts.append(st.lists(st.sampled_from(["1", None, True, [1.0], {}]), min_size=max(n, 1), max_size=max(n, 1)))
    opts.append(st.dictionaries(st.sampled_from(["x", "value", "$ref"]), st.floats(-1, 1), max_size=2))
    return st.one_of(opts)


def _out_of_range(prop: dict):
    """Numbers that break a bound of `prop`, or None if it has none."""
    p = _branch(prop, "number")
    opts = []
    if "maximum" in p:
        m = p["maximum"]
        opts.append(st.sampled_from([m * 1.000001, m * 10, 1e308, float(10 ** 20)]))
    if "exclusiveMinimum" in p:
        m = p["exclusiveMinimum"]
        opts.append(st.sampled_from([m, -0.0 if m == 0 else m - 1, m - 1e-9, -1e308]))
    if "minimum" in p:
        m = p["minimum"]
        opts.append(st.sampled_from([m - 1e-9, m - 1, -1e308]))
    if "array" in _types(prop):
        a = _branch(prop, "array")
        it = a["items"]
        n = a.get("minItems", 1)
        bad = _out_of_range(it)
        if bad is not None:
            opts.append(st.tuples(bad, st.integers(0, n - 1)).map(lambda t: [1.0] * t[1] + [t[0]] + [1.0] * (n - 1 - t[1])))
    return st.one_of(opts) if opts else None


def _body_ops(spec):
    out = []
    comps = spec["components"]["schemas"]
    _COMPONENTS.update(comps)
    for template, item in spec["paths"].items():
        for method, op in item.items():
            rb = op.get("requestBody")
            if rb is None:
                continue
            ref = rb["content"]["application/json"]["schema"]["$ref"].rsplit("/", 1)[1]
            out.append((method.upper(), template, comps[ref]))
    return out


def _bodyless_posts(spec):
    return [(m.upper(), t) for t, item in spec["paths"].items() for m, op in item.items()
            if m == "post" and "requestBody" not in op and not op.get("parameters")]


@st.composite
def _valid_body(draw, model: dict) -> dict:
    props = model["properties"]
    req = set(model.get("required", ()))
    names = draw(st.lists(st.sampled_from(sorted(props)), unique=True, max_size=len(props)))
    body = {k: draw(_valid_value(props[k])) for k in sorted(req | set(names))}
    return body


@st.composite
def _broken_body(draw, model: dict) -> tuple[str, bytes, str]:
    """(how it is broken, JSON text, content type) for a body of `model`."""
    props = model["properties"]
    req = sorted(model.get("required", ()))
    body = draw(_valid_body(model))
    numeric = sorted(k for k, p in props.items() if _types(p) & {"number", "integer"})
    bounded = sorted(k for k, p in props.items() if _out_of_range(p) is not None)
    kinds = ["wrong type", "extra field", "not an object", "garbage", "truncated", "content type"]
    if numeric:                  # a model may have no number at all (POST /api/alarms/ack: ids and a flag)
        kinds.append("non-finite")
    if req:
        kinds.append("missing field")
    if bounded:
        kinds.append("out of range")
    kind = draw(st.sampled_from(kinds))
    ct = "application/json"
    raw = None
    if kind == "wrong type":
        k = draw(st.sampled_from(sorted(props)))
        body[k] = draw(_wrong_type_value(props[k]))
    elif kind == "missing field":
        for k in draw(st.lists(st.sampled_from(req), min_size=1, unique=True)):
            body.pop(k)
    elif kind == "extra field":
        name = draw(st.sampled_from(["speed", "X", "psi", "id", "__proto__", "regulate ", "tug_id", ""])
                    | st.text(min_size=1, max_size=8)).replace("\x00", "")
        if name in props:
            name += "_extra"
        body[name] = draw(_JUNK)
    elif kind == "non-finite":
        k = draw(st.sampled_from(numeric))
        body[k] = NAN
        raw = json.dumps(body).replace(json.dumps(NAN), draw(st.sampled_from(sorted(RAW_NUMBERS.values()))))
    elif kind == "out of range":
        k = draw(st.sampled_from(bounded))
        body[k] = draw(_out_of_range(props[k]))
    elif kind == "not an object":
        raw = json.dumps(draw(st.sampled_from([[], [body], "x", 1, 2.5, None, True, "{}"])))
    elif kind == "garbage":
        return kind, draw(st.binary(min_size=1, max_size=64).filter(_not_json_object)), ct
    elif kind == "truncated":
        text = json.dumps(body)
        return kind, text[: draw(st.integers(1, max(1, len(text) - 1)))].encode(), ct
    elif kind == "content type":
        ct = draw(st.sampled_from(["text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x",
                                   "application/xml", "application/octet-stream", "text/json", "json", "*/*", ""]))
        if ct == "application/x-www-form-urlencoded" and draw(st.booleans()):
            return kind, "&".join(f"{k}={v}" for k, v in body.items()).encode() or b"x=1", ct
        if not body:
            body = {"force": False} if "force" in props else body
    text = raw if raw is not None else json.dumps(body)
    return kind, text.encode(), ct


def _not_json_object(b: bytes) -> bool:
    try:
        return not isinstance(json.loads(b), dict)
    except ValueError:
        return True


BAD_IDS = ["abc", "1.5", "-0.5", "1e3", "0x1", "NaN", "inf", "-inf", "true", "null", "[0]", "{}", "0,1",
           "1" + "0" * 5000, "٣", "１", "%00", "../0", "0/extra", " ", "-", "+", "1 2", "0" * 10 + "x", "\u00e9"]


@st.composite
def _request(draw, spec, tug_ids):
    """(source kind, METHOD, url, headers, body) of one malformed request, or one without a valid token."""
    body_ops = _body_ops(spec)
    what = draw(st.sampled_from(["body"] * 6 + ["path", "query", "bodyless"]))
    if what == "body":
        method, template, model = draw(st.sampled_from(body_ops))
        kind, body, ct = draw(_broken_body(model))
        path = template.replace("{tug_id}", str(draw(st.sampled_from(tug_ids))))
        return kind, method, path, {"Content-Type": ct} if ct else {}, body
    if what == "path":
        method, template, model = draw(st.sampled_from([o for o in body_ops if "{tug_id}" in o[1]]
                                                        + [("DELETE", "/api/tugs/{tug_id}", None)]))
        bad = draw(st.sampled_from(BAD_IDS) | st.text(min_size=1, max_size=6).filter(
            lambda s: not re.fullmatch(r"\s*[+-]?[0-9]+\s*", s)))
        path = template.replace("{tug_id}", quote(bad, safe="" if "/" not in bad else "/"))
        body = json.dumps(draw(_valid_body(model))).encode() if model else None
        return "bad path", method, path, {"Content-Type": "application/json"} if model else {}, body
    if what == "query":
        bad = draw(st.sampled_from(["maybe", "2", "-1", "tru", "nan", "null", "[]", "True!", "ja", "ok"]))
        return "bad query", "DELETE", f"/api/tugs/{draw(st.sampled_from(tug_ids))}?force={quote(bad)}", {}, None
    # POST /api/estop, /api/hold, ...: nothing to malform; must be refused without a valid token, with any body.
    method, template = draw(st.sampled_from(_bodyless_posts(spec)))
    body = draw(st.none() | st.binary(max_size=32) | st.just(b'{"x": 1}'))
    return "no token", method, template, {"Content-Type": "application/json"} if body else {}, body


def test_own_malformed_requests(live):
    tug_ids = [t["id"] for t in live.baseline["tugs"]] + [99]
    kinds: Counter = Counter()

    @settings(max_examples=OWN_EXAMPLES, **_SETTINGS)
    @given(req=_request(live.spec, tug_ids))
    def one(req):
        kind, method, path, headers, body = req
        kinds[kind] += 1
        live.send(method, live.base + path, headers, body, source="own")

    one()
    # Every way of breaking a request was tried, and enough of them carried the right token.
    assert set(kinds) >= {"wrong type", "missing field", "extra field", "non-finite", "out of range", "not an object",
                          "garbage", "truncated", "content type", "bad path", "bad query", "no token"}, kinds


def test_totals_and_still_serving(live):
    """Runs after the two generators: the counts add up, and the console still takes a valid command."""
    if not {source for source, _, _ in live.counts} >= {"schemathesis", "own"}:
        pytest.skip("needs the two generators above to have run first")
    total = live.malformed_total()
    with_token = live.malformed_with_token()
    print(f"\nfuzz: {sum(live.counts.values())} requests, {total} malformed ({with_token} with the right token)")
    for key, n in sorted(live.counts.items()):
        print(f"  {' / '.join(key):45s} {n}")
    assert total >= MIN_MALFORMED, live.counts
    assert with_token >= MIN_MALFORMED // 2, live.counts
    r = live.client.post("/api/goal", json={"x": 2.0, "y": 1.0, "psi_deg": 0.0})
    assert r.status_code == 200, r.text
    time.sleep(0.05)
    assert live.client.get("/api/state").json()["goal"][:2] == [2.0, 1.0]
    assert live.svc.loop.running
