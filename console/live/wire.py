"""MAVLink over UDP: endpoints, framing and codecs (the only module here that touches sockets).

Endpoint URLs follow pymavlink's spelling:
  * `udpin:HOST:PORT`  bind HOST:PORT and answer whoever sends (a peer must send first: until then nothing
    can be sent, as with pymavlink). Replies go to the address each system was last heard from, so one
    endpoint can serve several systems behind a router; peers are learnt only from ACCEPTED packets, so an
    injected (rejected) packet cannot divert the traffic.
  * `udpout:HOST:PORT` send to HOST:PORT from an ephemeral port and take the replies there.
  (`udp:` is accepted as `udpin:`.)

Each endpoint has two pymavlink codecs: `tx` packs (and signs, if signing is on) and `rx` only decodes and is
never given the key; signatures are checked on the raw frame by `Signing.verify` (HMAC first, see signing.py).
"""

from __future__ import annotations

import errno
import socket
import struct
import threading
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["Waker", "mavlink", "parse_url", "mirror_url", "split_frames", "Endpoint", "EndpointError", "frame_crc",
           "refresh_crc"]

KINDS = ("udpin", "udpout")
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux: the kernel's receive time of each datagram


class EndpointError(ValueError):
    pass


def parse_url(url: str) -> tuple[str, str, int]:
    """`udpin:HOST:PORT` / `udpout:HOST:PORT` (and `udp:` = udpin) -> (kind, host, port); ValueError if not."""
    if not isinstance(url, str):
        raise EndpointError(f"expected a string like 'udpin:127.0.0.1:14550', got {url!r}")
    parts = url.split(":")
    if len(parts) != 3:
        raise EndpointError(f"{url!r}: expected KIND:HOST:PORT with KIND udpin or udpout "
                            f"(e.g. 'udpout:127.0.0.1:14551')")
    kind, host, port_s = parts
    kind = {"udp": "udpin"}.get(kind, kind)
    if kind not in KINDS:
        raise EndpointError(f"{url!r}: unsupported kind {parts[0]!r}; use udpin or udpout")
    if not host:
        raise EndpointError(f"{url!r}: missing host")
    try:
        port = int(port_s)
    except ValueError:
        raise EndpointError(f"{url!r}: port must be a number, got {port_s!r}") from None
    if not 1 <= port <= 65535:
        raise EndpointError(f"{url!r}: port must be 1-65535, got {port}")
    return kind, host, port


def mirror_url(url: str) -> str:
    """The other side of an endpoint on the same machine: udpin:H:P <-> udpout:H:P (0.0.0.0 -> 127.0.0.1)."""
    kind, host, port = parse_url(url)
    if kind == "udpin":
        return f"udpout:{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{port}"
    return f"udpin:{host}:{port}"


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
    msg: object          # a pymavlink message
    frame: bytes
    addr: tuple
    t: float             # time.monotonic() when it was read from the socket
    t_kernel: float | None = None  # when the kernel queued it (monotonic), with kernel_timestamps=True


class Endpoint:
    """One UDP endpoint with its codecs. `send*` may be called from any thread; `receive` from one."""

    def __init__(self, url: str, *, system_id: int, component_id: int, signing=None, name: str = "",
                 peer_timeout_s: float = 30.0, kernel_timestamps: bool = False) -> None:
        self.url = url
        self.kind, self.host, self.port = parse_url(url)
        self.name = name or url
        self.signing = signing
        self.tx = mavlink.MAVLink(None, system_id, component_id)
        if signing is not None:
            signing.attach(self.tx)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self._lock = threading.Lock()
        self.peer_timeout_s = float(peer_timeout_s)
        self.peers: dict[tuple, float] = {}
        self.sys_addr: dict[int, tuple] = {}
        self.sock: socket.socket | None = None
        self.kernel_timestamps = bool(kernel_timestamps) and hasattr(socket.socket, "recvmsg")
        self.stats = {"rx_packets": 0, "rx_bytes": 0, "tx_packets": 0, "tx_bytes": 0, "tx_no_peer": 0,
                      "tx_errors": 0, "bad_crc": 0, "junk_bytes": 0, "rejected": 0}

    def open(self) -> "Endpoint":
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            if self.kind == "udpin":
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind((self.host, self.port))
            else:
                s.bind(("", 0))
                self.peers[(socket.gethostbyname(self.host), self.port)] = float("inf")
        except OSError as e:
            s.close()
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
        if self.kind == "udpin":
            self.peers.clear()
            self.sys_addr.clear()

    def fileno(self) -> int:
        return self.sock.fileno()

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    # Sending ---------------------------------------------------------------------------------------------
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
        for a in addrs:
            try:
                self.sock.sendto(buf, a)
                ok = True
                self.stats["tx_packets"] += 1
                self.stats["tx_bytes"] += len(buf)
            except OSError:
                self.stats["tx_errors"] += 1
        return ok

    # Receiving -------------------------------------------------------------------------------------------
    def learn(self, r: Received) -> None:
        """Remember where r's system is (udpin): only for packets the caller accepted."""
        if self.kind == "udpin":
            self.peers[r.addr] = r.t
            self.sys_addr[r.msg.get_srcSystem()] = r.addr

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
        if self.kind == "udpin" and len(self.peers) > 1:
            old = [a for a, t in self.peers.items() if now - t > self.peer_timeout_s]
            for a in old[: len(self.peers) - 1]:
                del self.peers[a]
        return out


class Waker:
    """A socket pair that wakes a selector loop from another thread (register `.r` with data None)."""

    def __init__(self) -> None:
        import socket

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
