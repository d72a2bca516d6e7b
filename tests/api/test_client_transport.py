"""console.client.transport (the sync client's HTTP/1.1 on http.client) against a real HTTP/1.1 server on
loopback (the standard library's, in a thread): keep-alive, a connection the server closed while idle, the
stream, errors. The client against the console itself: tests/api/test_client.py, test_ctl.py."""

from __future__ import annotations

import json
import socket
import ssl
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from console.client.transport import HTTP, TransportError, _readable, tls_context

pytestmark = pytest.mark.unit


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"   # keep-alive unless told otherwise
    # An answer's headers and body go out in two writes: with Nagle's algorithm the body waited for the client's
    # delayed ACK of the headers, 40 ms per request (uvicorn, like the client, sets TCP_NODELAY).
    disable_nagle_algorithm = True

    def log_message(self, *a):
        pass

    def _answer(self):
        srv = self.server
        n = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(n) if n else b""
        srv.seen.append({"method": self.command, "path": self.path, "peer": self.client_address[1],
                         "headers": {k.lower(): v for k, v in self.headers.items()}, "body": body.decode()})
        if self.path.startswith("/stream"):
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Transfer-Encoding", "chunked")
            self.end_headers()
            for i in range(3):
                chunk = f"data: {json.dumps({'i': i})}\r\n\r\n".encode()
                self.wfile.write(b"%x\r\n%s\r\n" % (len(chunk), chunk))
                self.wfile.flush()
            if "stall" in self.path:
                time.sleep(2.0)
            self.wfile.write(b"0\r\n\r\n")
            self.close_connection = True
            return
        out = json.dumps({"ok": True, "n": len(srv.seen)}).encode()
        self.send_response(404 if "/missing" in self.path else 200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(out)))
        if self.path.startswith("/close"):
            self.send_header("Connection", "close")
        self.end_headers()
        self.wfile.write(out)
        self.wfile.flush()
        if self.path.startswith("/drop"):   # closed after the answer without saying so (an idle timeout)
            self.close_connection = True

    do_GET = do_POST = do_DELETE = _answer


@pytest.fixture
def server():
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    srv.daemon_threads = True
    srv.seen = []
    th = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    th.start()
    try:
        yield srv
    finally:
        srv.shutdown()
        srv.server_close()
        th.join(10)


def _http(srv, prefix="", **kw):
    return HTTP(f"http://127.0.0.1:{srv.server_address[1]}{prefix}",
                headers={"Accept": "application/json", "Authorization": "Bearer T"}, timeout=5.0, **kw)


def test_json_params_headers_and_the_path_prefix(server):
    h = _http(server, "/console/")
    r = h.post("/api/goal", json={"x": 1.5, "name": "tow"}, params={"force": "true", "hz": 2.5},
               headers={"Authorization": "Bearer C"})
    assert r.status_code == 200 and r.json() == {"ok": True, "n": 1}
    s = server.seen[0]
    assert s["method"] == "POST" and s["path"] == "/console/api/goal?force=true&hz=2.5"
    assert json.loads(s["body"]) == {"x": 1.5, "name": "tow"} and s["headers"]["content-type"] == "application/json"
    assert s["headers"]["authorization"] == "Bearer C" and s["headers"]["accept"] == "application/json"
    assert s["headers"]["host"] == f"127.0.0.1:{server.server_address[1]}"
    h.post("/api/hold")                       # no body: an explicit empty one
    assert server.seen[1]["headers"]["content-length"] == "0" and server.seen[1]["body"] == ""
    assert server.seen[1]["headers"]["authorization"] == "Bearer T"
    r = h.delete("/missing")
    assert r.status_code == 404 and r.reason_phrase == "Not Found" and r.headers.get("CONTENT-TYPE") == "application/json"
    h.close()


def test_one_connection_kept_alive_and_reopened_once_the_server_closed_it(server):
    h = _http(server)
    for _ in range(3):
        assert h.get("/a").status_code == 200
    peers = [s["peer"] for s in server.seen]
    assert len(set(peers)) == 1, peers                       # one kept-alive connection
    h.get("/drop")                                           # the server closes it after answering
    # The close reaches the client's socket (its end of file) before the next request is sent: poll for it.
    sock = h._conn.sock
    deadline = time.monotonic() + 10
    while not _readable(sock) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert h.get("/b").status_code == 200                    # a new connection, no error, nothing sent twice
    assert [s["path"] for s in server.seen] == ["/a", "/a", "/a", "/drop", "/b"]
    assert server.seen[-1]["peer"] != peers[0]
    assert h.get("/close").status_code == 200                # Connection: close
    assert h._conn.sock is None
    assert h.get("/c").json()["n"] == 7
    h.close()


def test_threads_sharing_a_client_take_turns(server):
    h = _http(server)
    answers, errors = [], []

    def worker(k):
        try:
            for i in range(25):
                answers.append(h.post(f"/t{k}", json={"i": i}).status_code)
        except Exception as e:   # any failure is the finding
            errors.append(e)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors and answers == [200] * 100
    assert len(server.seen) == 100 and len({s["peer"] for s in server.seen}) == 1   # one connection, in turns
    h.close()


def test_stream_lines_and_its_read_timeout(server):
    h = _http(server)
    with h.stream("GET", "/stream", read_timeout=5.0, headers={"Accept": "text/event-stream"}) as r:
        assert r.status_code == 200
        lines = list(r.iter_lines())
    assert lines == ['data: {"i": 0}', "", 'data: {"i": 1}', "", 'data: {"i": 2}', ""]
    assert server.seen[0]["headers"]["accept"] == "text/event-stream"
    with h.stream("GET", "/stream-stall", read_timeout=0.3) as r, pytest.raises(TransportError) as e:
        list(r.iter_lines())
    assert isinstance(e.value.cause, TimeoutError)
    h.close()


def test_unreachable_is_a_transport_error_with_its_cause():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                                # a port nobody listens on
    h = HTTP(f"http://127.0.0.1:{port}", headers={}, timeout=5.0)
    with pytest.raises(TransportError) as e:
        h.get("/api/state")
    assert isinstance(e.value.cause, ConnectionRefusedError) and "ConnectionRefusedError" in str(e.value)
    with pytest.raises(TransportError), h.stream("GET", "/api/stream", read_timeout=1.0):
        pass
    with pytest.raises(ValueError, match="http://HOST"):
        HTTP("ftp://127.0.0.1", headers={}, timeout=1.0)


def test_tls_context(monkeypatch, tmp_path):
    """As httpx's default: $SSL_CERT_FILE, else $SSL_CERT_DIR, else certifi."""
    monkeypatch.delenv("SSL_CERT_FILE", raising=False)
    monkeypatch.delenv("SSL_CERT_DIR", raising=False)
    assert tls_context("http://127.0.0.1:8000") is None      # plain http: no TLS at all
    ctx = tls_context("HTTPS://console.example:8443")
    assert ctx is not None and ctx.verify_mode == ssl.CERT_REQUIRED and ctx.check_hostname
    import certifi

    assert len(ctx.get_ca_certs()) > 50                       # certifi's CAs, as httpx trusts by default
    one = tmp_path / "one.pem"
    pem = Path(certifi.where()).read_text()
    one.write_text(pem[:pem.index("-----END CERTIFICATE-----") + 26])
    monkeypatch.setenv("SSL_CERT_DIR", str(tmp_path))           # a directory: its certificates load when used
    assert tls_context("https://x").get_ca_certs() == []
    monkeypatch.setenv("SSL_CERT_FILE", str(one))             # the file first
    assert len(tls_context("https://x").get_ca_certs()) == 1
