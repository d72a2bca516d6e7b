"""Issue 22 item 5: a shift that ends and starts cleanly. `serve` stopped by SIGTERM with a dashboard open starts
again on the same port at once: the port check binds with SO_REUSEADDR (as uvicorn does), so the connections the
old server closed (TIME_WAIT on its side) do not make the port look busy for a minute."""

import signal
import socket
import time

import pytest
from serverutil import Serve

from console.server import ServeError, check_port_free, free_port

pytestmark = pytest.mark.browser


def _time_wait(port: int) -> int:
    """Sockets on local port `port` in TIME_WAIT (state 06 of /proc/net/tcp)."""
    n = 0
    with open("/proc/net/tcp") as f:
        for line in f.readlines()[1:]:
            local, st = line.split()[1], line.split()[3]
            n += int(local.rsplit(":", 1)[1], 16) == port and st == "06"
    return n


def test_restart_on_the_same_port_within_2s_of_sigterm_with_a_page_open(tmp_path, page):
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
        first.proc.send_signal(signal.SIGTERM)
        t_term = time.monotonic()
        assert first.wait(15) == 0, first.stderr()
        # The old server's side of the page's connections: TIME_WAIT on this port (what broke the restart).
        assert _time_wait(port), open("/proc/net/tcp").read()[:3000] + f" {port:X} no connection in TIME_WAIT on the port: the test would prove nothing"
        second = Serve(tmp_path / "b", port=port)
        t_start = time.monotonic()
        try:
            assert t_start - t_term < 2.0
            second.wait_ready(60)                                 # it bound the port: no "not available"
            assert "not available" not in second.stderr()
            page.wait_for_selector("#conn.ok", timeout=20000)      # the open page is live again by itself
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
        with pytest.raises(ServeError, match="api port .* is not available"):
            check_port_free("127.0.0.1", s.getsockname()[1], "api")
    finally:
        s.close()
