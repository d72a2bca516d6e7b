"""The sync client's HTTP/1.1, on the standard library's http.client.

`tugswarm ctl` is a command a person types in a loop, and importing httpx with httpcore was a third of its
start-up against a running console (issue 19 item 9). `Console` needs little of it: one persistent connection
to one console, JSON in and out, and a line-by-line stream for the server-sent events. `AsyncConsole` keeps
httpx. No retries: a connection the console closed while idle (uvicorn closes them after 5 s) is noticed before
it is reused, as httpcore does, so a command is never sent twice.
"""

from __future__ import annotations

import http.client
import json as _json
import os
import select
import ssl
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any
from urllib.parse import urlencode, urlsplit

__all__ = ["HTTP", "Response", "TransportError", "tls_context"]


class TransportError(Exception):
    """The console could not be reached, or the connection failed before the whole answer came: `cause` is the
    error of the socket, TLS or HTTP layer."""

    def __init__(self, cause: BaseException) -> None:
        super().__init__(f"{type(cause).__name__}: {cause}")
        self.cause = cause


def tls_context(url: str) -> ssl.SSLContext | None:
    """https: verify the console's certificate as httpx does by default: against $SSL_CERT_FILE, else the
    directory $SSL_CERT_DIR, else certifi's CAs (certifi comes with httpx). Plain http: no TLS at all (None)."""
    if not url.lower().startswith("https:"):
        return None
    if os.environ.get("SSL_CERT_FILE"):
        return ssl.create_default_context(cafile=os.environ["SSL_CERT_FILE"])
    if os.environ.get("SSL_CERT_DIR"):
        return ssl.create_default_context(capath=os.environ["SSL_CERT_DIR"])
    import certifi

    return ssl.create_default_context(cafile=certifi.where())


class Response:
    """One answer: `status_code`, `reason_phrase`, `headers` (case-insensitive `get`), `content`, `text`,
    `json()`; a streamed one (`HTTP.stream`) reads its body with `iter_lines()` or `read()`."""

    def __init__(self, raw: http.client.HTTPResponse, content: bytes | None) -> None:
        self._raw = raw
        self.status_code = raw.status
        self.reason_phrase = raw.reason
        self.headers = raw.headers
        self._content = content

    @property
    def content(self) -> bytes:
        return self.read()

    @property
    def text(self) -> str:
        return self.read().decode("utf-8", errors="replace")

    def json(self) -> Any:
        return _json.loads(self.read())

    def read(self) -> bytes:
        if self._content is None:
            try:
                self._content = self._raw.read()
            except (OSError, http.client.HTTPException) as e:
                raise TransportError(e) from e
        return self._content

    def iter_lines(self) -> Iterator[str]:
        """The body's lines as they arrive, without their line ends."""
        try:
            while line := self._raw.readline():
                yield line.decode("utf-8", errors="replace").rstrip("\r\n")
        except (OSError, http.client.HTTPException) as e:
            raise TransportError(e) from e


def _readable(sock: Any) -> bool:
    """Something (or the end of file) is waiting on an idle socket; poll, not select: any descriptor number."""
    try:
        if hasattr(select, "poll"):
            p = select.poll()
            p.register(sock, select.POLLIN)
            return bool(p.poll(0))
        return bool(select.select([sock], [], [], 0)[0])
    except (OSError, ValueError):
        return True


class HTTP:
    """Requests to one console (`base_url`: scheme, host, port and an optional path prefix) with `headers` on
    each, over one kept-alive connection (threads sharing it take turns: one request and its answer at a time;
    a stream has its own); `timeout` (s) bounds the connect and every read; https is verified with `context`,
    by default `tls_context(base_url)`."""

    def __init__(self, base_url: str, *, headers: Mapping[str, str], timeout: float,
                 context: ssl.SSLContext | None = None) -> None:
        u = urlsplit(base_url)
        if u.scheme not in ("http", "https") or not u.hostname:
            raise ValueError(f"the console's URL must be http://HOST[:PORT] or https://..., got {base_url!r}")
        self._https = u.scheme == "https"
        self._host, self._port = u.hostname, u.port
        self._prefix = u.path.rstrip("/")
        self._headers = dict(headers)
        self.timeout = timeout
        self._context = context if context is not None or not self._https else tls_context(base_url)
        self._conn: http.client.HTTPConnection | None = None
        self._lock = threading.Lock()

    def _connect(self, timeout: float) -> http.client.HTTPConnection:
        if self._https:
            return http.client.HTTPSConnection(self._host, self._port, timeout=timeout, context=self._context)
        return http.client.HTTPConnection(self._host, self._port, timeout=timeout)

    def _kept(self) -> http.client.HTTPConnection:
        """The kept connection, opened anew if there is none or the console closed it while it was idle (an idle
        connection with something to read has had its end of file, or unasked bytes: either way not reusable)."""
        c = self._conn
        if c is not None and c.sock is not None and _readable(c.sock):
            c.close()
        if c is None:
            c = self._conn = self._connect(self.timeout)
        return c

    def _target(self, path: str, params: Mapping[str, Any] | None) -> str:
        q = f"?{urlencode(dict(params))}" if params else ""
        return f"{self._prefix}{path}{q}"

    def _send(self, c: http.client.HTTPConnection, method: str, path: str, headers: Mapping[str, str] | None,
              json: Any, params: Mapping[str, Any] | None) -> http.client.HTTPResponse:
        h = {**self._headers, **(headers or {})}
        body = None
        if json is not None:
            body = _json.dumps(json).encode()
            h["Content-Type"] = "application/json"
        c.request(method, self._target(path, params), body=body, headers=h)
        return c.getresponse()

    def request(self, method: str, path: str, *, headers: Mapping[str, str] | None = None, json: Any = None,
                params: Mapping[str, Any] | None = None) -> Response:
        with self._lock:
            c = self._kept()
            try:
                raw = self._send(c, method, path, headers, json, params)
                r = Response(raw, raw.read())
            except (OSError, http.client.HTTPException) as e:
                c.close()
                raise TransportError(e) from e
            if raw.will_close:
                c.close()
            return r

    def get(self, path: str, **kw: Any) -> Response:
        return self.request("GET", path, **kw)

    def post(self, path: str, **kw: Any) -> Response:
        return self.request("POST", path, **kw)

    def delete(self, path: str, **kw: Any) -> Response:
        return self.request("DELETE", path, **kw)

    @contextmanager
    def stream(self, method: str, path: str, *, read_timeout: float, headers: Mapping[str, str] | None = None,
               params: Mapping[str, Any] | None = None) -> Iterator[Response]:
        """An answer whose body is read as it comes (its own connection, closed at the end); `read_timeout` (s)
        bounds each wait for more of it."""
        c = self._connect(self.timeout)
        try:
            try:
                c.connect()
                assert c.sock is not None
                c.sock.settimeout(read_timeout)
                raw = self._send(c, method, path, headers, None, params)
            except (OSError, http.client.HTTPException) as e:
                raise TransportError(e) from e
            yield Response(raw, None)
        finally:
            c.close()

    def close(self) -> None:
        with self._lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None
