"""MAVLink frames on the wire: complete frames in a datagram or a stream's bytes, their CRC, and the codecs
of an endpoint (packing signed when signing is on; a robust parser for what is received)."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink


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
