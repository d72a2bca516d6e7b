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

import ctypes
import errno
import ipaddress
import os
import socket
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["Waker", "mavlink", "parse_url", "mirror_url", "split_frames", "Endpoint", "EndpointError", "frame_crc",
           "refresh_crc", "make_endpoint", "SerialEndpoint", "PtyEndpoint", "is_loopback", "DEFAULT_BAUD"]

KINDS = ("udpin", "udpout", "serial", "pty")
DEFAULT_BAUD = 57600
BAUDS = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
         1500000, 2000000)
#: udpin: datagrams from unknown source addresses parsed per second (burst: STRANGER_PARSE_BURST); the rest of
#: a flood from strangers costs one recvfrom and a dict lookup each, and the learnt peers are always parsed.
STRANGER_PARSE_PER_S = 200.0
STRANGER_PARSE_BURST = 200
#: A udpin endpoint with one peer (the tracker's): silent this long (s) after its socket was connected to the
#: peer, the socket listens to any sender again (a tracker restarted on another source port is learnt anew).
PEER_LOCK_SILENCE_S = 2.0
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux: the kernel's receive time of each datagram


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


def split_frames(data: bytes) -> tuple[list[bytes], int]:
    """Complete MAVLink 1/2 frames in a datagram, and the count of bytes that were not part of one."""
    out = []
    i, n, junk = 0, len(data), 0
    while i < n:
        b = data[i]
        if b == 0xFD:
            if i + 10 > n:
                junk += n - i
                break
            end = i + 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        elif b == 0xFE:
            if i + 6 > n:
                junk += n - i
                break
            end = i + 8 + data[i + 1]
        else:
            i += 1
            junk += 1
            continue
        if end > n:
            junk += n - i
            break
        out.append(data[i:end])
        i = end
    return out, junk


def frame_crc(frame_without_crc: bytes, msgid: int) -> int:
    """The X.25 CRC (with CRC_EXTRA) of a frame's header and payload (everything after the magic byte)."""
    crc = mavlink.x25crc(bytearray(frame_without_crc[1:]))
    crc.accumulate(bytearray([mavlink.mavlink_map[msgid].crc_extra]))
    return crc.crc


def refresh_crc(frame: bytes) -> bytes:
    """Recompute the CRC of a (possibly edited) MAVLink 2 frame, keeping any signature block as it is."""
    b = bytearray(frame)
    signed = 13 if b[2] & 1 else 0
    end = 10 + b[1]
    msgid = b[7] | (b[8] << 8) | (b[9] << 16)
    b[end:end + 2] = frame_crc(bytes(b[:end]), msgid).to_bytes(2, "little")
    assert len(b) == end + 2 + signed
    return bytes(b)


@dataclass
class Received:
    msg: Any             # a pymavlink message (pymavlink is untyped)
    frame: bytes
    addr: Any            # (host, port) from a UDP endpoint; the device path from a stream
    t: float             # time.monotonic() when it was read from the socket
    t_kernel: float | None = None  # when the kernel queued it (monotonic), with kernel_timestamps=True


class _Codec:
    """The MAVLink 2 codecs of an endpoint (UDP or a byte stream): packing (signed when signing is on) under a
    lock, since `send*` may be called from any thread; a robust parser for what is received."""

    def _init_codec(self, system_id: int, component_id: int, signing) -> None:
        self.signing = signing
        self.tx = mavlink.MAVLink(None, system_id, component_id)
        if signing is not None:
            signing.attach(self.tx)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self._lock = threading.Lock()

    def pack(self, msg) -> bytes:
        with self._lock:
            return self._pack_locked(msg)

    def _pack_locked(self, msg) -> bytes:
        tx = self.tx
        if self.signing is not None:
            self.signing.stamp(tx)
        buf = msg.pack(tx)
        tx.seq = (tx.seq + 1) % 256
        return buf


class Endpoint(_Codec):
    """One UDP endpoint with its codecs. `send*` may be called from any thread; `receive` from one."""

    def __init__(self, url: str, *, system_id: int, component_id: int, signing=None, name: str = "",
                 peer_timeout_s: float = 30.0, kernel_timestamps: bool = False) -> None:
        self.url = url
        self.kind, self.host, self.port = parse_url(url)
        self.name = name or url
        self._init_codec(system_id, component_id, signing)
        self.peer_timeout_s = float(peer_timeout_s)
        self.peers: dict[tuple, float] = {}
        self.sys_addr: dict[int, tuple] = {}
        self.sock: socket.socket | None = None
        self.kernel_timestamps = bool(kernel_timestamps) and hasattr(socket.socket, "recvmsg")
        self.stats = {"rx_packets": 0, "rx_bytes": 0, "tx_packets": 0, "tx_bytes": 0, "tx_no_peer": 0,
                      "tx_errors": 0, "bad_crc": 0, "junk_bytes": 0, "rejected": 0, "wrong_peer": 0,
                      "unknown_source": 0}
        # udpin: datagrams from addresses no accepted packet came from are parsed at most STRANGER_PARSE_PER_S
        # a second (a token bucket); beyond, they are dropped unread (counted in unknown_source).
        self._stranger_tokens = float(STRANGER_PARSE_BURST)
        self._stranger_t = time.monotonic()
        self.peer: tuple | None = None      # udpout: the only address datagrams are taken from
        self.bound: tuple | None = None     # the local address the socket is bound to
        # udpin with one expected peer (lock_peer): the socket is connect()ed to the first accepted peer, so the
        # kernel drops every other sender's datagram before it is queued (a flood then cannot delay the peer's).
        self.lock_peer = False
        self.locked: tuple | None = None

    connected = True                        # (a datagram endpoint is always "plugged in")

    def take_events(self) -> list:
        return []

    def service(self, now: float) -> float:
        """Periodic work (serial endpoints reopen here); returns when it wants to be called again."""
        return now + 1.0

    def open(self) -> "Endpoint":
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            if self.kind == "udpin":
                # Exclusive: no SO_REUSEADDR / SO_REUSEPORT, so a second console (or anyone) cannot bind the same
                # port and take the fleet's datagrams.
                s.bind((self.host, self.port))
            else:
                ip = socket.gethostbyname(self.host)
                self.peer = (ip, self.port)
                s.bind((_source_address(ip, self.port), 0))   # loopback peers: bound to loopback only
                self.peers[self.peer] = float("inf")
            self.bound = s.getsockname()
        except OSError as e:
            s.close()
            if e.errno == errno.EADDRINUSE:
                raise EndpointError(f"{self.url}: UDP port {self.port} on {self.host} is busy (another console on "
                                    f"this fleet file, or another program, holds it; links are exclusive)") from None
            raise EndpointError(f"{self.url}: cannot open ({e.strerror or e})") from None
        s.setblocking(False)
        if self.kernel_timestamps:
            try:
                s.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
            except OSError:
                self.kernel_timestamps = False
        self.sock = s
        return self

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
        self.locked = None
        if self.kind == "udpin":
            self.peers.clear()
            self.sys_addr.clear()

    def check_lock(self, now: float) -> str | None:
        """Housekeeping: a locked peer silent for PEER_LOCK_SILENCE_S is let go (any sender is heard again);
        returns what to tell the operator, or None. `now` is time.monotonic() (what `receive` stamps)."""
        if self.locked is None or self.sock is None:
            return None
        last = self.peers.get(self.locked, 0.0)
        if now - last < PEER_LOCK_SILENCE_S:
            return None
        if not _disconnect(self.sock):   # (not on Linux) stay with the peer rather than lose the socket
            self.peers[self.locked] = now
            return f"{self.name}: could not stop listening to {self.locked[0]}:{self.locked[1]} only"
        gone, self.locked = self.locked, None
        return (f"{self.name}: nothing from {gone[0]}:{gone[1]} for {now - last:.1f} s: listening to any "
                f"sender again")

    def fileno(self) -> int:
        assert self.sock is not None, f"{self.url}: not open"
        return self.sock.fileno()

    @property
    def local_port(self) -> int:
        assert self.sock is not None, f"{self.url}: not open"
        return self.sock.getsockname()[1]

    # Sending ---------------------------------------------------------------------------------------------
    def send(self, msg, system_id: int | None = None) -> bool:
        """Pack (sign) and send; to the address `system_id` was last heard from, else to every peer."""
        with self._lock:
            addrs = self._addrs(system_id)
            if not addrs:
                self.stats["tx_no_peer"] += 1
                return False
            buf = self._pack_locked(msg)
            return self._sendto(buf, addrs)

    def send_raw(self, buf: bytes, system_id: int | None = None) -> bool:
        with self._lock:
            addrs = self._addrs(system_id)
            if not addrs:
                self.stats["tx_no_peer"] += 1
                return False
            return self._sendto(buf, addrs)

    def _addrs(self, system_id):
        if self.sock is None:
            return ()
        if self.kind == "udpout":
            return tuple(self.peers)
        a = self.sys_addr.get(system_id) if system_id is not None else None
        return (a,) if a is not None else tuple(self.peers)

    def _sendto(self, buf: bytes, addrs) -> bool:
        ok = False
        sock = self.sock
        assert sock is not None   # _addrs is empty while closed
        for a in addrs:
            try:
                sock.sendto(buf, a)
                ok = True
                self.stats["tx_packets"] += 1
                self.stats["tx_bytes"] += len(buf)
            except OSError:
                self.stats["tx_errors"] += 1
        return ok

    # Receiving -------------------------------------------------------------------------------------------
    def learn(self, r: Received) -> None:
        """Remember where r's system is (udpin): only for packets the caller accepted. With lock_peer, the
        first accepted peer becomes the only one the kernel delivers (see check_lock for letting it go)."""
        if self.kind == "udpin":
            self.peers[r.addr] = r.t
            self.sys_addr[r.msg.get_srcSystem()] = r.addr
            if self.lock_peer and self.locked is None and self.port != 0 and self.sock is not None:
                try:
                    self.sock.connect(r.addr)
                    self.locked = r.addr
                    self.stats["peer_locks"] = self.stats.get("peer_locks", 0) + 1
                except OSError:
                    pass

    def receive(self, max_datagrams: int = 256, *, learn: bool = True) -> list[Received]:
        """Drain the socket: accepted, decoded messages (rejected ones are counted, never returned).
        With learn=False the caller checks each packet (e.g. per-system signing) and calls `learn` itself."""
        out: list[Received] = []
        if self.sock is None:
            return out
        st = self.stats
        now = time.monotonic()
        kts = self.kernel_timestamps
        tk = None
        if kts:
            offset = time.time() - now   # CLOCK_REALTIME (the kernel's stamp) -> CLOCK_MONOTONIC
        udpin = self.kind == "udpin"
        if udpin:
            tokens = min(float(STRANGER_PARSE_BURST),
                         self._stranger_tokens + (now - self._stranger_t) * STRANGER_PARSE_PER_S)
            self._stranger_t = now
            peers = self.peers
        for _ in range(max_datagrams):
            try:
                if kts:
                    data, anc, _, addr = self.sock.recvmsg(65536, 64)
                    tk = None
                    for level, kind, raw in anc:
                        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(raw) >= 16:
                            sec, nsec = struct.unpack("qq", raw[:16])
                            tk = sec + nsec * 1e-9 - offset
                else:
                    data, addr = self.sock.recvfrom(65536)
            except BlockingIOError:
                break
            except OSError as e:  # ECONNREFUSED from an earlier send on some systems
                if e.errno in (errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH):
                    continue
                break
            if self.peer is not None and addr != self.peer:
                st["wrong_peer"] += 1     # udpout: only the configured peer (address and port) is listened to
                continue
            if udpin and addr not in peers:   # a stranger (or a peer not learnt yet): by source, before parsing
                if tokens < 1.0:
                    st["unknown_source"] += 1
                    continue
                tokens -= 1.0
            st["rx_bytes"] += len(data)
            frames, junk = split_frames(data)
            st["junk_bytes"] += junk
            for fr in frames:
                try:
                    msg = self.rx.decode(bytearray(fr))
                except Exception:  # pymavlink's MAVError: bad CRC, bad length
                    st["bad_crc"] += 1
                    continue
                if self.signing is not None and not self.signing.verify(fr).ok:
                    st["rejected"] += 1
                    continue
                st["rx_packets"] += 1
                r = Received(msg, fr, addr, now, tk)
                if learn and self.kind == "udpin":
                    self.peers[addr] = now
                    self.sys_addr[msg.get_srcSystem()] = addr
                out.append(r)
        if udpin:
            self._stranger_tokens = tokens
        if self.kind == "udpin" and len(self.peers) > 1:
            old = [a for a, t in self.peers.items() if now - t > self.peer_timeout_s]
            for a in old[: len(self.peers) - 1]:
                del self.peers[a]
        return out



def _disconnect(sock: socket.socket) -> bool:
    """Dissolve a UDP socket's connect() (connect to AF_UNSPEC: Python's connect cannot say it); False if the
    system refused. The bound address and port stay (an explicit port is locked by bind)."""
    sa = (ctypes.c_ubyte * 16)()     # a sockaddr whose family is AF_UNSPEC (0)
    return _LIBC.connect(sock.fileno(), ctypes.byref(sa), ctypes.c_uint(ctypes.sizeof(sa))) == 0


_LIBC = ctypes.CDLL(None, use_errno=True)


class _StreamEndpoint(_Codec):
    """MAVLink over a byte stream (a serial device, a pty): the interface of Endpoint. `send*` from any thread;
    `receive` and `service` from one (the I/O thread), which also does every close and reopen: a fault seen
    while sending is only noted (`due` turns true) so a descriptor is never closed under a selector's feet."""

    MAX_RX_BUF = 1 << 16
    MAX_TX_BACKLOG = 1 << 14
    auto_reopen = True

    def __init__(self, url: str, *, system_id: int, component_id: int, signing=None, name: str = "",
                 reopen_s: float = 0.5, **_udp_only) -> None:
        self.url = url
        self.kind, self.path, self.baud = parse_url(url)
        self.name = name or url
        self._init_codec(system_id, component_id, signing)
        self.peers: dict = {}
        self.sys_addr: dict[int, str] = {}
        self.peer = None
        self.bound = None
        self.sock: int | None = None        # the open file descriptor (what a selector waits on), else None
        self.reopen_s = float(reopen_s)
        self.connected = False
        self.error: str | None = None       # why it is not connected
        self.since = time.monotonic()       # when `connected` last changed
        self._want = False
        self._fault: str | None = None
        self._next_open = 0.0
        self._rbuf = bytearray()
        self._tbuf = bytearray()
        self._events: list = []
        self.stats = {"rx_packets": 0, "rx_bytes": 0, "tx_packets": 0, "tx_bytes": 0, "tx_no_peer": 0,
                      "tx_errors": 0, "bad_crc": 0, "junk_bytes": 0, "rejected": 0, "wrong_peer": 0,
                      "unknown_source": 0,   # a byte stream has one source: never counted, kept for one stats shape
                      "opens": 0, "disconnects": 0, "tx_overflow": 0}

    # Device life cycle (subclasses: _open_device / _close_device) -----------------------------------------
    def _open_device(self) -> None:
        raise NotImplementedError

    def _close_device(self) -> None:
        raise NotImplementedError

    def open(self) -> "_StreamEndpoint":
        self._want = True
        self._try_open(time.monotonic(), first=True)
        return self

    def close(self) -> None:
        self._want = False
        with self._lock:
            self._shut()

    def fileno(self) -> int | None:
        return self.sock

    @property
    def local_port(self) -> int:
        return 0

    def take_events(self) -> list:
        ev, self._events = self._events, []
        return ev

    def due(self, now: float) -> bool:
        """True when `service` has work: a fault to close on, or a reopen that is due."""
        return self._fault is not None or (self._want and self.sock is None and self.auto_reopen
                                           and now >= self._next_open)

    def service(self, now: float) -> float:
        """I/O thread: close a faulted device, reopen a missing one (every reopen_s). Returns the next due time.
        A caller with the descriptor in a selector unregisters it first (when `due`) and registers `sock` after."""
        if self._fault is not None:
            reason, self._fault = self._fault, None
            with self._lock:
                self._shut()
            self.stats["disconnects"] += 1
            self.error = reason
            self._next_open = now + self.reopen_s
            self._events.append(("link", 4, f"radio {self.url} disconnected: {reason}"
                                 + (f"; reopening every {self.reopen_s:g} s" if self.auto_reopen else "")))
        if self._want and self.sock is None and self.auto_reopen and now >= self._next_open:
            self._try_open(now)
        if self.sock is None and self._want and self.auto_reopen:
            return self._next_open
        return now + 1.0

    def _try_open(self, now: float, first: bool = False) -> None:
        try:
            with self._lock:
                self._open_device()
        except (OSError, ValueError) as e:   # pyserial's SerialException is an OSError
            self._next_open = now + self.reopen_s
            reason = _reason(e)
            if first or reason != self.error:
                self._events.append(("link", 4, f"radio {self.url} not connected: {reason}"
                                     + (f"; retrying every {self.reopen_s:g} s" if self.auto_reopen else "")))
            self.error = reason
            if not self.auto_reopen:
                raise EndpointError(f"{self.url}: cannot open ({reason})") from None
            return
        self.stats["opens"] += 1
        self.connected, self.error = True, None
        was = now - self.since
        self.since = now
        self._rbuf.clear()
        self._tbuf.clear()
        if self.stats["opens"] > 1 or not first:
            self._events.append(("link", 2, f"radio {self.url} connected again after {was:.1f} s"))

    def _shut(self) -> None:
        if self.sock is not None:
            try:
                self._close_device()
            except OSError:
                pass
            self.sock = None
            if self.connected:
                self.since = time.monotonic()
            self.connected = False
        self._rbuf.clear()
        self._tbuf.clear()

    def _broken(self, e) -> None:
        if self._fault is None:
            self._fault = _reason(e)

    # Sending -----------------------------------------------------------------------------------------------
    def send(self, msg, system_id: int | None = None) -> bool:
        """Pack (sign) and write (a radio is a broadcast medium: every system on it hears it)."""
        with self._lock:
            if self.sock is None or self._fault is not None:
                self.stats["tx_no_peer"] += 1
                return False
            return self._write(self._pack_locked(msg))

    def send_raw(self, buf: bytes, system_id: int | None = None) -> bool:
        with self._lock:
            if self.sock is None or self._fault is not None:
                self.stats["tx_no_peer"] += 1
                return False
            return self._write(buf)

    def _write(self, buf: bytes) -> bool:
        st = self.stats
        fd = self.sock
        assert fd is not None   # send* check it, under the lock
        try:
            if self._tbuf:                      # a backlog first: frames go out whole and in order
                n = os.write(fd, self._tbuf)
                del self._tbuf[:n]
            if self._tbuf:
                if len(self._tbuf) + len(buf) > self.MAX_TX_BACKLOG:
                    st["tx_overflow"] += 1
                    return False
                self._tbuf += buf
            else:
                n = os.write(fd, buf)
                if n < len(buf):
                    self._tbuf += buf[n:]
        except BlockingIOError:
            if len(self._tbuf) + len(buf) > self.MAX_TX_BACKLOG:
                st["tx_overflow"] += 1
                return False
            self._tbuf += buf
        except OSError as e:                    # EIO: the device went away
            st["tx_errors"] += 1
            self._broken(e)
            return False
        st["tx_packets"] += 1
        st["tx_bytes"] += len(buf)
        return True

    def flush(self) -> None:
        """Write what a full output buffer held back (the I/O thread calls it on each pass)."""
        if self._tbuf:
            with self._lock:
                if self._tbuf and self.sock is not None:
                    try:
                        n = os.write(self.sock, self._tbuf)
                        del self._tbuf[:n]
                    except BlockingIOError:
                        pass
                    except OSError as e:
                        self._broken(e)

    # Receiving ---------------------------------------------------------------------------------------------
    def learn(self, r: Received) -> None:
        self.peers[self.path] = r.t
        self.sys_addr[r.msg.get_srcSystem()] = self.path

    def receive(self, max_reads: int = 64, *, learn: bool = True) -> list[Received]:
        out: list[Received] = []
        fd = self.sock
        if fd is None or self._fault is not None:
            return out
        st = self.stats
        buf = self._rbuf
        for _ in range(max_reads):
            try:
                data = os.read(fd, 65536)
            except BlockingIOError:
                break
            except InterruptedError:
                continue
            except OSError as e:                # EIO: unplugged (a pty whose other side closed)
                self._broken(e)
                break
            if not data:
                self._broken("hang-up (end of file)")
                break
            st["rx_bytes"] += len(data)
            buf += data
        if len(buf) > self.MAX_RX_BUF:          # a stream of garbage: keep the newest part
            st["junk_bytes"] += len(buf) - self.MAX_RX_BUF
            del buf[: len(buf) - self.MAX_RX_BUF]
        now = time.monotonic()
        i, n = 0, len(buf)
        while i < n:
            b = buf[i]
            if b == 0xFD:
                if i + 10 > n:
                    break
                end = i + 12 + buf[i + 1] + (13 if buf[i + 2] & 1 else 0)
            elif b == 0xFE:
                if i + 6 > n:
                    break
                end = i + 8 + buf[i + 1]
            else:
                i += 1
                st["junk_bytes"] += 1
                continue
            if end > n:
                break
            fr = bytes(buf[i:end])
            try:
                msg = self.rx.decode(bytearray(fr))
            except Exception:                   # a bad CRC: this magic byte was not a frame's start
                st["bad_crc"] += 1
                i += 1
                continue
            i = end
            if self.signing is not None and not self.signing.verify(fr).ok:
                st["rejected"] += 1
                continue
            st["rx_packets"] += 1
            r = Received(msg, fr, self.path, now)
            if learn:
                self.learn(r)
            out.append(r)
        del buf[:i]
        return out


def _reason(e) -> str:
    if isinstance(e, str):
        return e
    if isinstance(e, OSError) and e.strerror:
        return f"[Errno {e.errno}] {e.strerror}" if e.errno else e.strerror
    return str(e) or type(e).__name__


class SerialEndpoint(_StreamEndpoint):
    """`serial:PATH[:BAUD]` through pyserial: 8N1, raw, no flow control, an exclusive lock on the device."""

    def _open_device(self) -> None:
        import serial  # pyserial

        ser = serial.Serial()
        ser.port = self.path
        ser.baudrate = self.baud
        ser.bytesize, ser.parity, ser.stopbits = serial.EIGHTBITS, serial.PARITY_NONE, serial.STOPBITS_ONE
        ser.timeout, ser.write_timeout = 0, 0
        ser.xonxoff = ser.rtscts = ser.dsrdtr = False
        ser.exclusive = True
        try:
            ser.open()
        except serial.SerialException as e:
            raise OSError(getattr(e, "errno", None) or 0, _serial_reason(e)) from None
        import termios  # lazy: POSIX ttys only

        attrs = termios.tcgetattr(ser.fd)       # VMIN 1: an empty read means hang-up, not "no data yet"
        attrs[6][termios.VMIN], attrs[6][termios.VTIME] = 1, 0
        termios.tcsetattr(ser.fd, termios.TCSANOW, attrs)
        ser.reset_input_buffer()                # what the device held from before is old news
        self._ser = ser
        self.sock = ser.fileno()

    def _close_device(self) -> None:
        ser, self._ser = getattr(self, "_ser", None), None
        if ser is not None:
            ser.close()


def _serial_reason(e) -> str:
    inner = e.args[1] if len(e.args) > 1 else str(e)
    if isinstance(inner, str) and ": [Errno" in inner:   # "could not open port X: [Errno 2] No such file ..."
        inner = inner.split(": [Errno", 1)[1].split("] ", 1)[-1]
    return str(inner)


class PtyEndpoint(_StreamEndpoint):
    """`pty:PATH` (tugsim): the far end of a simulated radio. A pseudo-terminal, raw, its slave linked at PATH
    (the console opens `serial:PATH`). The slave stays open here too, so writes queue until the console reads.
    `unplug()` closes both ends and removes PATH (the console's reads fail: EIO); `replug()` makes a new pty."""

    auto_reopen = False
    _slave: int | None = None

    def _open_device(self) -> None:
        import tty  # lazy: POSIX ttys only

        m, sl = os.openpty()
        try:
            tty.setraw(sl)
            os.set_blocking(m, False)
            tmp = f"{self.path}.{os.getpid()}.tmp"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(os.ttyname(sl), tmp)
            os.replace(tmp, self.path)
        except OSError:
            os.close(m)
            os.close(sl)
            raise
        self._slave = sl
        self.sock = m

    def _close_device(self) -> None:
        assert self.sock is not None   # _shut calls it only while open
        os.close(self.sock)
        sl, self._slave = getattr(self, "_slave", None), None
        if sl is not None:
            try:
                target = os.ttyname(sl)
            except OSError:
                target = None
            os.close(sl)
            try:
                if target is not None and os.readlink(self.path) == target:
                    os.unlink(self.path)
            except OSError:
                pass

    def unplug(self) -> None:
        self.close()
        self.stats["disconnects"] += 1

    def replug(self) -> None:
        self.open()


def make_endpoint(url: str, **kw):
    """The endpoint for a URL: UDP (Endpoint), serial (SerialEndpoint) or pty (PtyEndpoint)."""
    kind = parse_url(url)[0]
    if kind == "serial":
        return SerialEndpoint(url, **kw)
    if kind == "pty":
        return PtyEndpoint(url, **kw)
    return Endpoint(url, **kw)

def _source_address(ip: str, port: int) -> str:
    """The local address the kernel sends from towards ip (127.0.0.1 for a loopback peer)."""
    if ipaddress.ip_address(ip).is_loopback:
        return "127.0.0.1"
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect((ip, port))      # no packet is sent: this only asks the routing table
        return probe.getsockname()[0]
    except OSError:
        return ""
    finally:
        probe.close()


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
