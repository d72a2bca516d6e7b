"""Foxglove live: the running mission on the Foxglove WebSocket protocol (`foxglove-sdk`), read-only.

A Foxglove client connected to ws://127.0.0.1:8765 sees exactly what a recording holds, with the same topics,
schemas (jsonschema) and JSON encodings, and `log_time` in nanoseconds of sim time, so the shipped layout
(`web/foxglove/tugswarm-layout.json`) works unchanged live and on a file:

  /config   tugswarm.Config          the run's configuration (scenario, hull, tugs, limits, gains), sent when a
                                     client subscribes (and again after a sim reset)
  /tf       foxglove.FrameTransform  world -> barge, every tick
  /control  tugswarm.Control         every tick (t, pose, pose_desired, velocity, wrenches, thrust, drag
                                     estimate, available, estop, mode, goal)
  /events   foxglove.Log             goals, refusals, e-stops, faults, operator commands (station names included)
  /scene    foxglove.SceneUpdate     hull and tugs in the barge frame: when a client subscribes, and on changes

Read-only: the server advertises no capability (no client publishing, no services, no parameters), so nothing a
Foxglove client sends can change the mission. The protocol has no credential: anyone who can open the port sees
all of the above. It therefore listens on loopback only; beyond loopback only with `allow_remote` (serve's
`--allow-remote` rules), and then it is unauthenticated telemetry for the whole network segment.

Never slows a tick: the loop's per-tick records (the very calls the Recorder gets: `control`, `event`, `scene`)
land in a `LiveSink` that only appends a tuple to a bounded deque (O(1), no lock, no encoding, no I/O). A
publisher thread of its own encodes (the recording's own message builders) and logs to the SDK, whose Rust
server sends on its own threads. When the publisher falls behind, the oldest ticks are dropped (counted in
`stats()["dropped"]`); events and scene updates are kept (a bounded queue of their own). With no client
subscribed to a topic, nothing is encoded for it.

Wiring (see `FoxgloveLive`): the loop feeds `live.sink` through a tap in ControlLoop._record, or, with no change
to the loop, `live.tee(recorder)` wraps the recorder the loop writes to.
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from console.door.auth import is_loopback

from .schema import (
    CONFIG_SCHEMA,
    CONTROL_SCHEMA,
    ENVIRONMENT_SCHEMA,
    FRAME_TRANSFORM_SCHEMA,
    LOG_SCHEMA,
    ROUTE_SCHEMA,
    SCENE_UPDATE_SCHEMA,
    TOPIC_CONFIG,
    TOPIC_CONTROL,
    TOPIC_ENVIRONMENT,
    TOPIC_EVENTS,
    TOPIC_ROUTE,
    TOPIC_ROUTE_LINES,
    TOPIC_SCENE,
    TOPIC_TF,
    control_message,
    encode_json,
    environment_message,
    log_message,
    route_lines,
    route_message,
    scene_update,
    tf_message,
)

if TYPE_CHECKING:
    import foxglove  # for annotations only: the SDK is imported when the server starts

__all__ = ["DEFAULT_PORT", "SUBPROTOCOL", "FoxgloveError", "FoxgloveLive", "LiveSink", "TeeRecorder"]

DEFAULT_PORT = 8765
#: what foxglove-sdk's server answers to (the ws-protocol v1 messages; the app also offers foxglove.websocket.v1)
SUBPROTOCOL = "foxglove.sdk.v1"

_CONTROL, _EVENT, _SCENE, _RESEND, _ENV, _ROUTE = 0, 1, 2, 3, 4, 5


class FoxgloveError(Exception):
    """A start-up problem (port busy, host beyond loopback without allow_remote): one line."""


def _lists(v) -> list:
    return v.tolist() if hasattr(v, "tolist") else list(v)


def _plain(v: Any) -> Any:
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


class LiveSink:
    """The producer side: the Recorder's `control` / `event` / `scene` signatures, each an O(1) append. Never
    raises into the loop, never blocks: when full, the oldest tick is dropped."""

    def __init__(self, ticks_max: int = 512, others_max: int = 10_000) -> None:
        self._ticks: collections.deque = collections.deque(maxlen=ticks_max)
        self._others: collections.deque = collections.deque(maxlen=others_max)
        self.offered = 0

    def control(self, t, pose, pose_desired, velocity, wrench_command, wrench_allocated, thrust, drag_estimate,
                **extra) -> None:
        self.offered += 1
        self._ticks.append((t, _lists(pose), _lists(pose_desired), _lists(velocity), _lists(wrench_command),
                            _lists(wrench_allocated), _lists(thrust), _lists(drag_estimate),
                            {k: _plain(v) for k, v in extra.items()} if extra else None))

    def event(self, t, message: str, *, kind: str = "info", level: int | str = 2) -> None:
        self._others.append((_EVENT, float(t), str(message), str(kind), level if isinstance(level, int) else 2))

    def scene(self, t, hull, tugs) -> None:
        self._others.append((_SCENE, float(t), _plain(hull), [dict(x) for x in tugs]))

    def environment(self, t, env: dict, true_load=None) -> None:
        self._others.append((_ENV, float(t), environment_message(t, env, true_load)))

    def route(self, t, state: dict) -> None:
        self._others.append((_ROUTE, float(t), _plain(state)))


class TeeRecorder:
    """A recorder that also feeds a LiveSink: what the loop writes reaches both. Every other attribute is the
    wrapped Recorder's (path, stats, closed, close). `recorder=None`: feed the sink only (serve --no-record)."""

    def __init__(self, recorder, sink: LiveSink) -> None:
        self._rec = recorder
        self._sink = sink

    def control(self, *args, **kw) -> None:
        self._sink.control(*args, **kw)
        if self._rec is not None:
            self._rec.control(*args, **kw)

    def event(self, *args, **kw) -> None:
        self._sink.event(*args, **kw)
        if self._rec is not None:
            self._rec.event(*args, **kw)

    def scene(self, *args, **kw) -> None:
        self._sink.scene(*args, **kw)
        if self._rec is not None:
            self._rec.scene(*args, **kw)

    def route(self, *args, **kw) -> None:
        self._sink.route(*args, **kw)
        if self._rec is not None and hasattr(self._rec, "route"):
            self._rec.route(*args, **kw)

    def environment(self, *args, **kw) -> None:
        self._sink.environment(*args, **kw)
        if self._rec is not None and hasattr(self._rec, "environment"):
            self._rec.environment(*args, **kw)

    @property
    def closed(self) -> bool:
        return self._rec.closed if self._rec is not None else False

    def close(self) -> None:
        if self._rec is not None:
            self._rec.close()

    def stats(self) -> dict:
        return self._rec.stats() if self._rec is not None else {"queued": 0}

    @property
    def path(self):
        return getattr(self._rec, "path", None)

    def __getattr__(self, name):  # anything else the loop or API asks of a Recorder
        if self._rec is None:
            raise AttributeError(name)
        return getattr(self._rec, name)


class FoxgloveLive:
    """`FoxgloveLive(loop, port=8765, host="127.0.0.1", config=...).start()` ... `.stop()`.

    `loop`: the ControlLoop (its snapshot gives the first /scene; its rate the publisher's pace); `config`: the
    recording's /config dict (default: the scenario's dict with rate_hz and mode "serve"); `port` 0 = any
    free port (`.port` tells which). `sink` is what the loop feeds (or `tee(recorder)`)."""

    def __init__(self, loop=None, port: int = DEFAULT_PORT, host: str = "127.0.0.1", *, config: dict | None = None,
                 allow_remote: bool = False, name: str = "tugswarm", ticks_max: int = 512,
                 message_backlog: int = 1024) -> None:
        if not is_loopback(host) and not allow_remote:
            raise FoxgloveError(f"--foxglove on {host} is beyond loopback: the Foxglove protocol has no credential, "
                                f"so every client that reaches it sees the whole mission; add --allow-remote to "
                                f"expose it (or use an SSH tunnel to 127.0.0.1)")
        if not 0 <= int(port) <= 65535:
            raise FoxgloveError(f"--foxglove port must be 0-65535, got {port}")
        self.loop = loop
        self.host, self._port, self.name = host, int(port), name
        self.config = config
        self.sink = LiveSink(ticks_max=ticks_max)
        self._backlog = int(message_backlog)
        self._server: foxglove.WebSocketServer | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._published = 0
        self._last_t = None
        self._scene: dict | None = None
        self._route: tuple | None = None      # the latest route change: (SceneUpdate, /route message, log ns)
        self._subs: dict[int, set[int]] = {}   # client id -> subscribed channel ids (SDK thread)

    # Wiring -----------------------------------------------------------------------------------------------
    def tee(self, recorder) -> TeeRecorder:
        """Wrap the loop's recorder (or None) so the loop's records also reach this feed."""
        return TeeRecorder(recorder, self.sink)

    def attach(self, loop) -> FoxgloveLive:
        """Install the tee on a running loop: its current recorder and every one its factory opens later.
        (Without a recorder, e.g. --no-record, use `ControlLoop(recorder=live.tee(None),
        recorder_factory=lambda: live.tee(None))` or the loop tap instead.)"""
        self.loop = loop
        if loop.recorder is not None and not isinstance(loop.recorder, TeeRecorder):
            loop.recorder = self.tee(loop.recorder)
        f = loop.recorder_factory
        if f is not None and not getattr(f, "_foxglove_tee", False):
            loop.recorder_factory = _TeedFactory(self, f)
        return self

    # Life ---------------------------------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return self._server.port if self._server is not None else self._port

    @property
    def url(self) -> str:
        h = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{h}:{self.port}"

    def start(self) -> FoxgloveLive:
        import foxglove  # lazy: only with serve --foxglove

        self._ctx = foxglove.Context()
        ch = {}
        for topic, schema in ((TOPIC_CONFIG, CONFIG_SCHEMA), (TOPIC_TF, FRAME_TRANSFORM_SCHEMA),
                              (TOPIC_CONTROL, CONTROL_SCHEMA), (TOPIC_EVENTS, LOG_SCHEMA),
                              (TOPIC_SCENE, SCENE_UPDATE_SCHEMA), (TOPIC_ENVIRONMENT, ENVIRONMENT_SCHEMA),
                              (TOPIC_ROUTE, ROUTE_SCHEMA), (TOPIC_ROUTE_LINES, SCENE_UPDATE_SCHEMA)):
            ch[topic] = foxglove.Channel(topic, schema=foxglove.Schema(name=schema["title"], encoding="jsonschema",
                                                                       data=encode_json(schema)),
                                         message_encoding="json", context=self._ctx)
        self._ch = ch
        listener = _Listener(self)
        try:
            self._server = foxglove.start_server(name=self.name, host=self.host, port=self._port, capabilities=[],
                                                 server_listener=listener,  # type: ignore[arg-type]
                                                 # (the SDK's ServerListener Protocol lists every callback, but
                                                 # it calls only those of advertised capabilities: none here)
                                                 supported_encodings=[],
                                                 context=self._ctx, message_backlog_size=self._backlog)
        except Exception as e:  # the SDK raises RuntimeError/OSError-like errors for a busy port
            raise FoxgloveError(f"--foxglove port {self._port} on {self.host} is not available ({e}); choose "
                                f"another with --foxglove PORT") from None
        self._scene = self._initial_scene()
        self._thread = threading.Thread(target=self._run, name="foxglove-live", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        if self._server is not None:
            try:
                self._server.stop()
            except Exception:
                pass
        for c in getattr(self, "_ch", {}).values():
            try:
                c.close()
            except Exception:
                pass

    def __enter__(self) -> FoxgloveLive:
        return self.start() if self._server is None else self

    def __exit__(self, *exc) -> None:
        self.stop()

    def stats(self) -> dict:
        s = self.sink
        return {"offered": s.offered, "published": self._published,
                "dropped": max(0, s.offered - self._published - len(s._ticks)), "clients": sum(1 for v in list(self._subs.values()) if v)}

    # Publisher thread ---------------------------------------------------------------------------------------
    def _config(self) -> dict:
        if self.config is not None:
            return self.config
        lp = self.loop
        if lp is None:
            return {}
        return lp.scenario.to_dict() | {"rate_hz": lp.rate_hz, "mode": "serve"}

    def _initial_scene(self) -> dict | None:
        lp = self.loop
        if lp is None:
            return None
        s = lp.snapshot
        tugs = [{k: getattr(t, k) for k in ("id", "x", "y", "alpha_deg", "u_max", "enabled")} |
                ({"name": t.name} if getattr(t, "name", None) else {}) for t in s.tugs]
        return scene_update(s.t, [list(p) for p in s.hull], tugs)

    def _resend(self, topic: str) -> None:
        """Called from the SDK's thread when a client subscribes: the publisher sends the latched message."""
        self.sink._others.append((_RESEND, topic))

    def _now_ns(self) -> int:
        t = self._last_t if self._last_t is not None else (self.loop.snapshot.t if self.loop is not None else 0.0)
        return int(round(max(0.0, t) * 1e9))

    def _send_config(self) -> None:
        if self._ch[TOPIC_CONFIG].has_sinks():
            self._ch[TOPIC_CONFIG].log(encode_json(self._config()), log_time=self._now_ns())

    def _send_scene(self) -> None:
        if self._scene is not None and self._ch[TOPIC_SCENE].has_sinks():
            self._ch[TOPIC_SCENE].log(encode_json(self._scene), log_time=self._now_ns())
        self._send_route()

    def _send_route(self) -> None:
        """The latest route change on /route and /route_lines (again to a client that just subscribed)."""
        if self._route is None:
            return
        lines, msg, ns = self._route
        if self._ch[TOPIC_ROUTE].has_sinks():
            self._ch[TOPIC_ROUTE].log(encode_json(msg), log_time=ns)
        if self._ch[TOPIC_ROUTE_LINES].has_sinks():
            self._ch[TOPIC_ROUTE_LINES].log(encode_json(lines), log_time=ns)

    def _run(self) -> None:
        ticks, others = self.sink._ticks, self.sink._others
        ch_ctl, ch_tf, ch_ev, _ch_sc = (self._ch[t] for t in (TOPIC_CONTROL, TOPIC_TF, TOPIC_EVENTS, TOPIC_SCENE))
        ch_env = self._ch[TOPIC_ENVIRONMENT]
        rate = getattr(self.loop, "rate_hz", 50.0) or 50.0
        poll = min(0.01, 0.5 / rate)
        while not self._stop.is_set():
            try:
                busy = False
                while others:
                    busy = True
                    item = others.popleft()
                    kind = item[0]
                    if kind == _EVENT:
                        _, t, msg, k, level = item
                        if ch_ev.has_sinks():
                            ns = int(round(t * 1e9))
                            ch_ev.log(encode_json(log_message(ns, msg, k, level)), log_time=ns)
                    elif kind == _SCENE:
                        _, t, hull, tugs = item
                        self._scene = scene_update(t, hull, tugs)
                        self._send_scene()
                    elif kind == _ENV:
                        if ch_env.has_sinks():
                            ns = int(round(item[1] * 1e9))
                            ch_env.log(encode_json(item[2]), log_time=ns)
                    elif kind == _ROUTE:
                        ns = int(round(item[1] * 1e9))
                        self._route = (route_lines(item[1], item[2]), route_message(item[1], item[2]), ns)
                        self._send_route()
                    elif item[1] == TOPIC_CONFIG:
                        self._send_config()
                    else:
                        self._send_scene()
                while ticks:
                    busy = True
                    t, pose, pd, vel, wc, wa, u, drag, extra = ticks.popleft()
                    self._published += 1
                    if self._last_t is not None and t < self._last_t - 1e-9:
                        # A sim reset: a new timeline. Clients drop what they had and get config and scene again.
                        self._last_t = t
                        self._server.clear_session()
                        self._send_config()
                        self._send_scene()
                    self._last_t = t
                    ns = int(round(t * 1e9))
                    if ch_ctl.has_sinks():
                        ch_ctl.log(encode_json(control_message(t, pose, pd, vel, wc, wa, u, drag, extra)),
                                   log_time=ns)
                    if ch_tf.has_sinks():
                        ch_tf.log(encode_json(tf_message(ns, pose)), log_time=ns)
                if not busy:
                    self._stop.wait(poll)
            except Exception:  # a publishing fault never reaches the loop; keep going
                self._stop.wait(poll)


class _TeedFactory:
    """A loop's recorder factory whose recorders are teed; marked so a second attach() does not tee twice."""

    _foxglove_tee = True

    def __init__(self, live: FoxgloveLive, factory: Callable[[], Any]) -> None:
        self.live, self.factory = live, factory

    def __call__(self):
        return self.live.tee(self.factory())


class _Listener:
    """The SDK's ServerListener: a subscription to /config or /scene re-sends the latest one (to every subscriber
    of that topic: the Foxglove protocol has no per-client send in the SDK). Nothing else is handled."""

    def __init__(self, live: FoxgloveLive) -> None:
        self.live = live

    def on_subscribe(self, client, channel) -> None:
        self.live._subs.setdefault(client.id, set()).add(channel.id)
        if channel.topic in (TOPIC_CONFIG, TOPIC_SCENE):
            self.live._resend(channel.topic)

    def on_unsubscribe(self, client, channel) -> None:
        subs = self.live._subs.get(client.id)
        if subs is not None:
            subs.discard(channel.id)
            if not subs:
                self.live._subs.pop(client.id, None)

    def on_client_advertise(self, client, channel) -> None:
        pass

    def on_client_unadvertise(self, client, client_channel_id) -> None:
        pass

    def on_message_data(self, client, client_channel_id, data) -> None:
        pass

