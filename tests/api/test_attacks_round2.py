"""Issue 18 items 1-5a, row by row, against the real `tugswarm serve` process: cross-site forms (from
http://127.0.0.1/ with no port, and from another port) in Debian's chromium, a replayed session cookie, the
starved rate bucket, station impersonation, recording deletion by a station not in command, brute force, and
TLS. Each test checks the mission afterwards: a refusal that still changed something fails."""

from __future__ import annotations

import errno
import functools
import http.server
import re
import shutil
import ssl
import subprocess
import threading
from pathlib import Path

import httpx
import pytest
import serverutil
from serverutil import TOKEN, page_server
from stationutil import dashboard_session, sign_in, station_client, station_headers

wait_until = functools.partial(serverutil.wait_until, timeout=15.0, interval=0.05)


def _state(s) -> dict:
    return httpx.get(s.base + "/api/state", timeout=5).json()     # anonymous loopback read (never throttled)


# -- 1. Cross-site forms in chromium ---------------------------------------------------------------------------

def _port80_server(html: str) -> http.server.ThreadingHTTPServer:
    """A page at http://127.0.0.1/ (the scheme's default port: its Origin has no port). Port 80 may be busy for a
    moment (another test on this machine): wait for it, never skip."""
    box: dict = {}

    def bind():
        try:
            box["srv"] = page_server(80, html)
            return True
        except OSError as e:
            if e.errno in (errno.EACCES, errno.EPERM):
                pytest.fail("binding 127.0.0.1:80 needs root or CAP_NET_BIND_SERVICE (the test runs as root here)")
            return False

    wait_until(bind, timeout=60.0, interval=0.5, what="127.0.0.1:80 free for the hostile page")
    return box["srv"]


def _form(port: int, path: str, enctype: str = "application/x-www-form-urlencoded") -> str:
    # A classic CSRF: a form auto-submitted on load (a navigation: no CORS, the SameSite=Strict cookie goes with
    # it because the page is on the same site, 127.0.0.1).
    return (f'<!doctype html><form method="POST" enctype="{enctype}" action="http://127.0.0.1:{port}{path}">'
            f'<input name="{{&quot;x&quot;: 9, &quot;y&quot;: 9, &quot;z&quot;: &quot;" value="&quot;}}"></form>'
            f"<script>document.forms[0].submit()</script>")


@pytest.mark.browser
def test_cross_site_forms_from_port_80_and_another_port_in_chromium(serve, chromium):
    s = serve()
    s.wait_ready()
    assert s.client.post("/api/estop").status_code == 200        # latched by the shared station (token)
    ctx = chromium.new_context()
    evil80 = other = None
    try:
        page = ctx.new_page()
        page.goto(s.base + "/")
        page.wait_for_selector("#conn.ok", timeout=15000)
        page.fill("#token", TOKEN)
        page.fill("#station-name", "bridge")
        page.click("#signin button[type=submit]")
        page.wait_for_selector("#signin-state.yes", timeout=20000)
        assert page.inner_text("#signin-state").endswith("bridge")
        assert "bridge" in httpx.get(s.base + "/api/session", cookies={
            "tugswarm_session": {c["name"]: c for c in ctx.cookies()}["tugswarm_session"]["value"]}).text

        evil80 = _port80_server(_form(s.port, "/api/estop/reset"))
        other = page_server(0, _form(s.port, "/api/estop/reset"))
        other_plain = page_server(0, _form(s.port, "/api/goal", enctype="text/plain"))
        try:
            for url in ("http://127.0.0.1/", f"http://127.0.0.1:{other.server_address[1]}/",
                        f"http://127.0.0.1:{other_plain.server_address[1]}/"):
                attack = ctx.new_page()
                seen: list = []
                attack.on("request", lambda r, seen=seen: seen.append((r.url, r.headers.get("origin"))))
                attack.goto(url)
                attack.wait_for_url(re.compile(rf"http://127\.0\.0\.1:{s.port}/api/"), timeout=15000)
                attack.wait_for_load_state()
                body = attack.inner_text("body")
                # The attack was real: the form reached the console with the operator's session cookie (these
                # refusals are the cookie path's: without the cookie it would be a 401 asking for a credential).
                assert "cross-origin request refused" in body or "anti-CSRF" in body, (url, body)
                hit = [x for x in seen if f":{s.port}/api/" in x[0]]
                assert hit and hit[0][1] == url.rstrip("/"), (url, seen)    # the Origin chromium sent
                attack.close()
                st = _state(s)
                assert st["estop"] is True and st["goal"] is None, (url, st["estop"], st["goal"])
        finally:
            other_plain.shutdown()
            other_plain.server_close()
        # The console's own dashboard still commands (the checks are not vacuous): its reset works.
        page.bring_to_front()
        page.click("#estop-reset")
        wait_until(lambda: not _state(s)["estop"], what="the dashboard's own e-stop reset")
        st = _state(s)
        assert st["command"]["station"] == "bridge" and st["mode"] == "hold"
    finally:
        ctx.close()
        for srv in (evil80, other):
            if srv is not None:
                srv.shutdown()
                srv.server_close()


@pytest.mark.process
def test_viewer_upgrade_refuses_an_origin_without_the_console_port(serve):
    """The viewer's websocket gets the same Origin rule: http://127.0.0.1 (port 80) and another port are not the
    console on its port, whatever the credential; the console's own origin is accepted."""
    from viserclient import ViserTestClient

    s = serve(viewer=True)
    s.wait_ready()
    ws = f"ws://127.0.0.1:{s.port}/viewer"
    clients = []
    try:
        for origin in ("http://127.0.0.1", "http://localhost", f"http://127.0.0.1:{s.port + 1}",
                       f"https://127.0.0.1:{s.port}"):
            c = ViserTestClient(ws, origin=origin, headers={"Authorization": f"Bearer {TOKEN}"})
            clients.append(c)
            assert c.connected.wait(20) and c.error is not None, origin
        ok = ViserTestClient(ws, origin=s.base, headers={"Authorization": f"Bearer {TOKEN}"}).wait_connected()
        clients.append(ok)
        assert ok.error is None
    finally:
        for c in clients:
            c.close()


# -- 2. A replayed cookie ----------------------------------------------------------------------------------------

@pytest.mark.process
def test_replayed_cookie_without_anti_csrf_token_commands_nothing(serve):
    s = serve()
    s.wait_ready()
    jar, csrf, station = dashboard_session(s.base)
    assert s.client.post("/api/estop").status_code == 200
    with httpx.Client(base_url=s.base, cookies=jar, timeout=5) as c:
        # What a listener on another port received (cookies are not port-scoped), replayed with curl.
        assert c.get("/api/session").json() == {"ok": True, "station": station}   # no anti-CSRF token in it
        for headers in ({}, {"Origin": s.base}, {"X-Tugswarm-CSRF": "guess"},
                        {"X-Tugswarm-CSRF": csrf, "Origin": "http://127.0.0.1"},        # default port 80
                        {"X-Tugswarm-CSRF": csrf, "Origin": "http://localhost"},
                        {"X-Tugswarm-CSRF": csrf, "Origin": f"https://127.0.0.1:{s.port}"}):  # another scheme
            for path in ("/api/estop/reset", "/api/command/take", "/api/hold", "/api/sim/reset"):
                r = c.post(path, headers=headers)
                assert r.status_code == 403, (path, headers, r.text)
        assert _state(s)["estop"] is True and _state(s)["command"]["station"] is None
        # With the session's token (what only the console's own page holds), the same cookie commands.
        r = c.post("/api/estop/reset", headers={"X-Tugswarm-CSRF": csrf, "Origin": s.base})
        assert r.status_code == 200, r.text
    assert _state(s)["estop"] is False and _state(s)["command"]["station"] == station
    # No credential in a URL: the stream refuses ?token= with the reason.
    r = httpx.get(s.base + "/api/stream", params={"token": TOKEN}, timeout=5)
    assert r.status_code == 400 and "no credential in a URL" in r.json()["error"]


@pytest.mark.process
def test_replayed_cookie_opens_the_viewer_as_a_watcher_at_most(serve):
    """The viewer's websocket cannot carry the anti-CSRF header, so a cookie replayed with curl (any Origin
    forged, the console's own included) must not open it as the station: only a one-time viewer pass that the
    dashboard asks for with its anti-CSRF token does, once."""
    from viserclient import ViserTestClient

    s = serve(viewer=True)
    s.wait_ready()
    jar, csrf, station = dashboard_session(s.base)
    cookie = f"tugswarm_session={jar['tugswarm_session']}"
    ws = s.base.replace("http://", "ws://") + "/viewer"
    clients = []

    def open_viewer(cookies: str) -> ViserTestClient:
        c = ViserTestClient(ws, origin=s.base, headers={"Cookie": cookies}).wait_connected()
        clients.append(c)
        # Its own view's first frame: drawn after its controls, in the same per-client stream.
        c.wait_for("FrameMessage", lambda m: m.get("name") == "/barge")
        c.gui_uuid("camera follows barge")
        return c

    try:
        # The replayed cookie: the console's own Origin forged, no pass -> a watcher without any control.
        w = open_viewer(cookie)
        assert "E-stop reset" not in w.labels() and not w.find("TransformControlsMessage")
        # A pass needs the anti-CSRF token, like every mutating cookie request.
        with httpx.Client(base_url=s.base, cookies=jar, timeout=5) as c:
            assert c.post("/api/viewer/pass", headers={"Origin": s.base}).status_code == 403
            r = c.post("/api/viewer/pass", headers={"X-Tugswarm-CSRF": csrf, "Origin": s.base})
            assert r.status_code == 200 and r.json()["station"] == station, r.text
            set_cookie = r.headers["set-cookie"]
            assert "Path=/viewer" in set_cookie and "HttpOnly" in set_cookie and "SameSite=strict" in set_cookie
            p = r.cookies["tugswarm_viewer"]
            # A pass belongs to its session: beside another session's cookie it is nothing.
            jar2, _, _ = dashboard_session(s.base)
            other = open_viewer(f"tugswarm_session={jar2['tugswarm_session']}; tugswarm_viewer={p}")
            assert "E-stop reset" not in other.labels()
            # One try per pass, even a wrong one: a new pass for the station's own viewer.
            p = c.post("/api/viewer/pass", headers={"X-Tugswarm-CSRF": csrf}).cookies["tugswarm_viewer"]
        op = open_viewer(f"{cookie}; tugswarm_viewer={p}")
        op.gui_uuid("E-stop reset")          # the station's controls: the pass made it the station
        again = open_viewer(f"{cookie}; tugswarm_viewer={p}")   # the same pass replayed: used up
        assert "E-stop reset" not in again.labels()
        # A bearer client needs no pass (and gets none).
        r = httpx.post(s.base + "/api/viewer/pass", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=5)
        assert r.status_code == 400 and "bearer client" in r.json()["error"], r.text
    finally:
        for c in clients:
            c.close()


# -- 3. Stations are identities ----------------------------------------------------------------------------------

@pytest.mark.process
def test_station_impersonation_is_refused(serve):
    s = serve()
    s.wait_ready()
    cmd = station_client(s.base, "cmd")
    try:
        assert cmd.post("/api/command/take").json()["station"] == "cmd"
        assert cmd.post("/api/goal", json={"x": 2.0, "y": 0.0}).status_code == 200
        before = _state(s)
        # The old way of naming a station: the token and a header. Refused, never acted on as "cmd".
        forged = {"Authorization": f"Bearer {TOKEN}", "X-Tugswarm-Station": "cmd"}
        for method, path, body in (("POST", "/api/goal", {"x": 9.0, "y": 9.0}), ("POST", "/api/hold", None),
                                   ("POST", "/api/estop/reset", None), ("GET", "/api/command", None)):
            r = httpx.request(method, s.base + path, json=body, headers=forged, timeout=5)
            assert r.status_code == 403 and "credential" in r.json()["error"], (path, r.text)
        # Another station's credential naming "cmd": refused too.
        wing = station_headers(s.base, "wing")
        r = httpx.post(s.base + "/api/goal", json={"x": 9.0, "y": 9.0}, headers=wing | {"X-Tugswarm-Station": "cmd"})
        assert r.status_code == 403 and "not this credential's station (wing)" in r.json()["error"], r.text
        # Its own credential: 409 (cmd is in command), with the real holder named.
        r = httpx.post(s.base + "/api/goal", json={"x": 9.0, "y": 9.0}, headers=wing)
        assert r.status_code == 409 and "station cmd is in command" in r.json()["error"], r.text
        after = _state(s)
        assert after["goal"] == before["goal"] and after["command"]["station"] == "cmd"
        assert not any("wing" in e["message"] and e["kind"] == "command" for e in after["events"])
        # A live station's name cannot be signed in a second time; "api" is the token's shared station.
        r = sign_in(s.base, "cmd")
        assert r.status_code == 409 and "station 'cmd' is signed in" in r.json()["error"], r.text
        assert sign_in(s.base, "api").status_code == 409
        r = sign_in(s.base, "bad name!")
        assert r.status_code == 422 and "station" in r.json()["error"]
        # The bearer token alone is the shared station "api" (curl keeps working).
        assert s.client.get("/api/command").json()["you"] == "api"
        # Events, alarms and acks carry the real station.
        assert cmd.post("/api/estop").status_code == 200
        wait_until(lambda: _state(s)["alarms"], what="the e-stop alarm")
        ack = cmd.post("/api/alarms/ack", json={"all": True}).json()
        assert ack["station"] == "cmd" and ack["acknowledged"], ack
        ev = _state(s)["events"]
        assert any(e["kind"] == "command" and "cmd" in e["message"] for e in ev)
        assert any("acknowledged by cmd" in e["message"] for e in ev)
        # Signed out, the name is free again (and the ended credential is refused).
        assert cmd.delete("/api/session").json()["ended"] == "cmd"
        assert cmd.post("/api/hold").status_code == 401
        assert sign_in(s.base, "cmd").status_code == 200
    finally:
        cmd.close()


# -- 4. Fair rates --------------------------------------------------------------------------------------------

@pytest.mark.process
def test_starved_bucket_does_not_starve_the_station_in_command(serve):
    s = serve()
    s.wait_ready()
    with station_client(s.base, "cmd") as cmd, station_client(s.base, "noisy") as noisy:
        assert cmd.post("/api/command/take").status_code == 200
        stop = threading.Event()
        codes: list[int] = []

        def hammer():
            with httpx.Client(base_url=s.base, headers=dict(noisy.headers), timeout=5) as c:
                while not stop.is_set():
                    codes.append(c.post("/api/hold").status_code)

        threads = [threading.Thread(target=hammer, daemon=True) for _ in range(4)]
        for t in threads:
            t.start()
        try:
            wait_until(lambda: len(codes) >= 400, timeout=60.0, what="400 holds from the station not in command")
            mine = [cmd.post("/api/hold").status_code for _ in range(20)]
            estop = cmd.post("/api/estop").status_code
            reset = cmd.post("/api/estop/reset").status_code
        finally:
            stop.set()
            for t in threads:
                t.join(10)
        assert mine == [200] * 20, mine
        assert (estop, reset) == (200, 200)
        assert set(codes) == {409}, sorted(set(codes))     # refused for authority: no bucket charged
    # A station's own flood is limited by its own bucket (the rate limit still exists).
    with station_client(s.base, "cmd2") as c2:
        assert c2.post("/api/command/take").status_code == 200
        # Invalid gains are refused (422) after the bucket is charged, without waiting for a tick: fast.
        got: list[int] = []
        stop2 = threading.Event()

        def flood():
            with httpx.Client(base_url=s.base, headers=dict(c2.headers), timeout=5) as c:
                while not stop2.is_set():
                    got.append(c.post("/api/gains", json={"kp": "fast"}).status_code)
                    if 429 in got:
                        stop2.set()

        floods = [threading.Thread(target=flood, daemon=True) for _ in range(6)]
        for t in floods:
            t.start()
        try:
            wait_until(lambda: 429 in got, timeout=60.0, what="cmd2's own bucket running dry")
        finally:
            stop2.set()
            for t in floods:
                t.join(10)
        assert got[0] == 422 and set(got) == {422, 429}, sorted(set(got))
        assert c2.post("/api/estop").status_code == 200            # never limited
        assert c2.post("/api/estop/reset").status_code == 200      # nor its reset, by the one in command


@pytest.mark.process
def test_brute_force_is_throttled_counted_and_raises_an_alarm(serve):
    s = serve()
    s.wait_ready()
    issued = station_headers(s.base, "ops")
    codes = []
    for i in range(12):
        r = httpx.post(s.base + "/api/session", headers={"Authorization": f"Bearer wrong-{i:04d}-token"}, timeout=5)
        codes.append(r.status_code)
    assert codes[:11] == [401] * 11, codes          # 10 free, the 11th starts the back-off
    assert codes[11] == 429, codes
    r = httpx.post(s.base + "/api/hold", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=5)
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1, r.text   # even the token: not checked
    assert "failed sign-ins from 127.0.0.1" in r.json()["error"]
    # The e-stop is never throttled, and an issued credential keeps working.
    assert httpx.post(s.base + "/api/estop", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=5).status_code == 200
    assert httpx.get(s.base + "/api/session", headers=issued, timeout=5).json()["station"] == "ops"

    def alarm():
        al = httpx.get(s.base + "/api/alarms", timeout=5).json()
        return next((a for a in al["active"] if a["source"] == "security"), None)

    a = wait_until(alarm, what="the failed sign-ins alarm")
    m = re.fullmatch(r"(\d+) failed sign-ins from 127\.0\.0\.1 in 60 s", a["text"])
    assert m and int(m.group(1)) >= 12 and a["severity"] == "warning", a
    assert any("failed sign-ins" in e["message"] for e in _state(s)["events"])


# -- 5a. Recordings are part of the mission -----------------------------------------------------------------------

@pytest.mark.process
def test_recording_deletion_is_a_command_of_the_station_in_command(serve):
    s = serve()
    s.wait_ready()
    with station_client(s.base, "cmd") as cmd, station_client(s.base, "other") as other:
        assert cmd.post("/api/command/take").status_code == 200
        assert cmd.post("/api/sim/reset").status_code == 200      # the first recording ends, a new one starts

        def recs():
            return cmd.get("/api/recordings").json()

        wait_until(lambda: len(recs()) == 2, what="two recordings")
        old = next(r["name"] for r in recs() if not r["recording_now"])
        now = next(r["name"] for r in recs() if r["recording_now"])
        r = other.delete(f"/api/recordings/{old}")
        assert r.status_code == 409 and "station cmd is in command" in r.json()["error"], r.text
        assert (s.recordings / old).exists()
        r = cmd.delete(f"/api/recordings/{now}")
        assert r.status_code == 409 and "being recorded" in r.json()["error"]
        r = cmd.delete(f"/api/recordings/{old}")
        assert r.status_code == 200 and r.json()["station"] == "cmd", r.text
        assert not (s.recordings / old).exists()
        ev = _state(s)["events"]
        assert any(e["kind"] == "recording" and e["message"] == f"recording {old} deleted by cmd" for e in ev), ev


# -- 2. TLS -----------------------------------------------------------------------------------------------------

def _self_signed(tmp: Path) -> tuple[Path, Path]:
    cert, key = tmp / "cert.pem", tmp / "key.pem"
    try:
        import datetime

        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import NameOID
    except ImportError:
        openssl = shutil.which("openssl")
        assert openssl, "neither the cryptography package nor openssl is available to make a test certificate"
        subprocess.run([openssl, "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                        "-nodes", "-keyout", str(key), "-out", str(cert), "-days", "1", "-subj", "/CN=127.0.0.1",
                        "-addext", "subjectAltName=IP:127.0.0.1"], check=True, capture_output=True, timeout=60)
        return cert, key
    import ipaddress

    k = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "127.0.0.1")])
    now = datetime.datetime.now(datetime.UTC)
    c = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(k.public_key())
         .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
         .not_valid_after(now + datetime.timedelta(days=1))
         .add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), False)
         .sign(k, hashes.SHA256()))
    cert.write_bytes(c.public_bytes(serialization.Encoding.PEM))
    key.write_bytes(k.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                    serialization.NoEncryption()))
    return cert, key


@pytest.mark.process
def test_tls_serve_smoke(serve, tmp_path):
    cert, key = _self_signed(tmp_path)
    s = serve("--tls-cert", str(cert), "--tls-key", str(key))
    base = f"https://127.0.0.1:{s.port}"
    ctx = ssl.create_default_context(cafile=str(cert))

    def up():
        if s.proc.poll() is not None:
            pytest.fail(f"serve --tls-cert exited {s.proc.returncode}:\n{s.stderr()}")
        try:
            return httpx.get(base + "/api/state", verify=ctx, timeout=5).status_code == 200
        except httpx.TransportError:
            return False

    wait_until(up, timeout=40.0, what="the console over HTTPS")
    assert f"{base}/" in s.stdout()
    r = httpx.post(base + "/api/session", headers={"Authorization": f"Bearer {TOKEN}"}, verify=ctx, timeout=5)
    assert r.status_code == 200, r.text
    sc = r.headers["set-cookie"]
    assert sc.startswith("__Host-tugswarm_session=") and "secure" in sc.lower() and "path=/" in sc.lower(), sc
    csrf = r.json()["csrf"]
    jar = {"__Host-tugswarm_session": r.cookies["__Host-tugswarm_session"]}
    with httpx.Client(base_url=base, cookies=jar, verify=ctx, timeout=5) as c:
        assert c.post("/api/hold", headers={"Origin": base}).status_code == 403                     # no token
        assert c.post("/api/hold", headers={"Origin": f"http://127.0.0.1:{s.port}",
                                            "X-Tugswarm-CSRF": csrf}).status_code == 403           # http origin
        r = c.post("/api/hold", headers={"Origin": base, "X-Tugswarm-CSRF": csrf})
        assert r.status_code == 200, r.text
    with pytest.raises(httpx.TransportError):         # plain HTTP is not served on the TLS port
        httpx.get(f"http://127.0.0.1:{s.port}/api/state", timeout=5).raise_for_status()
    # The sync client (http.client): it verifies the console's certificate ($SSL_CERT_FILE here, else
    # $SSL_CERT_DIR, else certifi's CAs; none of those has this self-signed one: it fails closed).
    from console.client import Console, ConsoleError

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SSL_CERT_FILE", str(cert))
        with Console(base, token=TOKEN, station="tls") as k:
            assert k.session().station == "tls" and k.state().plant == "sim"
        mp.delenv("SSL_CERT_FILE")
        mp.delenv("SSL_CERT_DIR", raising=False)
        with pytest.raises(ConsoleError) as e:
            Console(base, token=TOKEN, timeout=5).state()
        assert e.value.kind == "unreachable" and "CERTIFICATE_VERIFY_FAILED" in e.value.error, e.value.error


@pytest.mark.process
def test_allow_remote_without_tls_warns_loudly_and_half_a_tls_pair_is_refused(serve, tmp_path):
    s = serve("--host", "0.0.0.0", "--allow-remote")
    wait_until(lambda: "WITHOUT TLS" in s.stderr() or s.proc.poll() is not None, timeout=40.0,
               what="the clear-text warning")
    assert "cross the network in clear text" in s.stderr() and s.proc.poll() is None, s.stderr()
    cert, _ = _self_signed(tmp_path)
    bad = serve("--tls-cert", str(cert))
    assert bad.wait(30) == 2
    assert "--tls-cert and --tls-key go together" in bad.stderr()
