"""MAVLink 2 signing over real loopback UDP: injected unsigned, wrong-key, replayed and forged packets are rejected
and counted on both sides (the tugs, the console), and the legitimate traffic after them still works.

The attacker here is as strong as a radio neighbour can be: it spoofs the console's (or the tracker's) system and
component ids, and it replays and edits packets captured on the wire (a relay in the middle records them).
"""

import socket
import time
import tomllib

import pytest
from live_harness import Tugsim, UdpRelay, fleet_toml, free_udp_ports, wait_until, write_fleet

from console.live.fleet import load_fleet
from console.live.link import FleetLink
from console.live.signing import Signing, now_units
from console.live.wire import mavlink as M
from console.live.wire import refresh_crc, split_frames

pytestmark = pytest.mark.hil

KEY = bytes(range(1, 33))
OTHER_KEY = b"\x42" * 32


def _signed_codec(key, sysid, compid):
    mav = M.MAVLink(None, sysid, compid)
    s = Signing(key, 0)
    s.attach(mav)
    return mav, s


def _pack(mav, signing, msg):
    if signing is not None:
        signing.stamp(mav)
    b = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return b


def _future(frame: bytes, seconds: float = 3600.0) -> bytes:
    """The frame with its signature timestamp moved into the future (the signature bytes left as they were)."""
    b = bytearray(frame)
    b[-12:-6] = (now_units() + int(seconds * 1e5)).to_bytes(6, "little")
    return bytes(b)


def test_pymavlink_flaw_and_our_verifier():
    """pymavlink 2.4.50 records the stream timestamp before the HMAC check (docs/paper-notes.md): after one forged packet
    with a future timestamp it rejects the legitimate packets that follow. Signing.verify does not."""
    tx, txs = _signed_codec(KEY, 255, 190)
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
    legit1, legit2, legit3 = (_pack(tx, txs, hb) for _ in range(3))
    forged = _future(legit1)

    stock = M.MAVLink(None)
    stock.signing.secret_key = KEY
    stock.signing.timestamp = now_units()
    stock.decode(bytearray(legit1))
    with pytest.raises(M.MAVError):
        stock.decode(bytearray(forged))
    with pytest.raises(M.MAVError, match="Invalid signature"):
        stock.decode(bytearray(legit2))          # the flaw: a legitimate packet refused as a replay

    ours = Signing(KEY, 0)
    assert ours.verify(legit1).ok
    v = ours.verify(forged)
    assert not v.ok and v.reason == "bad_signature"
    assert ours.verify(legit2).ok and ours.verify(legit3).ok   # the forged one moved nothing
    assert not ours.verify(legit2).ok                         # a true replay is still refused
    unsigned = hb.pack(M.MAVLink(None, 255, 190))
    mav2, s2 = _signed_codec(OTHER_KEY, 255, 190)
    wrong = _pack(mav2, s2, hb)
    assert ours.verify(unsigned).reason == "unsigned" and ours.verify(wrong).reason == "bad_signature"
    c = ours.counters()
    assert c["accepted"] == 3 and c["rejected"] == {"unsigned": 1, "bad_signature": 2, "replay": 1,
                                                    "stale_stream": 0}
    # A new stream far in the past (a recording played back) is refused too.
    old = Signing(KEY, 0, clock=lambda: time.time() - 3600)
    mav3 = M.MAVLink(None, 7, 1)
    old.attach(mav3)
    assert ours.verify(_pack(mav3, old, hb)).reason == "stale_stream"


def _frames(datagrams):
    for d in datagrams:
        yield from split_frames(d)[0]


def _decode(frame):
    return M.MAVLink(None).decode(bytearray(frame))


@pytest.fixture
def signed_fleet(tmp_path):
    """A signed six-tug fleet; tug 1's link and the tracker's run through relays that record the traffic."""
    key = tmp_path / "fleet.key"
    key.write_text(KEY.hex())
    ports = free_udp_ports(11)
    f = write_fleet(tmp_path / "fleet.toml", key_file=key, ports=ports[:7])
    d = tomllib.loads(f["path"].read_text())
    relay_tug, tug_sim = ports[7], ports[8]
    relay_trk, trk_console = ports[9], ports[10]
    d["tug"][0]["endpoint"] = f"udpout:127.0.0.1:{relay_tug}"          # console -> relay -> tugsim
    d["tug"][0]["sim_endpoint"] = f"udpin:127.0.0.1:{tug_sim}"
    d["tracker"]["endpoint"] = f"udpin:127.0.0.1:{trk_console}"        # tugsim's tracker -> relay -> console
    d["tracker"]["sim_endpoint"] = f"udpout:127.0.0.1:{relay_trk}"
    f["path"].write_text(fleet_toml(d))
    r1 = UdpRelay(relay_tug, tug_sim)
    r2 = UdpRelay(relay_trk, trk_console)
    try:
        yield f["path"], r1, r2, tug_sim, trk_console
    finally:
        r1.close()
        r2.close()


def test_injection_rejected_on_both_sides_and_legitimate_commands_still_work(signed_fleet):
    path, relay_tug, relay_trk, tug_port, console_port = signed_fleet
    fleet = load_fleet(path)
    with Tugsim(path) as ts:
        link = FleetLink(fleet).start()
        try:
            wait_until(lambda: all(s.link == "OK" for s in link.status()) and link.tracker() is not None, 5,
                       what="signed links up")
            assert link.arm([0]).result(5)["tugs"][0]["result"] == "ACCEPTED"
            assert link.arm([0], False).result(5)["tugs"][0]["result"] == "ACCEPTED"
            wait_until(lambda: not ts.state()["tugs"][0]["armed"], 2)
            # What the wire gave the attacker: the console's ARM command and the tracker's ODOMETRY.
            arm_frame = next(f for f in _frames(relay_tug.captured)
                             if f[7] == M.MAVLINK_MSG_ID_COMMAND_LONG and _decode(f).param1 == 1.0)
            odo_frame = next(f for f in _frames(relay_trk.captured) if f[7] == M.MAVLINK_MSG_ID_ODOMETRY & 0xFF
                             and f[8] == M.MAVLINK_MSG_ID_ODOMETRY >> 8)

            atk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            atk.bind(("127.0.0.1", 0))
            # To the tug, spoofing the console (255/190): arm it.
            arm = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            wrong_mav, wrong_s = _signed_codec(OTHER_KEY, 255, 190)
            edited = bytearray(arm_frame)
            edited[10 + 28:10 + 30] = b"\x91\x01"        # the command field, edited to 401; CRC recomputed
            attacks_tug = [
                arm.pack(M.MAVLink(None, 255, 190)),             # unsigned
                _pack(wrong_mav, wrong_s, arm),                  # signed with the wrong key
                arm_frame,                                       # replayed from the wire
                _future(arm_frame),                              # forged: a future timestamp (pymavlink's flaw)
                refresh_crc(_future(bytes(edited))),             # forged: edited payload, valid CRC
            ]
            for a in attacks_tug:
                atk.sendto(a, ("127.0.0.1", tug_port))
            # To the console, spoofing the tracker (200/197): the barge teleported to (100, 100).
            nan21 = [float("nan")] + [0.0] * 20
            odo = M.MAVLink_odometry_message(time.monotonic_ns() // 1000, 1, 12, 100.0, 100.0, 0, [1, 0, 0, 0],
                                             0, 0, 0, 0, 0, 0, nan21, nan21)
            w2, ws2 = _signed_codec(OTHER_KEY, 200, 197)
            attacks_console = [odo.pack(M.MAVLink(None, 200, 197)), _pack(w2, ws2, odo), odo_frame,
                               _future(odo_frame)]
            # Sent from the tracker's own address (what a spoofed source or a compromised router gives): the
            # console's tracker socket is connected to that peer (console.live.wire lock_peer), so only signing
            # stands between these and the pose. From any other address the kernel drops them unread.
            for a in attacks_console:
                relay_trk.b.sendto(a, relay_trk.target)
                atk.sendto(a, ("127.0.0.1", console_port))
            time.sleep(0.3)

            st = ts.state()
            tug = st["tugs"][0]
            assert tug["rejected"] == {"unsigned": 1, "bad_signature": 3, "replay": 1, "stale_stream": 0}, tug
            assert not tug["armed"]                                    # none of it armed the tug
            assert all(sum(t["rejected"].values()) == 0 for t in st["tugs"][1:])
            sig = link.stats()["signing"]
            assert sig["rejected"] == {"unsigned": 1, "bad_signature": 2, "replay": 1, "stale_stream": 0}, sig
            # The console's tracker endpoint did not learn the attacker's address, and the pose is the barge's.
            ep = link.endpoints[fleet.tracker.endpoint]
            assert len(ep.peers) == 1 and ep.stats["rejected"] == 4
            assert ep.locked == relay_trk.b.getsockname() and ep.stats["unknown_source"] == 0
            n0 = link.tracker().count
            wait_until(lambda: link.tracker().count > n0 + 5, 2, what="tracker still flowing")
            x, y, _ = link.tracker().pose
            assert abs(x - 2.0) < 0.05 and abs(y - 3.0) < 0.05

            # The legitimate commands and setpoints after the attack still work.
            res = link.arm([0]).result(5)["tugs"][0]
            assert res["result"] == "ACCEPTED" and res["attempts"] == 1
            wait_until(lambda: ts.state()["tugs"][0]["armed"], 2)
            for _ in range(10):
                link.send_setpoints([2.5, 0, 0, 0, 0, 0], force=True)
                time.sleep(0.02)
            wait_until(lambda: abs(ts.state()["tugs"][0]["thrust"] - 2.5) < 1e-6, 2, what="setpoint through")
            assert all(s.link == "OK" for s in link.status())
            assert ts.state()["tugs"][0]["rejected"]["replay"] == 1   # nothing legitimate was refused afterwards
            atk.close()
        finally:
            link.close()
