"""MAVLink over UDP and serial lines: endpoints, framing and codecs (the only module here that touches sockets
and devices).

Endpoint URLs follow pymavlink's spelling:
  * `udpin:HOST:PORT`  bind HOST:PORT (a loopback HOST binds loopback only) and answer whoever sends (a peer
    must send first: until then nothing can be sent, as with pymavlink). Replies go to the address each system
    was last heard from, so one endpoint can serve several systems behind a router; peers are learnt only from
    packets the caller ACCEPTED (`learn`), so an injected or unknown packet cannot divert the traffic.
  * `udpout:HOST:PORT` send to HOST:PORT from an ephemeral port on the local address that routes to HOST
    (127.0.0.1 for a loopback peer), and take datagrams only from HOST:PORT: anything else is counted
    (`dropped["wrong_peer"]`) and dropped.
  (`udp:` is accepted as `udpin:`.)
  * `serial:PATH[:BAUD]` a serial device (a telemetry radio, default 57600 baud, 8N1, raw, locked for this
    process) through pyserial. A device that goes away (unplugged: EIO or hang-up) is closed and reopened
    every `reopen_s` until it is back, without anyone restarting anything; what it had buffered is flushed
    on each open. Several systems on one radio are told apart by system id by the caller.
  * `pty:PATH` (tugsim only: the far end of a simulated radio) a pseudo-terminal whose slave is linked at PATH,
    for a console's `serial:PATH`; `unplug()` closes it (the console sees its device go), `replug()` makes a new
    one behind the same PATH.

Each endpoint has two pymavlink codecs: `tx` packs (and signs, if signing is on) and `rx` only decodes and is
never given the key; signatures are checked on the raw frame by `Signing.verify` (HMAC first, see signing.py).
Byte streams (serial, pty) are reframed here: a frame split across reads is kept until complete, and a bad CRC
resynchronises one byte on (so a corrupted frame cannot swallow the good one after it).
"""

from __future__ import annotations

import socket

from pymavlink.dialects.v20 import common as mavlink

from .framing import Received, frame_crc, refresh_crc, split_frames
from .stream import PtyEndpoint, SerialEndpoint
from .udp import PEER_LOCK_SILENCE_S, STRANGER_PARSE_BURST, STRANGER_PARSE_PER_S, Endpoint
from .urls import BAUDS, DEFAULT_BAUD, KINDS, EndpointError, is_loopback, mirror_url, parse_url

__all__ = [
    "BAUDS",
    "DEFAULT_BAUD",
    "KINDS",
    "PEER_LOCK_SILENCE_S",
    "STRANGER_PARSE_BURST",
    "STRANGER_PARSE_PER_S",
    "Endpoint",
    "EndpointError",
    "PtyEndpoint",
    "Received",
    "SerialEndpoint",
    "Waker",
    "frame_crc",
    "is_loopback",
    "make_endpoint",
    "mavlink",
    "mirror_url",
    "parse_url",
    "refresh_crc",
    "split_frames",
]


def make_endpoint(url: str, **kw):
    """The endpoint for a URL: UDP (Endpoint), serial (SerialEndpoint) or pty (PtyEndpoint)."""
    kind = parse_url(url)[0]
    if kind == "serial":
        return SerialEndpoint(url, **kw)
    if kind == "pty":
        return PtyEndpoint(url, **kw)
    return Endpoint(url, **kw)


class Waker:
    """A socket pair that wakes a selector loop from another thread (register `.r` with data None)."""

    def __init__(self) -> None:

        self.r, self._w = socket.socketpair()
        self.r.setblocking(False)
        self._w.setblocking(False)

    def wake(self) -> None:
        try:
            self._w.send(b"x")
        except OSError:  # full (already woken) or closed
            pass

    def drain(self) -> None:
        try:
            while self.r.recv(4096):
                pass
        except BlockingIOError:
            pass

    def close(self) -> None:
        self.r.close()
        self._w.close()
