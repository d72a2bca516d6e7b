"""Replay of a recording in the operator scene: the same `SceneView` drawing code as the live console.

`ReplaySource` turns a recording into Snapshot-like states at any time t, reading only a window of /control
around t through the MCAP index (a one-hour file opens and seeks in tens of milliseconds); `Replayer` adds the
timeline (slider, play/pause, speed 0.1x-20x, jumps to events) to a viser GUI and draws the state at the
playback time. `tugswarm replay FILE.mcap` runs one on its own viewer; the live console's viewer loads one with
POST /api/replay/{name}.
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from pathlib import Path

import numpy as np

from console.recording import TOPIC_CONTROL, TOPIC_ROUTE, Recording
from console.state import Snapshot, TugState, tug_arrays
from engine import closure_margin, force_closure
from engine.metrics import SATURATION

__all__ = ["SPEEDS", "ReplaySource", "Replayer"]

SPEEDS = (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
_WINDOW_S = 10.0  # /control read per cache fill


class ReplaySource:
    """States of a recording at any time t (the last tick at or before t)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.rec = Recording.open(self.path)
        self.config = self.rec.config or {}
        self.name = self.path.name
        self.damaged = self.rec.damaged
        self.events = self.rec.events()
        self._layouts = self._read_layouts()
        # The route's records (/route, on every change): the one in force at t is drawn with the barge.
        self._routes = [(t, m) for t, m in self.rec.messages(TOPIC_ROUTE)]
        self._route_t = [t for t, _ in self._routes]
        self._win: tuple[float, float] | None = None
        self._times: list[float] = []
        self._msgs: list[dict] = []
        self._closure_cache: dict = {}
        self._seq = 0
        t0 = self.rec.start_s or 0.0
        first = next(self.rec.messages(TOPIC_CONTROL, t0, t0 + 5.0), None) or next(self.rec.messages(TOPIC_CONTROL), None)
        if first is None:
            raise ValueError(f"{self.path}: no /control messages to replay")
        self.start_s = float(first[1]["t"])
        self.end_s = float(self.rec.end_s if self.rec.end_s is not None else self.start_s)
        self._last_control_end()
        m = self.config.get("mission") or {}
        self._default_goal = tuple(m["goal"]) if "goal" in m else None
        self._plan = None

    def _last_control_end(self) -> None:
        # end_s spans every topic; the last /control message bounds the timeline.
        lo = max(self.start_s, self.end_s - 2.0)
        last = None
        for t, _m in self.rec.messages(TOPIC_CONTROL, lo, None):
            last = t
        if last is not None:
            self.end_s = float(last)

    def _read_layouts(self) -> list[tuple[float, list[dict]]]:
        # Ids and names per column (a recording made before tug ids reads its layout indices as index + 1).
        return self.rec.layouts()

    def layout_at(self, t: float) -> list[dict]:
        i = bisect.bisect_right([a for a, _ in self._layouts], t + 1e-9) - 1
        return self._layouts[max(i, 0)][1]

    def _fill(self, t: float) -> None:
        a = max(self.start_s, t - 0.5 * _WINDOW_S)
        b = a + _WINDOW_S
        msgs = list(self.rec.messages(TOPIC_CONTROL, a, b + 1e-9))
        self._times = [m[0] for m in msgs]
        self._msgs = [m[1] for m in msgs]
        self._win = (a, b)

    def message_at(self, t: float) -> dict:
        t = min(max(t, self.start_s), self.end_s)
        if self._win is None or not (self._win[0] <= t <= self._win[1]) or not self._times:
            self._fill(t)
        i = bisect.bisect_right(self._times, t + 1e-9) - 1
        return self._msgs[max(i, 0)]

    def trail(self, t: float, seconds: float = 60.0, step: int = 10) -> np.ndarray:
        """The path over the last `seconds` before t (for a seek, the trail is rebuilt from the file)."""
        pts = [m["pose"][:2] for _, m in self.rec.messages(TOPIC_CONTROL, max(self.start_s, t - seconds), t + 1e-9)]
        return np.array(pts[::step] + pts[-1:], dtype=float).reshape(-1, 2)

    def state_at(self, t: float) -> Snapshot:
        m = self.message_at(t)
        tugs_cfg = self.layout_at(float(m["t"]))
        thrust = list(m.get("thrust") or [])
        avail = m.get("available")
        n = len(tugs_cfg)
        if avail is None or len(avail) != n:
            avail = [True] * n
        tugs = []
        for i, tg in enumerate(tugs_cfg):
            u = float(thrust[i]) if i < len(thrust) and thrust[i] is not None else 0.0
            u_max = float(tg.get("u_max") or max([*thrust, 1.0]))
            tid = int(tg.get("id", i + 1))
            tugs.append(TugState(tid, float(tg["x"]), float(tg["y"]),
                                 math.degrees(math.atan2(tg["y"], tg["x"])), float(tg["alpha_deg"]), u_max, u,
                                 bool(u >= u_max * SATURATION), bool(tg.get("enabled", True)), "replay",
                                 bool(avail[i]), name=str(tg.get("name") or f"tug-{tid}")))
        key = tuple((t_.x, t_.y, t_.alpha_deg, t_.available) for t_ in tugs)
        if key not in self._closure_cache:
            B, _, mask = tug_arrays(tugs)
            ok = bool(mask.any() and force_closure(B[:, mask]))
            self._closure_cache[key] = (ok, closure_margin(B[:, mask]) if mask.any() else 0.0)
        closure, margin = self._closure_cache[key]
        goal = m.get("goal", self._default_goal)
        k = bisect.bisect_right(self._route_t, float(m["t"]) + 1e-9) - 1
        route = None
        if k >= 0:
            rm = self._routes[k][1]
            route = {key: rm.get(key) for key in ("name", "state", "leg", "legs", "distance_to_go_m", "eta_s")}
        estop = bool(m.get("estop", False))
        alarms = (("E-STOP latched",) if estop else ()) + (() if closure else ("no force closure",))
        self._seq += 1
        return Snapshot.at(
            float(m["t"]), tuple(m["pose"]), pose_desired=tuple(m["pose_desired"]),
            velocity=tuple(m["velocity"]), goal=None if goal is None else tuple(goal),
            mode=str(m.get("mode", "replay")), estop=estop, wrench_command=tuple(m["wrench_command"]),
            wrench_allocated=tuple(m["wrench_allocated"]), drag_estimate=tuple(m["drag_estimate"]),
            tugs=tuple(tugs), closure=closure, closure_margin=float(margin), alarms=alarms, plan=self._plan,
            route=route,
            hull=tuple(map(tuple, (self.config.get("hull") or {}).get("polygon") or ())), seq=self._seq)


class Replayer:
    """Plays a ReplaySource into a SceneView, with its timeline controls in the viser GUI."""

    def __init__(self, source: ReplaySource, view, *, rate_hz: float = 20.0, on_exit=None, on_draw=None) -> None:
        """`on_draw(state, jumped)`: called after each drawn state (e.g. a client's camera following the barge;
        `jumped`: the first draw or a seek)."""
        self.source = source
        self.on_draw = on_draw
        self._first = True
        self.view = view
        self.rate_hz = float(rate_hz)
        self.t = source.start_s
        self.playing = False
        self.speed = 1.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._dirty = True
        self._seeked = False
        # One draw at a time, reading the time inside: a draw that read an older seek can no longer land after
        # the draw of a newer one (the replay thread and a caller of draw_once both draw; ReplaySource's window
        # cache is not thread-safe either).
        self._draw_lock = threading.Lock()
        self._build_gui(on_exit)

    # GUI --------------------------------------------------------------------------------------------------
    def _build_gui(self, on_exit) -> None:
        gui = self.view.gui  # the view's target: the whole server, or one client (replay in that client only)
        src = self.source
        with gui.add_folder("Replay", order=5) as folder:
            self.folder = folder
            self.title = gui.add_markdown(f"**Replaying** `{src.name}`" + (" (damaged: recovered what was readable)"
                                                                          if src.damaged else ""))
            step = 0.01 if src.end_s - src.start_s < 600 else 0.1
            self.slider = gui.add_slider("time (s)", float(src.start_s), float(max(src.end_s, src.start_s + step)),
                                         step, float(src.start_s))
            self.play_btn = gui.add_button("Play")
            self.speed_dd = gui.add_dropdown("speed", [f"{s:g}x" for s in SPEEDS], initial_value="1x")
            labels = [f"{e['t']:.1f} s [{e['kind']}] {e['message'][:50]}" for e in src.events
                      if e["kind"] not in ("info",)]
            self._event_times = [e["t"] for e in src.events if e["kind"] not in ("info",)]
            self.events_dd = gui.add_dropdown("jump to event", labels or ["(no events)"],
                                              initial_value=(labels or ["(no events)"])[0])
            self.jump_btn = gui.add_button("Jump")
            self.exit_btn = gui.add_button("Back to live") if on_exit is not None else None

        async def on_slider(ev):
            if ev.client is not None:
                self.seek(float(self.slider.value))

        async def on_play(ev):
            self.toggle()

        async def on_speed(ev):
            self.set_speed(float(self.speed_dd.value.rstrip("x")))

        async def on_jump(ev):
            labels = list(self.events_dd.options)
            if self._event_times and self.events_dd.value in labels:
                self.seek(self._event_times[labels.index(self.events_dd.value)])

        self.slider.on_update(on_slider)
        self.play_btn.on_click(on_play)
        self.speed_dd.on_update(on_speed)
        self.jump_btn.on_click(on_jump)
        if self.exit_btn is not None:
            async def on_exit_click(ev):
                on_exit()
            self.exit_btn.on_click(on_exit_click)

    # Control (any thread) -----------------------------------------------------------------------------------
    def seek(self, t: float) -> None:
        with self._lock:
            self.t = min(max(float(t), self.source.start_s), self.source.end_s)
            self._dirty = True
            self._seeked = True

    def toggle(self) -> None:
        with self._lock:
            if not self.playing and self.t >= self.source.end_s:
                self.t = self.source.start_s
            self.playing = not self.playing
            self._dirty = True

    def set_speed(self, speed: float) -> None:
        if not (SPEEDS[0] <= speed <= SPEEDS[-1]):
            raise ValueError(f"speed must be {SPEEDS[0]}x-{SPEEDS[-1]}x, got {speed}")
        with self._lock:
            self.speed = float(speed)

    # Drawing ------------------------------------------------------------------------------------------------
    def draw_once(self) -> Snapshot:
        """Draw the state at the current playback time (the latest seek wins; any thread)."""
        with self._draw_lock:
            with self._lock:
                t = self.t
                seeked = self._seeked
                self._seeked = False
                self._dirty = False
            state = self.source.state_at(t)
            jumped, self._first = seeked or self._first, False
            if seeked:  # a jump: restart the trail rather than drawing a line across the jump
                self.view.reset_history()
            with self.view.atomic():
                self.view.draw(state, text_now=jumped)
        if self.on_draw is not None:
            try:
                self.on_draw(state, jumped)
            except Exception:  # a client that left: the replay itself goes on
                pass
        return state

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        last = time.monotonic()
        last_ui = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                if self.playing:
                    self.t += self.speed * (now - last)
                    if self.t >= self.source.end_s:
                        self.t, self.playing = self.source.end_s, False
                    self._dirty = True
                dirty, playing, t = self._dirty, self.playing, self.t
                self._dirty = False
            last = now
            if dirty:
                self.draw_once()
            if now - last_ui > 0.25:
                last_ui = now
                label = "Pause" if playing else "Play"
                if self.play_btn.label != label:
                    self.play_btn.label = label
                if abs(float(self.slider.value) - t) > 0.05:  # follow playback and programmatic seeks
                    self.slider.value = round(t, 2)
            self._stop.wait(period)

    def start(self) -> Replayer:
        self.draw_once()
        self._thread = threading.Thread(target=self._run, name="replay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2)
        try:
            self.folder.remove()
        except Exception:
            pass
