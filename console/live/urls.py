"""Endpoint URLs (`udpin:`, `udpout:`, `serial:`, `pty:`, pymavlink's spelling; see console/live/wire.py): parsed,
checked (errors name the URL), and what is loopback."""

from __future__ import annotations

import ipaddress

KINDS = ("udpin", "udpout", "serial", "pty")
DEFAULT_BAUD = 57600
BAUDS = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
         1500000, 2000000)


class EndpointError(ValueError):
    pass


def parse_url(url: str) -> tuple[str, str, int]:
    """`udpin:HOST:PORT` / `udpout:HOST:PORT` (and `udp:` = udpin) -> (kind, host, port); `serial:PATH[:BAUD]`
    -> ("serial", path, baud); `pty:PATH` -> ("pty", path, 0). EndpointError (a ValueError) if not."""
    if not isinstance(url, str):
        raise EndpointError(f"expected a string like 'udpin:127.0.0.1:14550', got {url!r}")
    kind, _, rest = url.partition(":")
    if kind in ("serial", "pty"):
        return _parse_device(url, kind, rest)
    parts = url.split(":")
    if len(parts) != 3:
        raise EndpointError(f"{url!r}: expected KIND:HOST:PORT with KIND udpin or udpout "
                            f"(e.g. 'udpout:127.0.0.1:14551'), or serial:PATH:BAUD")
    kind, host, port_s = parts
    kind = {"udp": "udpin"}.get(kind, kind)
    if kind not in ("udpin", "udpout"):
        raise EndpointError(f"{url!r}: unsupported kind {parts[0]!r}; use udpin, udpout or serial")
    if not host:
        raise EndpointError(f"{url!r}: missing host")
    try:
        port = int(port_s)
    except ValueError:
        raise EndpointError(f"{url!r}: port must be a number, got {port_s!r}") from None
    if not 1 <= port <= 65535:
        raise EndpointError(f"{url!r}: port must be 1-65535, got {port}")
    return kind, host, port


def _parse_device(url: str, kind: str, rest: str) -> tuple[str, str, int]:
    path, baud = rest, DEFAULT_BAUD
    head, sep, tail = rest.rpartition(":")
    if sep and tail.isdigit():
        path, baud = head, int(tail)
        if kind == "pty":
            raise EndpointError(f"{url!r}: a pty has no baud rate: pty:PATH")
    if not path.startswith("/"):
        raise EndpointError(f"{url!r}: expected {kind}:/absolute/path" + (":BAUD" if kind == "serial" else "") +
                            " (e.g. 'serial:/dev/ttyUSB0:57600')")
    if kind == "serial" and baud not in BAUDS:
        raise EndpointError(f"{url!r}: unsupported baud rate {baud} (one of {', '.join(map(str, BAUDS))})")
    return kind, path, baud if kind == "serial" else 0


def is_loopback(url: str) -> bool:
    """True for a UDP endpoint on this machine only (127.0.0.0/8, ::1, localhost); never for serial radios."""
    kind, host, _ = parse_url(url)
    if kind not in ("udpin", "udpout"):
        return False
    if host in ("localhost", "::1"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def mirror_url(url: str) -> str | None:
    """The other side of an endpoint on the same machine: udpin:H:P <-> udpout:H:P (0.0.0.0 -> 127.0.0.1).
    None for a serial device: its far end is another device (tugsim: a `pty:` at the same path, if asked)."""
    kind, host, port = parse_url(url)
    if kind == "udpin":
        return f"udpout:{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{port}"
    if kind == "udpout":
        return f"udpin:{host}:{port}"
    return None
