"""`tugswarm serve`: the control loop, the REST API (uvicorn) and the Viser scene in one process."""

from __future__ import annotations

import gc
import json
import os
import random
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import uvicorn

from console.api.app import create_app
from console.door.auth import Auth, console_hosts, is_loopback
from console.door.guard import GuardedH11Protocol
from console.live.fleet import FleetError, load_fleet
from console.live.plant import MavlinkPlant
from console.live.wire import EndpointError
from console.loop.clock import WallClock
from console.loop.control import ControlLoop
from console.loop.gateway import CommandGateway
from console.loop.watchdog import Watchdog
from console.recording.foxglove_live import FoxgloveError, FoxgloveLive
from engine import ScenarioError, load_scenario

from . import data_dir
from .door.tokenstore import TokenFileError, load_or_create, read_secret, sessions_path, write_secret
from .recording import Recorder, RecordingError, default_recording_path

if TYPE_CHECKING:
    from console.viewer.scene import LiveScene

__all__ = [
    "WEB_DIR",
    "ApiThread",
    "ServeError",
    "build",
    "close_services",
    "free_port",
    "is_loopback",
    "resolve_token",
    "serve",
    "uvicorn_config",
]

#: The dashboard's assets (package data when installed, the repository's web/ in a checkout).
WEB_DIR = data_dir("web")


class ServeError(Exception):
    """A start-up problem (busy port, bad token file, ...): printed as one line."""


def resolve_token(token_file: str | None = None, *, new_token: bool = False,
                  keep_file: str | Path | None = None) -> tuple[str, str]:
    """The API token and where it came from: $TUGSWARM_TOKEN, else `token_file`, else the token kept in the
    user's config dir (console.door.tokenstore: $XDG_CONFIG_HOME/tugswarm/token, mode 0600), generated there on
    first use and rotated by `new_token` (serve --new-token). `keep_file` overrides where it is kept."""

    env = os.environ.get("TUGSWARM_TOKEN")
    if env:
        if len(env) < 8:
            raise ServeError("TUGSWARM_TOKEN must be at least 8 characters")
        return env, "TUGSWARM_TOKEN" + (" (--new-token ignored: the environment's token wins)" if new_token else "")
    if token_file:
        try:
            tok = Path(token_file).read_text().strip()
        except OSError as e:
            raise ServeError(f"--token-file {token_file}: {e.strerror or e}") from None
        if len(tok) < 8:
            raise ServeError(f"--token-file {token_file}: the token must be at least 8 characters")
        return tok, token_file + (" (--new-token ignored: --token-file's token is used)" if new_token else "")
    try:
        return load_or_create(None if keep_file is None else Path(keep_file), new=new_token)
    except TokenFileError as e:
        raise ServeError(str(e)) from None


#: Test ports come from below the kernel's ephemeral range (32768-60999 on Linux): a port picked by binding to 0
#: can be handed out again to any socket that binds to 0 (tugsim's outbound links, a client's connect) before
#: the test binds it, which made "Address already in use" flakes.
_TEST_PORTS = (20000, 32700)


def free_port(host: str = "127.0.0.1", *, udp: bool = False, exclude: frozenset[int] | set[int] = frozenset()) -> int:
    """A port free on `host` right now for TCP (and UDP too with `udp=True`), picked at random outside the
    ephemeral range so no other socket is given it meanwhile (for tests, benchmarks and harnesses)."""
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    rng = random.SystemRandom()
    for _ in range(2000):
        p = rng.randrange(*_TEST_PORTS)
        if p in exclude:
            continue
        kinds = (socket.SOCK_STREAM, socket.SOCK_DGRAM) if udp else (socket.SOCK_STREAM,)
        socks = []
        try:
            for k in kinds:
                s = socket.socket(fam, k)
                socks.append(s)
                s.bind((host, p))
            return p
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise OSError(f"no free port on {host} in {_TEST_PORTS}")


class ConsoleServer(uvicorn.Server):
    """uvicorn's server that ends the API's open state streams as its shutdown begins: they never end by
    themselves, so the graceful shutdown would wait out its whole timeout and then cancel them with an ASGI
    traceback. They flow again when it starts (a server restarted on the same app, as the tests do)."""

    def __init__(self, config: uvicorn.Config) -> None:
        super().__init__(config)
        api = getattr(config.app, "api", config.app)   # a FrontDoor keeps the FastAPI app as .api
        self._streams: threading.Event | None = getattr(getattr(api, "state", None), "streams_stopping", None)

    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        if self._streams is not None:
            self._streams.clear()
        await super().startup(sockets=sockets)

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        if self._streams is not None:
            self._streams.set()
        await super().shutdown(sockets=sockets)


class ApiThread:
    """An ASGI app under a real uvicorn server in a background thread: `with ApiThread(app) as api: api.base`.
    For tests, benchmarks and hardware-in-the-loop harnesses; `serve` runs uvicorn in its main thread instead."""

    def __init__(self, app, host: str = "127.0.0.1", port: int | None = None, *, start_timeout_s: float = 10.0,
                 graceful_s: float = 1.0) -> None:


        self.port = free_port(host) if port is None else port
        self.base = f"http://{host}:{self.port}"
        self.server = ConsoleServer(uvicorn_config(app, host, self.port, log_level="warning",
                                                   timeout_graceful_shutdown=graceful_s))
        self.thread = threading.Thread(target=self.server.run, name="uvicorn", daemon=True)
        self.thread.start()
        t0 = time.monotonic()
        while not self.server.started:
            if time.monotonic() - t0 > start_timeout_s or not self.thread.is_alive():
                raise ServeError(f"the API server on {host}:{self.port} did not start")
            time.sleep(0.02)

    def stop(self, timeout: float = 5.0) -> None:
        self.server.should_exit = True
        self.thread.join(timeout)

    def __enter__(self) -> ApiThread:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def check_port_free(host: str, port: int, what: str) -> None:
    if port == 0:
        return
    s = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    # SO_REUSEADDR, as uvicorn binds: a port whose last connections linger in TIME_WAIT after a restart is free
    # (on Linux a port another socket listens on still refuses the bind, so a busy port is still found).
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind((host, port))
    except OSError as e:
        raise ServeError(f"{what} port {port} on {host} is not available ({e.strerror}); choose another with "
                         f"--{what}-port") from None
    finally:
        s.close()


@dataclass
class Services:
    loop: ControlLoop
    recorder: Recorder | None   # the first recording (the loop may have moved on to a new file: loop.recorder)
    scene: LiveScene | None
    app: object
    token: str
    watchdog: Watchdog | None = None
    auth: Auth | None = None
    foxglove: FoxgloveLive | None = None


def build(scenario, *, rate_hz, host, viewer_port, recordings_dir, record=True, viewer=True, token,
          allocator=None, live=None, api_port=None, allow_hosts=(), front_door=None, foxglove_port=None,
          allow_remote=False, speed=1.0, clock=None, tls=False, sessions_file=None):
    """Start the loop (and recorder, scene, watchdog); return the pieces. The caller runs uvicorn and closes them
    with `close_services` (with `live`, a console.live.fleet.Fleet, the plant is a MavlinkPlant).

    The viewer's viser server listens on loopback only (`viewer_port`, 0 = any free port); browsers and
    websocket clients reach it through the API's `/viewer/`, where the credential and Origin are checked.
    `foxglove_port` (None: off) publishes the recording's topics live to Foxglove (read-only; on loopback
    unless `host` is beyond it and `allow_remote`). `speed` runs a simulated mission that many times faster than
    real time (serve --speed: console.loop.clock.WallClock(speed)); `clock` (tests: a LockstepClock) overrides it."""


    if clock is None:
        try:
            clock = WallClock(speed)
        except ValueError as e:
            raise ServeError(f"--{e}") from None
    if live is not None and clock.speed != 1.0:
        raise ServeError(f"--speed {speed:g}: a live fleet runs in real time only (--speed is for the simulated plant)")
    plant = None
    if live is not None:
        try:
            scenario = live.apply(scenario)
            plant = MavlinkPlant(live, scenario)
        except (FleetError, EndpointError) as e:
            raise ServeError(str(e)) from None
    config = scenario.to_dict() | {"rate_hz": rate_hz, "mode": "serve", "clock": clock.kind, "speed": clock.speed} | (
        {} if live is None else {"mode": "serve-live", "fleet": live.name, "fleet_file": live.source})
    if plant is not None and isinstance(config.get("tugs"), dict):   # the fleet's ids: which tug each column is
        ids = plant.tug_identities(scenario.layout.n)
        config["tugs"] = config["tugs"] | {"ids": [i for i, _ in ids], "names": [n for _, n in ids],
                                           "system_ids": [t.system_id for t in live.tugs]}

    def new_recorder():
        # A fresh file each time: at start, after a sim reset, and when recording resumes after a failure.
        return Recorder(default_recording_path(recordings_dir, prefix=f"serve-{scenario.name}"), config)

    rec = None
    if record:
        try:
            rec = new_recorder()
        except RecordingError as e:
            if plant is not None:
                plant.close()
            raise ServeError(str(e)) from None
    loop = ControlLoop(scenario, rate_hz=rate_hz, recorder=rec, allocator=allocator, plant=plant,
                       recorder_factory=new_recorder if record else None, clock=clock)
    scene = None
    watchdog = None
    fox = None
    gateway = CommandGateway(loop)   # REST and the viewer: one way in (the watchdog joins it once it runs)
    try:
        if foxglove_port is not None:
            fox_host = host if (allow_remote and not is_loopback(host)) else "127.0.0.1"
            try:
                fox = FoxgloveLive(loop, foxglove_port, host=fox_host, config=config, allow_remote=allow_remote)
            except FoxgloveError as e:
                raise ServeError(str(e)) from None
            loop.taps.append(fox.sink)  # fed with what the recorder gets, from the loop's side, never blocking
        if viewer:
            # Here, not at the top: viser (a fifth of serve's start-up) loads only for a console with a viewer.
            from console.viewer.scene import LiveScene, SceneError

            try:
                scene = LiveScene(loop, host="127.0.0.1", port=viewer_port, recordings_dir=recordings_dir,
                                  gateway=gateway)
            except SceneError as e:
                raise ServeError(str(e)) from None
        # Everything built so far lives as long as the console: out of the cyclic GC's reach, so its full
        # collections (which pause every thread: ~100 ms over a fresh console's heap on a slow 2-core box, seconds
        # in a long-lived test process) cost only what was made since; the loop keeps its period, the links
        # their heartbeats.
        gc.freeze()
        loop.start()
        watchdog = Watchdog(loop).start()
        gateway.watchdog = watchdog
        if scene is not None:
            scene.start()
        if fox is not None:
            try:
                fox.start()
            except FoxgloveError as e:
                raise ServeError(str(e)) from None
    except BaseException:
        if fox is not None:
            fox.stop()
        if scene is not None:
            scene.stop()
        if watchdog is not None:
            watchdog.stop()
        loop.stop()
        loop.plant.close()
        loop.close_recorder()
        raise
    auth = Auth(token, hosts=console_hosts(host, tuple(allow_hosts)), ports=None if not api_port else {api_port},
                loopback_bind=is_loopback(host), tls=tls,
                on_change=None if sessions_file is None else _keeper(Path(sessions_file)))
    if sessions_file is not None:
        _restore_sessions(auth, Path(sessions_file))
    app = create_app(loop, auth=auth, require_token_for_reads=not is_loopback(host),
                     recordings_dir=Path(recordings_dir), watchdog=watchdog, scene=scene,
                     replay=None if scene is None else (lambda path, station: scene.replay(path, station=station)),
                     viewer_port=None if scene is None else (lambda: scene.port), web_dir=WEB_DIR,
                     front_door=front_door, gateway=gateway)
    return Services(loop, loop.recorder, scene, app, token, watchdog, auth, fox)


def _keeper(path: Path):
    """`Auth(on_change=...)`: the stations written to `path` (a secret file), so a restart keeps them."""
    def keep(export: dict) -> None:
        write_secret(path, json.dumps(export))
    return keep


def _restore_sessions(auth, path: Path) -> int:
    text = read_secret(path)
    if not text:
        return 0
    try:
        return auth.restore(json.loads(text))
    except ValueError:   # a torn or foreign file: everyone signs in again
        return 0


def close_services(svc: Services) -> None:
    """Stop what `build` started, in order: Foxglove, viewer, watchdog, loop, plant, recording; the stations'
    last use is kept (when they are kept at all)."""
    if svc.auth is not None:
        svc.auth.keep()
    if svc.foxglove is not None:
        svc.foxglove.stop()
    if svc.scene is not None:
        svc.scene.stop()
    if svc.watchdog is not None:
        svc.watchdog.stop()
    svc.loop.stop()
    svc.loop.plant.close()
    svc.loop.close_recorder()


def uvicorn_config(app, host: str, port: int, **kw):
    """uvicorn with the console's connection limits: request headers within 10 s (slowloris), idle keep-alive
    connections closed after 5 s, at most 128 connections at once (503 beyond)."""


    return uvicorn.Config(app, host=host, port=port, http=GuardedH11Protocol, ws="websockets-sansio",
                          timeout_keep_alive=5, limit_concurrency=128, **kw)


def serve(a) -> int:


    if not is_loopback(a.host) and not a.allow_remote:
        raise ServeError(f"--host {a.host} is beyond loopback: add --allow-remote to expose the console "
                         f"(reads then need the token too)")
    cert, key = getattr(a, "tls_cert", None), getattr(a, "tls_key", None)
    if bool(cert) != bool(key):
        raise ServeError("--tls-cert and --tls-key go together: give both (PEM files) or neither")
    for flag, f in (("--tls-cert", cert), ("--tls-key", key)):
        if f and not Path(f).is_file():
            raise ServeError(f"{flag} {f}: no such file")
    tls = bool(cert)
    if not is_loopback(a.host) and not tls:
        print("WARNING: serving beyond loopback WITHOUT TLS: the token, the session cookie and every command "
              "cross the network in clear text. Use --tls-cert FILE --tls-key FILE.", file=sys.stderr, flush=True)
    fleet = None
    if getattr(a, "live", None):
        try:
            fleet = load_fleet(a.live)
        except FleetError as e:
            raise ServeError(str(e)) from None
    try:
        sc = load_scenario(a.scenario or (fleet.scenario if fleet is not None else None) or "paper-sim")
    except ScenarioError as e:
        raise ServeError(str(e)) from None
    token, source = resolve_token(a.token_file, new_token=getattr(a, "new_token", False))
    check_port_free(a.host, a.api_port, "api")
    if not a.no_viewer:
        check_port_free("127.0.0.1", a.viewer_port, "viewer")
    svc = build(sc, rate_hz=a.rate, host=a.host, viewer_port=a.viewer_port, recordings_dir=a.recordings,
                record=not a.no_record, viewer=not a.no_viewer, token=token, allocator=a.allocator, live=fleet,
                api_port=a.api_port, allow_hosts=tuple(getattr(a, "allow_host", None) or ()),
                foxglove_port=getattr(a, "foxglove", None), allow_remote=a.allow_remote,
                speed=getattr(a, "speed", 1.0), tls=tls, sessions_file=sessions_path())
    svc.loop.environment.margin = getattr(a, "consequence_margin", 0.2)  # console.loop.consequence
    try:
        # 2 s for requests under way; open state streams end as the shutdown begins (ConsoleServer).
        cfg = uvicorn_config(svc.app, a.host, a.api_port, log_level="warning", access_log=False,
                             timeout_graceful_shutdown=2,
                             **({"ssl_certfile": cert, "ssl_keyfile": key} if tls else {}))
        try:
            if tls:
                cfg.load()      # reads the certificate and key now: a bad pair is one clear line
        except (OSError, ValueError) as e:   # ssl.SSLError is an OSError
            raise ServeError(f"--tls-cert {cert} / --tls-key {key}: {e}") from None
        server = ConsoleServer(cfg)
        h = f"[{a.host}]" if ":" in a.host else a.host
        plant = "simulated plant" if fleet is None else (
            f"live fleet {fleet.name}: {fleet.n} tugs over MAVLink, tracker {fleet.tracker.endpoint}"
            + (", signed" if fleet.signing_key is not None else ""))
        pace = "" if svc.loop.clock.speed == 1.0 else f", speed x{svc.loop.clock.speed:g} (simulated time)"
        print(f"Tugswarm console: scenario {sc.name}, {a.rate:g} Hz, {plant}{pace}", flush=True)
        sch = "https" if tls else "http"
        print(f"  dashboard & API   {sch}://{h}:{a.api_port}/        (OpenAPI: {sch}://{h}:{a.api_port}/docs)")
        if svc.scene is not None:
            print(f"  3D viewer         {sch}://{h}:{a.api_port}/viewer/   (viser inside on 127.0.0.1:{svc.scene.port})")
        if svc.foxglove is not None:
            print(f"  Foxglove live     {svc.foxglove.url}   (read-only, no credential: open it in Foxglove)")
        print(f"  token ({source}): {token}")
        print(f"  e.g. curl -X POST -H 'Authorization: Bearer {token}' -H 'Content-Type: application/json' "
              f"-d '{{\"x\": 10, \"y\": 5, \"psi_deg\": 0}}' {sch}://{h}:{a.api_port}/api/goal")
        if svc.loop.recorder is not None:
            print(f"  recording         {svc.loop.recorder.path}")
        print("Ctrl-C to stop.", flush=True)
        # uvicorn re-raises SIGTERM after its graceful shutdown; exit through the `finally` (closing the recording)
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
        # The loop, the viewer and the API share one interpreter: a 1 ms GIL switch interval (default 5 ms)
        # lets the loop thread start its tick on time while requests are served (measured: late ticks and
        # POST /api/goal p99 both lower, see benchmarks/serve.py).
        sys.setswitchinterval(0.001)
        try:
            server.run()
        except KeyboardInterrupt:
            # uvicorn re-raises the Ctrl-C it handled once its graceful shutdown is done: that is a clean stop.
            if not server.should_exit:
                raise
    finally:
        close_services(svc)
    return 0
