"""A minimal Foxglove WebSocket protocol client (foxglove.websocket.v1) over `websockets`, for the tests and the
benchmark: serverInfo and advertise in, subscribe out, binary Message Data (opcode 1) in."""

from __future__ import annotations

import asyncio
import json
import struct

import websockets

# The ws-protocol's name is foxglove.websocket.v1; foxglove-sdk's server speaks the same v1 messages under the name
# foxglove.sdk.v1 and refuses a handshake without it. The Foxglove app offers both; so does this client.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


class FoxgloveClient:
    def __init__(self, ws) -> None:
        self.ws = ws
        self.server_info: dict | None = None
        self.channels: dict[int, dict] = {}        # channel id -> advertised channel
        self.subs: dict[int, int] = {}             # subscription id -> channel id
        self.json_ops: list[dict] = []

    @classmethod
    async def connect(cls, url: str, timeout: float = 10.0) -> FoxgloveClient:
        ws = await asyncio.wait_for(websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None), timeout)
        assert ws.subprotocol in SUBPROTOCOLS, ws.subprotocol
        return cls(ws)

    async def close(self) -> None:
        await self.ws.close()

    def by_topic(self, topic: str) -> dict | None:
        return next((c for c in self.channels.values() if c["topic"] == topic), None)

    async def _recv(self, timeout: float):
        m = await asyncio.wait_for(self.ws.recv(), timeout)
        if isinstance(m, str):
            d = json.loads(m)
            self.json_ops.append(d)
            if d.get("op") == "serverInfo":
                self.server_info = d
            elif d.get("op") == "advertise":
                for c in d["channels"]:
                    self.channels[c["id"]] = c
            elif d.get("op") == "unadvertise":
                for i in d["channelIds"]:
                    self.channels.pop(i, None)
            return d
        return m

    async def wait_topics(self, topics, timeout: float = 10.0) -> None:
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while not all(self.by_topic(t) for t in topics):
            await self._recv(max(0.01, end - loop.time()))

    async def subscribe(self, *topics: str) -> None:
        subs = []
        for t in topics:
            c = self.by_topic(t)
            sid = len(self.subs) + 1
            self.subs[sid] = c["id"]
            subs.append({"id": sid, "channelId": c["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def messages(self, timeout: float):
        """Yield (topic, log_time_ns, payload bytes, channel) until `timeout` passes without a message."""
        while True:
            try:
                m = await self._recv(timeout)
            except TimeoutError:
                return
            if isinstance(m, (bytes, bytearray)) and m and m[0] == MESSAGE_DATA:
                sid, ns = struct.unpack_from("<IQ", m, 1)
                ch = self.channels[self.subs[sid]]
                yield ch["topic"], ns, bytes(m[13:]), ch
