"""console.client against a real console (control loop + uvicorn in-process): goals with wait, refusals with the
API's reason, the e-stop, the SSE stream, the async client; and the client's field names against /openapi.json."""

from __future__ import annotations

import threading
import time

import pytest
from serverutil import TOKEN, run_async, running_console

from console.api.models import ROUTE_MODELS, State, Tug
from console.client.client import AsyncConsole, Console, ConsoleError
from console.loop.clock import LockstepClock

pytestmark = pytest.mark.process


@pytest.fixture
def console(tmp_path):
    with running_console(tmp_path, rate_hz=50.0) as (svc, _client, base), \
            Console(base, token=TOKEN, station="script", timeout=10) as c:
            yield svc, c, base


def test_goal_with_wait_returns_on_station(tmp_path):
    # the mission on the lockstep clock: waiting is measured in the mission's time
    with running_console(tmp_path, rate_hz=50.0, clock=LockstepClock()) as (_svc, _client, base), \
            Console(base, token=TOKEN, station="script", timeout=10) as c:
        t0 = c.state().t
        plan = c.goal(0.6, 0.3, 5.0, wait=True, timeout=60)
        s = c.state()
    assert plan.duration_s > 0 and not plan.regulate
    assert s.distance_to(0.6, 0.3) <= 0.25 and s.speed <= 0.05
    assert s.mode in ("track", "on_station") and s.command.station == "script"
    assert s.t - t0 >= plan.duration_s * 0.9   # it waited for the plan, not just the answer


def test_refused_goal_raises_with_the_api_reason(console):
    _, c, _ = console
    with pytest.raises(ConsoleError) as e:
        c.goal(1e6, 0, 0)
    assert e.value.status == 422 and "outside the workspace" in e.value.error
    c.take_command()
    with pytest.raises(ConsoleError) as e:               # another station in command: 409 with its name
        Console(c.url, token=TOKEN, station="other").goal(1, 1, 0)
    assert e.value.status == 409 and "script is in command" in e.value.error


def test_unauthenticated_and_unreachable(console, monkeypatch):
    _, _c, base = console
    monkeypatch.delenv("TUGSWARM_TOKEN", raising=False)
    with Console(base) as anon:
        assert anon.state().t >= 0                       # reads from loopback need no token
        with pytest.raises(ConsoleError) as e:
            anon.hold()
        assert e.value.status == 401 and "bearer" in e.value.error
    with pytest.raises(ConsoleError) as e:
        Console("http://127.0.0.1:9", token=TOKEN, timeout=2).state()
    assert e.value.status is None and e.value.kind == "unreachable"


def test_token_from_env_and_file(console, monkeypatch, tmp_path):
    _, _, base = console
    monkeypatch.setenv("TUGSWARM_TOKEN", TOKEN)
    assert Console(base).session().station == "api"
    monkeypatch.delenv("TUGSWARM_TOKEN")
    f = tmp_path / "token"
    f.write_text(TOKEN + "\n")
    assert Console(base, token_file=f, station="f").session().station == "f"
    with pytest.raises(ValueError, match="station name 'bad name!'"):
        Console(base, token=TOKEN, station="bad name!")


def test_estop_latches_and_ends_a_wait(console):
    _svc, c, _ = console
    errs = []

    def waiter():
        try:   # the same station (one live station per name: a second sign-in as "script" would be 409)
            c.goal(5.0, 0.0, 0.0, wait=True, timeout=60)
        except ConsoleError as e:
            errs.append(e)

    th = threading.Thread(target=waiter)
    th.start()
    time.sleep(1.0)
    with Console(c.url, token=TOKEN, station="bystander") as other:    # any station may e-stop
        assert other.estop().estop is True
        s = other.state()                                              # the answer came after the tick
        assert s.estop and s.mode == "estop" and all(t.thrust == 0.0 for t in s.tugs)
    th.join(10)
    assert errs and errs[0].kind == "estop" and "E-STOP from bystander" in errs[0].error
    with pytest.raises(ConsoleError) as e:
        c.goal(1, 1, 0)
    assert e.value.status == 409 and e.value.error == "e-stop latched: reset first"
    assert c.estop(reset=True).estop is False and c.state().mode == "hold"


def test_hold_tugs_command_recordings(console):
    _, c, _ = console
    assert c.take_command().station == "script"
    assert c.command().you == "script"
    assert len(c.hold().goal) == 3
    tugs = c.tugs()
    assert tugs and all(isinstance(t, Tug) for t in tugs)
    recs = c.recordings()
    assert any(r.recording_now for r in recs)
    with pytest.raises(ConsoleError) as e:
        c.arm()
    assert e.value.status == 409 and "live tugs" in e.value.error


def test_stream_yields_states(console):
    _, c, _ = console
    seqs = []
    for s in c.stream(hz=20):
        assert isinstance(s, State) and s.watchdog.ok
        seqs.append(s.seq)
        if len(seqs) == 5:
            break
    assert seqs == sorted(seqs) and len(set(seqs)) == 5


def test_async_client(console):
    _, _c, base = console

    async def main():
        async with AsyncConsole(base, token=TOKEN, station="script") as a:
            plan = await a.goal(0.3, 0.0, 0.0, wait=True, timeout=60)
            s = await a.state()
            states = []
            async for st in a.stream(hz=20):
                states.append(st)
                if len(states) == 3:
                    break
            with pytest.raises(ConsoleError) as e:
                await a.goal(1e6, 0, 0)
            return plan, s, states, e.value

    _plan, s, states, err = run_async(main())
    assert s.distance_to(0.3, 0.0) <= 0.25 and len(states) == 3 and err.status == 422


# The client's field names against the served OpenAPI ----------------------------------------------------------
def _resolve(spec, schema):
    while isinstance(schema, dict) and "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        schema = spec["components"]["schemas"][name]
    return schema


def _props(spec, schema, is_list):
    schema = _resolve(spec, schema)
    if is_list:
        if schema.get("type") != "array":
            return None
        schema = _resolve(spec, schema.get("items", {}))
    return schema.get("properties")


def test_client_field_names_match_the_served_api(console):
    """Every route the client reads is served; where the route declares a response model (`response_model=` from
    console.api_models) its properties must be the model's fields; where it does not yet, the live answer's keys
    must be exactly the model's fields (no field the client does not know, none it expects that is missing)."""
    _svc, c, _base = console
    spec = c._http.get("/openapi.json").json()
    live = {("get", "/api/state"): c._http.get("/api/state").json(),
            ("get", "/api/tugs"): c._http.get("/api/tugs").json(),
            ("get", "/api/command"): c._http.get("/api/command").json(),
            ("get", "/api/tugs/{tug_id}"): c._http.get("/api/tugs/1").json(),
            ("get", "/api/route"): c._http.get("/api/route").json(),
            ("get", "/api/viewer"): c._http.get("/api/viewer").json(),
            ("get", "/api/capability"): c._http.get("/api/capability").json(),
            ("get", "/api/capability/current"): c._http.get("/api/capability/current").json(),
            ("get", "/api/placement"): c._http.get("/api/placement").json(),
            ("get", "/api/regrasp"): c._http.get("/api/regrasp").json(),
            ("get", "/api/recordings"): c._http.get("/api/recordings").json(),
            ("get", "/api/session"): c._http.get("/api/session").json(),
            ("get", "/api/replay"): c._http.get("/api/replay").json(),
            ("post", "/api/goal"): c._http.post("/api/goal", json={"x": 0.1, "y": 0, "psi_deg": 0}).json(),
            ("post", "/api/hold"): c._http.post("/api/hold").json(),
            ("post", "/api/estop"): c._http.post("/api/estop").json(),
            ("post", "/api/estop/reset"): c._http.post("/api/estop/reset").json(),
            ("post", "/api/command/take"): c._http.post("/api/command/take").json()}
    live[("get", "/api/plan")] = c._http.get("/api/plan").json()   # after the goal: a plan with its path
    checked = 0
    for (method, path), (model, is_list) in ROUTE_MODELS.items():
        op = spec["paths"].get(path, {}).get(method)
        assert op is not None, f"{method.upper()} {path} is not in /openapi.json"
        fields = set(model.model_fields)
        schema = op.get("responses", {}).get("200", {}).get("content", {}).get("application/json", {}).get("schema")
        props = _props(spec, schema or {}, is_list)
        if props:                                          # the route declares the model
            assert set(props) == fields, f"{path}: OpenAPI {sorted(set(props) ^ fields)} differ from {model.__name__}"
            checked += 1
        if (method, path) in live:
            body = live[(method, path)]
            items = body if is_list else [body]
            assert not is_list or items, f"{path}: empty list, nothing to compare"
            for item in items:
                keys = set(item)
                required = {n for n, f in model.model_fields.items() if f.is_required()}
                assert required <= keys, f"{path}: {model.__name__} expects {sorted(required - keys)}"
                extra = keys - fields
                assert not extra, f"{path}: the API answers {sorted(extra)}, unknown to {model.__name__}"
                model.model_validate(item)
            checked += 1
    # nested models of the state, field by field
    st = live[("get", "/api/state")]
    for key, sub in (("closure", "Closure"), ("loop", "LoopStats"), ("watchdog", "Watchdog"), ("gains", "Gains"),
                     ("command", "CommandInfo")):
        from console.api import models as api_models
        m = getattr(api_models, sub)
        assert set(st[key]) <= set(m.model_fields), f"state.{key}: {sorted(set(st[key]) - set(m.model_fields))}"
    assert checked >= len(ROUTE_MODELS) - 2   # arm/disarm are live-only: schema-checked once declared
