"""MAVLink over UDP (`Endpoint`): udpin answers whoever sends (peers learnt only from accepted packets, a
stranger's flood parsed at a bounded rate, the tracker's socket connected to its peer), udpout sends to one
peer and takes datagrams only from it."""

from __future__ import annotations

import ctypes
import errno
import ipaddress
import socket
import struct
import time

from .framing import Received, _Codec, split_frames
from .urls import EndpointError, parse_url

#: udpin: datagrams from unknown source addresses parsed per second (burst: STRANGER_PARSE_BURST); the rest of
#: a flood from strangers costs one recvfrom and a dict lookup each, and the learnt peers are always parsed.
STRANGER_PARSE_PER_S = 200.0
STRANGER_PARSE_BURST = 200
#: A udpin endpoint with one peer (the tracker's): silent this long (s) after its socket was connected to the
#: peer, the socket listens to any sender again (a tracker restarted on another source port is learnt anew).
PEER_LOCK_SILENCE_S = 2.0
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux: the kernel's receive time of each datagram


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

    def open(self) -> Endpoint:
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
