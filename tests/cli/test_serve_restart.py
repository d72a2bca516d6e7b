"""Issue 22 item 5: a shift that ends and starts cleanly. `serve` stopped by SIGTERM with a dashboard open starts
again on the same port at once: the port check binds with SO_REUSEADDR (as uvicorn does), so the connections the
old server closed (TIME_WAIT on its side) do not make the port look busy for a minute. The signed-in stations are
kept beside the token (sessions.json, 0600), so the open page is signed in again by itself, and can command."""

import signal
import socket

import pytest
from serverutil import TOKEN, Serve

from console.server import ServeError, check_port_free, free_port


def _time_wait(port: int) -> int:
    """Sockets on local port `port` in TIME_WAIT (state 06 of /proc/net/tcp)."""
    n = 0
    with open("/proc/net/tcp") as f:
        for line in f.readlines()[1:]:
            local, st = line.split()[1], line.split()[3]
            n += int(local.rsplit(":", 1)[1], 16) == port and st == "06"
    return n


@pytest.mark.browser
def test_restart_on_the_same_port_while_the_old_connections_are_in_time_wait_with_a_page_open(tmp_path, page):
    port = free_port()
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = Serve(tmp_path / "a", port=port)
    try:
        first.wait_ready()
        page.goto(first.base + "/")
        page.wait_for_selector("#conn.ok", timeout=15000)      # the stream (a connection the server will close)
        page.reload()                                          # and a few more, closed by the server at the end
        page.wait_for_selector("#conn.ok", timeout=15000)
        page.fill("#station-name", "bridge")
        page.fill("#token", TOKEN)
        page.click("#signin button[type=submit]")
        page.wait_for_selector("#signin-state.yes", timeout=20000)
        assert page.inner_text("#signin-state").endswith("bridge")
        # An idle keep-alive connection as a browser keeps them: the server closes it at shutdown, first.
        held = socket.create_connection(("127.0.0.1", port))
        held.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: keep-alive\r\n\r\n")
        first.proc.send_signal(signal.SIGTERM)
        assert first.wait(15) == 0, first.stderr()
        held.settimeout(5)
        while held.recv(65536):
            pass                                               # the server's FIN: it closed first
        held.close()
        kept = first.config_home / "tugswarm" / "sessions.json"
        assert kept.exists() and (kept.stat().st_mode & 0o777) == 0o600 and TOKEN not in kept.read_text()
        # The old server's side of the page's connections: TIME_WAIT on this port (what broke the restart; it
        # lasts 60 s, so what follows is a restart inside it however slow this machine is today).
        assert _time_wait(port), "no connection in TIME_WAIT on the port: the test would prove nothing"
        second = Serve(tmp_path / "b", port=port, config_home=first.config_home)
        try:
            second.wait_ready(60)                                 # it bound the port: no "not available"
            assert "not available" not in second.stderr()
            page.wait_for_selector("#conn.ok", timeout=20000)      # the open page is live again by itself
            # ... and signed in as the same station, without a reload or the token: its commands work.
            page.wait_for_function("document.querySelector('#signin-state').textContent.endsWith('bridge')",
                                   timeout=20000)
            assert "yes" in page.get_attribute("#signin-state", "class")
            page.click("#take-command")
            page.wait_for_function("() => fetch('/api/command').then(r => r.json())"
                                   ".then(j => j.station === 'bridge')", timeout=20000)
            assert second.client.get("/api/command").json()["station"] == "bridge"
        finally:
            second.close()
    finally:
        first.close()


@pytest.mark.unit
def test_a_port_someone_listens_on_is_still_refused():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    try:
        with pytest.raises(ServeError, match=r"api port .* is not available"):
            check_port_free("127.0.0.1", s.getsockname()[1], "api")
    finally:
        s.close()


@pytest.mark.unit
def test_a_port_in_time_wait_is_free():
    """The restart's case in-process: a server socket that closed its connection first leaves TIME_WAIT on its port;
    the port check (like uvicorn's bind) takes it anyway."""
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # as uvicorn's listening socket
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    port = srv.getsockname()[1]
    cli = socket.create_connection(("127.0.0.1", port))
    conn, _ = srv.accept()
    conn.close()                 # the server's side closes first: it goes to TIME_WAIT once the client closes
    assert cli.recv(1) == b""
    cli.close()
    srv.close()
    assert _time_wait(port), "no TIME_WAIT on the port"
    plain = socket.socket()
    with pytest.raises(OSError, match="Address already in use"):
        plain.bind(("127.0.0.1", port))          # what the old check did
    plain.close()
    check_port_free("127.0.0.1", port, "api")    # no ServeError
