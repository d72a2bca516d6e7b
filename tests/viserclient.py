"""A minimal viser websocket client for tests: connects (directly or through /viewer), reports a camera like the
browser does (viser registers a client only after its first camera message), decodes every frame viser sends
(the framing of viser/infra/_infra.py `_message_producer`: two little-endian uint64 sizes, zstd msgpack of
{"messages": [...]}, then raw buffers) and sends messages encoded as viser's client does (one msgpack dict with
"type" = the message class name, see viser/infra/_messages.py `Message.deserialize`)."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import threading
import time

import msgspec
import viser
import websockets
import zstandard
from serverutil import wait_until

CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.3, -1.3, 2.4], "fov": 1.0,
          "near": 0.01, "far": 1000.0, "image_height": 800, "image_width": 1280, "look_at": [0.3, 0.0, 0.0],
          "up_direction": [0.0, 0.0, 1.0]}


def encode(message) -> bytes:
    """A viser message (an instance of a viser._messages class, or a dict with "type") as the client sends it."""
    if isinstance(message, dict):
        return msgspec.msgpack.encode(message)
    return msgspec.msgpack.encode(message.as_serializable_dict())


class ViserTestClient:
    """Connect in a background thread; `messages` collects what viser sent (dicts, as decoded)."""

    def __init__(self, url: str, *, headers: dict | None = None, origin: str | None = None,
                 subprotocol: str | None = f"viser-v{viser.__version__}", camera: bool = True,
                 timeout: float = 20.0) -> None:
        self.url = url
        self.messages: list[dict] = []
        self.error: BaseException | None = None
        self.close_code: int | None = None
        self.connected = threading.Event()
        self.done = threading.Event()
        self._lock = threading.Lock()
        self._loop = asyncio.new_event_loop()
        self._ws = None
        self._args = dict(additional_headers=headers or {}, origin=origin,
                          subprotocols=[subprotocol] if subprotocol else None, max_size=None, compression=None,
                          open_timeout=timeout, ping_interval=None, close_timeout=1.0)
        self._camera = camera
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._main())
        finally:
            self.done.set()

    async def _main(self) -> None:
        dctx = zstandard.ZstdDecompressor()
        try:
            async with websockets.connect(self.url, **self._args) as ws:
                self._ws = ws
                self.connected.set()
                if self._camera:
                    await ws.send(encode(CAMERA))
                try:
                    async for frame in ws:
                        if isinstance(frame, str):
                            continue
                        size = int.from_bytes(frame[0:8], "little")
                        clen = int.from_bytes(frame[8:16], "little")
                        inner = msgspec.msgpack.decode(dctx.decompress(frame[16:16 + clen], max_output_size=size))
                        with self._lock:
                            self.messages.extend(inner.get("messages", ()))
                except websockets.ConnectionClosed:
                    pass
                self.close_code = ws.close_code
        except BaseException as e:  # refused upgrade, closed, ...
            self.error = e
            self.connected.set()

    # From the test thread ---------------------------------------------------------------------------------------
    def wait_connected(self, timeout: float = 20.0) -> ViserTestClient:
        assert self.connected.wait(timeout), f"{self.url}: no connection within {timeout} s"
        if self.error is not None:
            raise AssertionError(f"{self.url}: {self.error!r}")
        return self

    def send(self, message) -> None:
        fut = asyncio.run_coroutine_threadsafe(self._ws.send(encode(message)), self._loop)
        fut.result(10)

    def snapshot(self) -> list[dict]:
        with self._lock:
            return list(self.messages)

    def find(self, type_name: str, pred=lambda m: True) -> list[dict]:
        return [m for m in self.snapshot() if m.get("type") == type_name and pred(m)]

    def wait_for(self, type_name: str, pred=lambda m: True, timeout: float = 20.0) -> dict:
        return wait_until(lambda: (self.find(type_name, pred) or [None])[-1], timeout)

    def gui_uuid(self, label: str, type_name: str | None = None, timeout: float = 20.0) -> str:
        """The uuid of a GUI element this client was sent, by label."""
        def look():
            for m in self.snapshot():
                props = m.get("props")
                if m.get("type", "").startswith("Gui") and isinstance(props, dict) and props.get("label") == label \
                        and (type_name is None or m["type"] == type_name) and "uuid" in m:
                    return m["uuid"]
            return None
        return wait_until(look, timeout)

    def labels(self) -> set[str]:
        return {m["props"].get("label") for m in self.snapshot()
                if m.get("type", "").startswith("Gui") and isinstance(m.get("props"), dict)}

    def scene_owner(self, name: str, timeout: float = 20.0) -> str:
        """The owner stamp of the node `name` this client was sent (its client id for client-scoped nodes)."""
        return wait_until(lambda: next((str(m.get("owner", "")) for m in self.snapshot()
                                        if m.get("name") == name and "props" in m), None), timeout)

    def position_of(self, name: str, timeout: float = 20.0) -> list[float]:
        """The last position (parent frame) the server sent for the scene node `name`."""
        def look():
            for m in reversed(self.snapshot()):
                if m.get("name") == name and m.get("type") == "SetPositionMessage":
                    return list(m["position"])
                if m.get("name") == name and isinstance(m.get("props"), dict) and "position" in m:
                    return list(m["position"])
            return None
        return wait_until(look, timeout)

    def close(self) -> None:
        # The close handshake ends the reading loop, and with it this client's event loop: wait for that (the
        # close coroutine's own future may never be resolved once the loop has stopped).
        if self._ws is not None and not self.done.is_set():
            try:
                asyncio.run_coroutine_threadsafe(self._ws.close(), self._loop)
            except RuntimeError:     # the loop just stopped by itself
                pass
        self.done.wait(5)


def message(cls_name: str, **kw):
    """An instance of viser's own message class `cls_name` (viser._messages) with these fields."""
    from viser import _messages
    cls = getattr(_messages, cls_name)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    obj = cls(**{k: v for k, v in kw.items() if k in names})
    for k, v in kw.items():
        if k not in names:
            setattr(obj, k, v)
    return obj


def wait_quiet(seconds: float) -> None:
    time.sleep(seconds)


def drag(client: ViserTestClient, name: str, owner: str, position, psi: float = 0.0) -> None:
    """A transform-gizmo drag as viser's browser client sends it: start, update at the new pose (position in the
    node's parent frame, yaw psi), end."""
    q = [math.cos(psi / 2.0), 0.0, 0.0, math.sin(psi / 2.0)]
    client.send(message("TransformControlsDragStartMessage", name=name, owner=owner))
    client.send(message("TransformControlsUpdateMessage", name=name, wxyz=q, position=list(position), owner=owner))
    client.send(message("TransformControlsDragEndMessage", name=name, owner=owner))


def click(client: ViserTestClient, uuid: str, value=True) -> None:
    """A GUI input as the browser sends it: a button press (value True) or a new value."""
    client.send(message("GuiUpdateMessage", uuid=uuid, updates={"value": value}))
