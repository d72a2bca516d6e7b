"""Station identities, Origin default ports and the sign-in throttle, in-process (fake clocks): the rules the
real-process tests in test_attacks_round2.py rely on, at their edges."""

from __future__ import annotations

import pytest
from starlette.requests import HTTPConnection

from console.client.config import kept_token_path
from console.door.auth import Auth, NameTaken
from console.door.throttle import SignInThrottle
from console.door.tokenstore import token_path

pytestmark = pytest.mark.unit


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def conn(headers: dict[str, str], port: int = 8000) -> HTTPConnection:
    return HTTPConnection({"type": "http", "headers": [(k.lower().encode(), v.encode()) for k, v in headers.items()],
                           "server": ("127.0.0.1", port), "client": ("127.0.0.1", 5555), "path": "/api/hold"})


def test_names_are_held_while_the_station_lives():
    clk = Clock()
    a = Auth("tok-0123456789", clock=clk, idle_s=900.0)
    s = a.new_session("bridge")
    assert s.station == "bridge" and s.csrf and s.sid and not s.credential
    with pytest.raises(NameTaken, match="'bridge' is signed in"):
        a.new_session("bridge", credential=True)
    with pytest.raises(NameTaken, match="shared station"):
        a.new_session("api")
    with pytest.raises(ValueError, match="1 to 32"):
        a.new_session("x" * 33)
    # The same browser signing in again (its own cookie) may keep its name; the old session ends.
    s2 = a.new_session("bridge", replacing=s.sid)
    assert a.session(s.sid) is None and a.session(s2.sid) is not None
    # Idle beyond idle_s: ended, the name is free.
    clk.t += 901.0
    assert a.session(s2.sid) is None
    c = a.new_session("bridge", credential=True)
    assert c.credential.startswith("tsc_") and not c.sid
    assert a.station_of(conn({"Authorization": f"Bearer {c.credential}"})) == "bridge"
    assert a.station_of(conn({"Authorization": "Bearer tok-0123456789"})) == "api"
    # The header must name the credential's own station.
    assert a.station_problem(conn({"Authorization": f"Bearer {c.credential}", "X-Tugswarm-Station": "bridge"})) is None
    assert "without a credential" in a.station_problem(conn({"X-Tugswarm-Station": "bridge"}))
    assert "not this credential's station (api)" in a.station_problem(
        conn({"Authorization": "Bearer tok-0123456789", "X-Tugswarm-Station": "bridge"}))


def test_origin_without_a_port_is_the_scheme_default():
    a = Auth("tok-0123456789", ports={8000})
    ok = lambda o: a.origin_ok(conn({"Origin": o}))   # noqa: E731
    assert ok("http://127.0.0.1:8000") and ok("http://localhost:8000") and ok("http://[::1]:8000")
    for bad in ("http://127.0.0.1", "http://localhost", "https://127.0.0.1:8000", "http://127.0.0.1:8001",
                "http://evil.example:8000", "null", "http://127.0.0.1:80x"):
        assert not ok(bad), bad
    on80 = Auth("tok-0123456789", ports={80})
    assert on80.origin_ok(conn({"Origin": "http://127.0.0.1"}, port=80))        # it does serve port 80
    tls = Auth("tok-0123456789", ports={443}, tls=True)
    assert tls.origin_ok(conn({"Origin": "https://127.0.0.1"}, port=443))
    assert not tls.origin_ok(conn({"Origin": "http://127.0.0.1:443"}, port=443))
    # No known ports (an in-process app): the port the request arrived on.
    bare = Auth("tok-0123456789")
    assert bare.origin_ok(conn({"Origin": "http://127.0.0.1:9100"}, port=9100))
    assert not bare.origin_ok(conn({"Origin": "http://127.0.0.1"}, port=9100))


def test_throttle_backs_off_exponentially_and_holds_the_alarm_for_the_window():
    clk = Clock()
    th = SignInThrottle(clock=clk)
    for _ in range(10):
        th.failed("10.0.0.9")
    assert th.retry_after("10.0.0.9") == 0.0 and th.conditions() == ()
    th.failed("10.0.0.9")
    assert th.retry_after("10.0.0.9") == pytest.approx(2.0)
    th.failed("10.0.0.9")
    assert th.retry_after("10.0.0.9") == pytest.approx(4.0)
    (c,) = th.conditions()
    assert (c.key, c.severity, c.source, c.text) == ("signin:10.0.0.9", "warning", "security",
                                                     "12 failed sign-ins from 10.0.0.9 in 60 s")
    for _ in range(20):
        th.failed("10.0.0.9")
    assert th.retry_after("10.0.0.9") == pytest.approx(60.0)          # capped
    assert th.retry_after("10.0.0.8") == 0.0                          # per address
    clk.t += 61.0
    assert th.retry_after("10.0.0.9") == 0.0 and th.conditions() == () and th.count("10.0.0.9") == 0
    assert th.total == 32


@pytest.mark.parametrize("env", [{"XDG_CONFIG_HOME": "/x/cfg", "HOME": "/h"}, {"HOME": "/h"},
                                 {"XDG_CONFIG_HOME": "relative", "HOME": "/h"}])
def test_the_client_finds_the_token_where_serve_keeps_it(env, monkeypatch):
    for k in ("XDG_CONFIG_HOME", "HOME"):
        monkeypatch.delenv(k, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert kept_token_path() == token_path()


def test_stations_are_kept_across_a_restart_beside_the_same_token_only():
    clk, wall = Clock(), Clock()
    kept: list[dict] = []
    a = Auth("tok-0123456789", clock=clk, wall=wall, idle_s=900.0, on_change=kept.append)
    dash = a.new_session("bridge")
    api = a.new_session("tow", credential=True)
    old = a.new_session("idle")
    assert len(kept) == 3 and {r["station"] for r in kept[-1]["stations"]} == {"bridge", "tow", "idle"}
    assert "tok-0123456789" not in str(kept[-1])                   # the token itself is never kept
    clk.t += 600.0
    wall.t += 600.0
    a.session(dash.sid)                                            # bridge and tow used since; idle not
    a.station_of(conn({"Authorization": f"Bearer {api.credential}"}))
    a.keep()                                                       # (at shutdown)
    # The restart: a new process (its own monotonic clock), 400 s later on the wall clock.
    clk2, wall2 = Clock(), Clock()
    clk2.t, wall2.t = 5.0, wall.t + 400.0
    b = Auth("tok-0123456789", clock=clk2, wall=wall2, idle_s=900.0)
    assert b.restore(kept[-1]) == 2                                # "idle" was idle 1000 s: it ended
    assert b.stations() == ["bridge", "tow"]
    cookie = {"Cookie": f"tugswarm_session={dash.sid}"}
    assert b.station_of(conn(cookie)) == "bridge"
    assert b.csrf_ok(conn(cookie | {"X-Tugswarm-CSRF": dash.csrf}))
    assert not b.csrf_ok(conn(cookie | {"X-Tugswarm-CSRF": "guess"}))
    assert b.station_of(conn({"Authorization": f"Bearer {api.credential}"})) == "tow"
    assert b.station_of(conn({"Cookie": f"tugswarm_session={old.sid}"})) is None
    with pytest.raises(NameTaken):
        b.new_session("bridge")                                     # its name is still its own
    # Another token (serve --new-token): nothing is taken back; nor from a file that is not ours.
    c = Auth("another-token-987", clock=clk2, wall=wall2)
    assert c.restore(kept[-1]) == 0 and c.stations() == []
    assert c.restore({"stations": "nonsense"}) == 0 and c.restore(None) == 0


def test_what_the_tugs_answered_reads_as_one_line():
    from console.api.models import ArmResult
    r = ArmResult(tugs=[{"id": 1, "name": "tug-1", "result": "ACCEPTED"},
                        {"id": 2, "name": "bow", "result": "SKIPPED", "reason": "link LOST"}])
    assert r.text() == "tug 1 ACCEPTED, tug 2 (bow) SKIPPED (link LOST)"
    assert ArmResult(tugs=[]).text() == "no tug"
