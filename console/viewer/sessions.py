"""`LiveScene`: the live console view of a ControlLoop, one `ClientView` per connected viewer client (authorized
by a one-time ticket from the front door, or a watcher), and the update thread that draws the loop's snapshots."""

from __future__ import annotations

import contextlib
import io
import queue
import secrets
import threading
import time
import traceback
from collections import deque
from concurrent.futures import Future
from typing import Any

import numpy as np
import viser

from console.loop.commands import Refused
from console.loop.gateway import CommandGateway
from console.recording.store import RecordingStore

from .capability import SceneCache
from .controls import ClientView
from .door import guard_scene
from .drawing import _MISSING, SceneError, _Missing
from .fleet import fleet_answer
from .replay import ReplaySource
from .sessions_conn import _browser_bypass, _embedded_of, _request_path, _ticket_of

__all__ = ["LiveScene", "SceneError", "start_viser"]


def start_viser(host: str, port: int, label: str, pose) -> viser.ViserServer:
    """The one viser start-up (live scene and standalone replay): no banner (the console prints the URL itself),
    a busy port is an error (viser would silently move to another), the first camera looks at `pose`."""
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
    actual = server.get_port()
    if port != 0 and actual != port:
        server.stop()
        raise SceneError(f"viewer port {port} on {host} is busy (viser would have moved to {actual}); "
                         f"free it or choose another viewer port")
    try:
        server.initial_camera.position = (float(pose[0]) + 0.3, float(pose[1]) - 1.3, 2.4)
        server.initial_camera.look_at = (float(pose[0]) + 0.3, float(pose[1]), 0.0)
    except Exception:  # a viser without initial_camera: keep the client's default
        pass
    return server


class LiveScene:
    """The live console view of a ControlLoop: one ClientView per connected viewer client. Construct (binds
    viser to `host`:`port`, 0 = any free port; keep it on loopback behind `console.door.relay`), `start()`
    the update thread, `stop()` both. Callbacks only enqueue commands; refusals come back as notifications."""

    def __init__(self, loop, host: str = "127.0.0.1", port: int = 8080, *, rate_hz: float = 25.0,
                 label: str = "Tugswarm", follow: bool = True, recordings_dir=None,
                 ticket_ttl_s: float = 10.0, gateway=None) -> None:

        self.loop = loop
        #: how every client's commands reach the loop (console/loop/gateway.py: the REST API's policy too)
        self.gateway = gateway if gateway is not None else CommandGateway(loop)
        self.rate_hz = float(rate_hz)
        self.host = host
        self.ticket_ttl_s = float(ticket_ttl_s)
        self.cache = SceneCache()
        self._follow = bool(follow)
        self._results: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.notices: deque = deque(maxlen=50)  # (title, body) of notifications sent to any client, newest last
        self._draw_us: deque[float] = deque(maxlen=2000)
        self._draw_n: deque[int] = deque(maxlen=2000)
        self._tickets: dict[str, tuple[str, float]] = {}
        self._lock = threading.Lock()            # views, tickets
        self._views: dict[int, ClientView] = {}
        self._gone: set[int] = set()             # clients that left while their view was being built
        self.rec_store = None
        if recordings_dir is not None:
            self.rec_store = RecordingStore(recordings_dir)
        sc = loop.scenario
        snap = loop.snapshot
        self.extent = self._extent(sc, snap)
        server = start_viser(host, port, label, snap.pose)
        self.server = server
        self.port = server.get_port()
        try:
            self.door = guard_scene(self)   # viser's internal port admits only what the front door relays
            # Plain `def`: viser runs them in its thread pool, so building a view never blocks its event loop.
            server.on_client_connect(self._on_connect)
            server.on_client_disconnect(self._on_disconnect)
        except BaseException:
            server.stop()
            raise

    @staticmethod
    def _extent(sc, snap) -> tuple[float, float, float, float]:
        if sc.workspace is not None:
            a, b, c, d = sc.workspace
            m = 0.1 * max(b - a, d - c)
            return (a - m, b + m, c - m, d + m)
        pts = [tuple(sc.mission.start[:2]), tuple(snap.pose[:2])]
        if getattr(sc.mission, "goal", None) is not None:
            pts.append(tuple(sc.mission.goal[:2]))
        p = np.array(pts, dtype=float)
        lo, hi = p.min(axis=0) - 20.0, p.max(axis=0) + 20.0
        return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))

    # Tickets and clients ------------------------------------------------------------------------------------
    def issue_ticket(self, station: str) -> str:
        """A one-time ticket for a viewer connection of `station` (the front door checked the credential):
        random, single use, valid for `ticket_ttl_s` (about 10 s)."""
        if not isinstance(station, str) or not station:
            raise ValueError("a ticket needs a station")
        t = secrets.token_urlsafe(24)
        now = time.monotonic()
        with self._lock:
            for k in [k for k, (_, exp) in self._tickets.items() if exp < now]:
                del self._tickets[k]
            if len(self._tickets) > 1000:  # a flood of unredeemed tickets: drop the oldest
                for k in list(self._tickets)[:500]:
                    del self._tickets[k]
            self._tickets[t] = (station, now + self.ticket_ttl_s)
        return t

    def _redeem(self, ticket: str | None) -> str | None:
        if not ticket:
            return None
        with self._lock:
            entry = self._tickets.pop(ticket, None)
        if entry is None or entry[1] < time.monotonic():
            return None
        return entry[0]

    def _on_connect(self, client) -> None:
        station = self._redeem(_ticket_of(_request_path(self.server, client.client_id)))
        if station is None and _browser_bypass(self.server, client.client_id):
            self.notices.append(("viewer client refused", "a browser connected to viser's internal port"))
            return
        try:
            path = _request_path(self.server, client.client_id)
            cv = ClientView(self, client, station, follow=self._follow, embedded=_embedded_of(path))
            cv.draw_live(self.loop.snapshot)  # the first frame now, not at the next snapshot
            cv.on_connected()
        except Exception as e:  # e.g. the client left half way: nothing to show it
            self.notices.append(("viewer client error", f"{type(e).__name__}: {e}"))
            return
        with self._lock:
            gone = client.client_id in self._gone
            self._gone.discard(client.client_id)
            if not gone:
                self._views[client.client_id] = cv
        if gone:
            cv.close()

    def _on_disconnect(self, client) -> None:
        with self._lock:
            cv = self._views.pop(client.client_id, None)
            if cv is None:
                self._gone.add(client.client_id)
                if len(self._gone) > 10_000:
                    self._gone.clear()
        if cv is not None:
            cv.close()

    def views(self, station: str | _Missing | None = _MISSING) -> list[ClientView]:
        """The live client views (of one station when given; station=None: the watchers)."""
        with self._lock:
            vs = list(self._views.values())
        return vs if station is _MISSING else [v for v in vs if v.station == station]

    def view_of(self, client_id: int) -> ClientView | None:
        with self._lock:
            return self._views.get(client_id)

    # Replay (per client) ------------------------------------------------------------------------------------
    def replay(self, path, station: str | None = None) -> dict:
        """Replay a recording in the viewer clients of `station` (every client when None); the others stay
        live. Opens the file first (a bad one raises before any view changes). Returns what is replayed and
        the client ids showing it."""

        src = ReplaySource(path)
        targets = [v for v in self.views() if station is None or v.station == station]
        out: dict[str, Any] = {"replaying": src.name, "start_s": src.start_s, "end_s": src.end_s,
                               "damaged": src.damaged, "clients": []}
        for i, v in enumerate(targets):
            try:  # a source per client: each has its own timeline (and ReplaySource's cache is not shared)
                v.replay(source=src if i == 0 else ReplaySource(path))
                out["clients"].append(v.client_id)
            except SceneError:  # that client left meanwhile
                pass
        return out

    def end_replay(self, station: str | None = None) -> None:
        for v in self.views():
            if station is None or v.station == station:
                v.end_replay()

    @property
    def replaying(self) -> dict[int, str]:
        """client id -> the recording it replays (empty: every client is live)."""
        return {v.client_id: v.replaying for v in self.views() if v.replaying is not None}

    # The update thread --------------------------------------------------------------------------------------
    def _drain_results(self) -> None:

        while True:
            try:
                cv, kind, key, fut, what = self._results.get_nowait()
            except queue.Empty:
                return
            exc = fut.exception()
            if exc is not None:
                status = getattr(exc, "status", 500)
                reason = getattr(exc, "reason", str(exc)) if isinstance(exc, Refused) else f"{type(exc).__name__}: {exc}"
                cv.notify(f"{what}: refused ({status})", reason, color="red")
            elif kind == "fleet":   # what the tugs answered (a tug may deny an arm): said, not only on failure
                res = fut.result()
                if isinstance(res, Future):       # the loop took it; the tugs' COMMAND_ACKs are still to come
                    cv._tell_result(res, kind, key, what)
                    continue
                cv.notify(what, fleet_answer(res), color="green")
            if key is not None:
                cv.view.release(key, after_seq=self.loop.snapshot.seq)

    def notify(self, title: str, body: str, *, color: str = "red", station: str | _Missing | None = _MISSING) -> None:
        """A notification to every client (or those of one station)."""
        self.notices.append((title, body))
        for v in self.views(station):
            try:
                v.client.add_notification(title, body, auto_close_seconds=8.0, color=color)
            except Exception:  # a client that just left
                pass

    def update_once(self) -> int:
        """Process results and draw the latest snapshot into every live client view once (the update thread's
        step; tests call it). Returns the handle updates made."""
        self._drain_results()
        snap = self.loop.snapshot
        total = 0
        t0 = time.perf_counter()
        for v in self.views():
            try:
                total += v.draw_live(snap)
            except Exception as e:  # one client (e.g. just leaving) must not stop the others' updates
                if not v.closed:
                    self.notices.append(("scene update error", f"client {v.client_id}: {type(e).__name__}: {e}"))
        dt = (time.perf_counter() - t0) * 1e6
        if total:
            self._draw_us.append(dt)
            self._draw_n.append(total)
        return total

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        nxt = time.perf_counter()
        last_seq = -1
        last_n = -1
        while not self._stop.is_set():
            try:
                seq = self.loop.snapshot.seq
                with self._lock:
                    n = len(self._views)
                if seq != last_seq or n != last_n or not self._results.empty():
                    last_seq, last_n = seq, n
                    self.update_once()
            except Exception as e:  # the view must not die on one bad state
                traceback.print_exc()
                self.notices.append(("scene update error", f"{type(e).__name__}: {e}"))
            nxt += period
            d = nxt - time.perf_counter()
            if d > 0:
                self._stop.wait(d)
            else:
                nxt = time.perf_counter()

    def start(self) -> LiveScene:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="scene-update", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        for v in self.views():
            v.close()
        self.server.stop()

    def stats(self) -> dict:
        """Cost of the scene updates that changed something (all clients): per update (us) and per handle
        update (us), and how many clients are connected."""
        clients = len(self.views())
        if not self._draw_us:
            return {"updates": 0, "clients": clients}
        a = np.array(self._draw_us)
        n = np.array(self._draw_n, dtype=float)
        return {"updates": int(a.size), "update_us_p50": float(np.percentile(a, 50)),
                "update_us_p99": float(np.percentile(a, 99)), "update_us_mean": float(a.mean()),
                "handles_per_update": float(n.mean()), "us_per_handle": float(a.sum() / n.sum()),
                "clients": clients}
