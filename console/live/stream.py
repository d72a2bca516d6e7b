"""MAVLink over a byte stream: a serial device through pyserial (`SerialEndpoint`, closed and reopened while
unplugged) or tugsim's pty (`PtyEndpoint`); frames split across reads are kept until complete and a bad CRC
resynchronises one byte on."""

from __future__ import annotations

import os
import time

from .framing import Received, _Codec
from .urls import EndpointError, parse_url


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

    def open(self) -> _StreamEndpoint:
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
            # The fault is taken and the device shut under one lock: a sender between the two (it writes under
            # the lock) would hit the dying device again and leave a second fault for a device already closed,
            # counted as a second disconnect (seen on a loaded machine).
            with self._lock:
                reason, self._fault = self._fault, None
                was_open = self.sock is not None
                self._shut()
            if was_open:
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
