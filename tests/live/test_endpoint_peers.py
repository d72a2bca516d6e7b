"""A udpin endpoint and the senders it hears (issue 18, item 7), on real loopback sockets in this process: a
stranger's datagrams are parsed at most STRANGER_PARSE_BURST at once (the rest dropped unread, by source), and
an endpoint with one expected peer (the tracker's own port) is connected to that peer once heard, so the kernel
drops every other sender's datagram before it is queued; silent for PEER_LOCK_SILENCE_S it hears anyone again."""

from __future__ import annotations

import os
import socket
import time

import pytest
from live_harness import free_udp_ports
from serverutil import wait_until

os.environ.setdefault("MAVLINK20", "1")
from console.live.wire import PEER_LOCK_SILENCE_S, STRANGER_PARSE_BURST, STRANGER_PARSE_PER_S, Endpoint, mavlink

pytestmark = pytest.mark.unit


def _sender(sysid: int):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    mav = mavlink.MAVLink(None, sysid, 1)
    pkt = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GENERIC, 0, 0, 0, 0, 3).pack(mav)
    return s, pkt


def _drain(ep: Endpoint) -> list:
    out: list = []
    while True:
        got = ep.receive(learn=False)
        if not got:
            return out
        out.extend(got)


def _first(ep: Endpoint, sysid: int, timeout: float = 5.0):
    """Poll the endpoint until a packet of `sysid` arrives (the others received meanwhile are returned too)."""
    seen: list = []

    def look():
        seen.extend(_drain(ep))
        return next((r for r in seen if r.msg.get_srcSystem() == sysid), None)

    return wait_until(look, timeout), seen


@pytest.fixture
def endpoint():
    (port,) = free_udp_ports(1)
    ep = Endpoint(f"udpin:127.0.0.1:{port}", system_id=255, component_id=190).open()
    try:
        yield ep, ("127.0.0.1", port)
    finally:
        ep.close()


def test_strangers_are_parsed_at_most_a_burst_then_dropped_by_source(endpoint):
    ep, addr = endpoint
    stranger, junk = _sender(77)
    peer, hb = _sender(200)
    peer.sendto(hb, addr)
    ep.learn(_first(ep, 200)[0])      # a learnt peer is always parsed; a not-yet-learnt one is a stranger
    n = STRANGER_PARSE_BURST * 2     # (what the socket's buffer holds: the kernel may drop beyond it)
    t0 = time.monotonic()
    for _ in range(n):
        stranger.sendto(junk, addr)
    peer.sendto(hb, addr)
    _r, seen = _first(ep, 200)
    elapsed = time.monotonic() - t0
    parsed = sum(1 for x in seen if x.msg.get_srcSystem() == 77)
    # The bucket: a burst, then STRANGER_PARSE_PER_S while we drain (however long a busy machine makes that).
    assert parsed <= STRANGER_PARSE_BURST + STRANGER_PARSE_PER_S * elapsed + 1, (parsed, elapsed)
    dropped = ep.stats["unknown_source"]
    assert dropped > 0 and parsed + dropped <= n, (parsed, dropped)   # the rest dropped unread, by source
    assert ep.locked is None                              # lock_peer is off: nothing connected
    for s in (stranger, peer):
        s.close()


def test_a_locked_peer_leaves_strangers_to_the_kernel_and_is_let_go_when_silent(endpoint):
    ep, addr = endpoint
    ep.lock_peer = True
    tracker, hb = _sender(200)
    stranger, junk = _sender(77)
    tracker.sendto(hb, addr)
    r, _ = _first(ep, 200)
    ep.learn(r)
    assert ep.locked == tracker.getsockname()
    # Now the stranger's flood never reaches the socket's queue: nothing of it is read, parsed or counted.
    for _ in range(STRANGER_PARSE_BURST * 5):
        stranger.sendto(junk, addr)
    tracker.sendto(hb, addr)
    r2, seen = _first(ep, 200)
    assert [x.msg.get_srcSystem() for x in seen] == [200]
    assert ep.stats["unknown_source"] == 0
    # The peer heard recently: kept. Silent for PEER_LOCK_SILENCE_S: let go, with a line for the operator.
    ep.learn(r2)
    assert ep.check_lock(time.monotonic()) is None and ep.locked is not None
    said = ep.check_lock(time.monotonic() + PEER_LOCK_SILENCE_S + 0.1)
    assert said is not None and "listening to any sender again" in said and ep.locked is None
    # Same port, any sender again (a tracker restarted on another source port is heard, then locked to).
    restarted, hb2 = _sender(200)
    restarted.sendto(hb2, addr)
    r3, _ = _first(ep, 200)
    assert r3.addr == restarted.getsockname()
    ep.learn(r3)
    assert ep.locked == restarted.getsockname()
    for s in (tracker, stranger, restarted):
        s.close()
