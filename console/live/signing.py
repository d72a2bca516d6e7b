"""MAVLink 2 message signing, with the checks in the order the C library does them.

A signed MAVLink 2 frame ends with a 13-byte block: link id (1), timestamp (6, units of 10 us since
2015-01-01 00:00 UTC) and the first 6 bytes of SHA-256(key + frame-without-those-6-bytes).

pymavlink 2.4.50's own `check_signature` records the stream timestamp BEFORE it verifies the HMAC, so one forged
packet with a future timestamp makes every legitimate packet after it fail as a replay. `Signing.verify` checks
the HMAC first and touches the replay window only for authentic packets, so a rejected packet can never disturb
the legitimate traffic that follows. It is used by both sides (the console and tugsim) on raw frames; the codecs
that decode frames are never given the key (see wire.py).

Outgoing timestamps follow the clock (max of the clock, the last one sent + 1 and the newest authentic one
received), so a peer that restarts accepts the stream as new and a receiver never sees a timestamp go back.
"""

from __future__ import annotations

import hashlib
import hmac
import threading
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["EPOCH_2015", "REASONS", "Signing", "SigningError", "load_key", "now_units"]

EPOCH_2015 = 1420070400.0           # 2015-01-01 00:00:00 UTC, the MAVLink signing epoch
IFLAG_SIGNED = 0x01
SIG_LEN = 13
NEW_STREAM_WINDOW = 6000 * 1000     # 60 s in 10 us units: how far behind a new stream may start
REASONS = ("unsigned", "bad_signature", "replay", "stale_stream")


class SigningError(ValueError):
    """A key that cannot be used (the message names the file)."""


def now_units(clock=time.time) -> int:
    return int((clock() - EPOCH_2015) * 100_000)


def load_key(path: str | Path) -> bytes:
    """A 32-byte key from a file: 64 hexadecimal characters (whitespace ignored) or exactly 32 raw bytes."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise SigningError(f"{p}: cannot read the key ({e.strerror or e})") from None
    text = raw.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(raw) == 32:
        return raw
    raise SigningError(f"{p}: a signing key must be 64 hexadecimal characters or 32 raw bytes "
                       f"(got {len(raw)} bytes)")


@dataclass
class Verdict:
    ok: bool
    reason: str | None = None  # one of REASONS when rejected


class Signing:
    """One signing identity and its replay window. Thread-safe (the tx and rx paths may be different threads)."""

    def __init__(self, key: bytes, link_id: int = 0, *, clock=time.time) -> None:
        if not isinstance(key, (bytes, bytearray)) or len(key) != 32:
            raise SigningError("a signing key is 32 bytes")
        if not 0 <= int(link_id) <= 255:
            raise SigningError(f"link_id must be 0-255, got {link_id!r}")
        self.key = bytes(key)
        self.link_id = int(link_id)
        self._clock = clock
        self._lock = threading.Lock()
        self._timestamp = now_units(clock)
        self.streams: dict[tuple[int, int, int], int] = {}
        self.accepted = 0
        self.rejected = {r: 0 for r in REASONS}

    # Outgoing ------------------------------------------------------------------------------------------
    def attach(self, mav) -> None:
        """Make a pymavlink MAVLink codec sign what it packs (call `stamp` before each pack)."""
        mav.signing.secret_key = self.key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = self.link_id
        mav.signing.allow_unsigned_callback = None

    def stamp(self, mav) -> None:
        """Set the codec's next timestamp (under the caller's send lock) and reserve it."""
        with self._lock:
            ts = max(now_units(self._clock), self._timestamp + 1)
            self._timestamp = ts
        mav.signing.timestamp = ts

    # Incoming ------------------------------------------------------------------------------------------
    def verify(self, frame: bytes | bytearray) -> Verdict:
        """Check one complete frame. HMAC first; only an authentic packet may move the replay window."""
        if len(frame) < 12 or frame[0] != 0xFD or not (frame[2] & IFLAG_SIGNED) or len(frame) < 10 + 2 + SIG_LEN:
            return self._reject("unsigned")
        sig = bytes(frame[-6:])
        mac = hashlib.sha256(self.key + bytes(frame[:-6])).digest()[:6]
        if not hmac.compare_digest(mac, sig):
            return self._reject("bad_signature")   # wrong key, forged or corrupted: the window is untouched
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, frame[5], frame[6])          # (link id, source system, source component)
        with self._lock:
            last = self.streams.get(key)
            if last is not None:
                if ts <= last:
                    return self._reject_locked("replay")
            elif ts + NEW_STREAM_WINDOW < self._timestamp:
                return self._reject_locked("stale_stream")
            self.streams[key] = ts
            if ts > self._timestamp:
                self._timestamp = ts
            self.accepted += 1
        return Verdict(True)

    def _reject(self, reason: str) -> Verdict:
        with self._lock:
            return self._reject_locked(reason)

    def _reject_locked(self, reason: str) -> Verdict:
        self.rejected[reason] += 1
        return Verdict(False, reason)

    def counters(self) -> dict:
        with self._lock:
            return {"accepted": self.accepted, "rejected": dict(self.rejected),
                    "rejected_total": sum(self.rejected.values())}
