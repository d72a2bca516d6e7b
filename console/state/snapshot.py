"""What the loop publishes after every tick: immutable snapshots, read by the API, the viewer, the recorder and
the live taps without locks (the loop is their only writer)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

__all__ = ["IDLE_STATS", "LoopStats", "Snapshot", "TugState", "doc", "tug_arrays"]


def doc(text: str, **kw: Any) -> Any:
    """A dataclass field with its description (`field(metadata={"doc": text})`): the one place a state field is
    declared and described; the API's response models are generated from these (console.api.models)."""
    return field(metadata={"doc": text}, **kw)


@dataclass(frozen=True)
class TugState:
    id: int = doc("the tug's one identity (never its index)")
    x: float = doc("contact x, m, body frame")
    y: float = doc("contact y, m, body frame")
    theta_deg: float = doc("contact direction from the centroid, degrees")
    alpha_deg: float = doc("push direction, degrees")
    u_max: float = doc("thrust limit, N")
    thrust: float = doc("thrust this tick, N")
    saturated: bool = doc("at its thrust limit")
    enabled: bool = doc("the operator's switch (disabled tugs push nothing)")
    link: str = doc('"sim", or for live tugs "OK" / "STALE" / "LOST"')
    available: bool = doc("enabled and link healthy: in the allocation")
    # Live tugs only (None for the simulated plant):
    system_id: int | None = doc("live: its MAVLink system id", default=None)
    armed: bool | None = doc("live: armed", default=None)
    mode: str | None = doc("live: the autopilot's mode", default=None)
    packet_loss: float | None = doc("live: fraction of its packets lost", default=None)
    last_ack: str | None = doc("live: its last COMMAND_ACK", default=None)
    heartbeat_age_s: float | None = doc("live: seconds since its last heartbeat (None: never heard)", default=None)
    accepted: bool = doc("False after a loss until the operator accepts the tug back", default=True)
    name: str = doc("shown beside the id: the fleet file's name, tug-<id> for simulated tugs", default="")
    thrust_feedback: float | None = doc("N: what the plant says the tug applied over the last period (simulated "
                                        "tugs: the setpoint; None: the plant cannot tell)", default=None)

    def as_dict(self) -> dict:
        return self.__dict__.copy()


@dataclass(frozen=True)
class LoopStats:
    rate_hz: float = doc("the loop's rate, Hz")
    ticks: int = doc("ticks since the timeline began")
    late_ticks: int = doc("ticks that started late (missed ones included)")
    tick_ms_p50: float = doc("median tick time, ms")
    tick_ms_p99: float = doc("99th percentile tick time, ms")
    queue_depth: int = doc("commands waiting for the next tick")
    missed_ticks: int = doc("periods skipped when the schedule re-anchored (included in late_ticks)", default=0)
    clock: str = doc('the loop\'s clock (console.loop.clock): "wall" (real time, times `speed`) or "lockstep" '
                     '(each tick as soon as the previous one is done: tests)', default="wall")
    speed: float | None = doc("mission seconds per second of real time (serve --speed); None on the lockstep "
                              "clock", default=1.0)

    def as_dict(self) -> dict:
        return self.__dict__.copy()


#: The stats of a state no loop produced (a replayed instant, a drawing test).
IDLE_STATS = LoopStats(rate_hz=0.0, ticks=0, late_ticks=0, tick_ms_p50=0.0, tick_ms_p99=0.0, queue_depth=0)


@dataclass(frozen=True)
class Snapshot:
    """The loop's state after one tick. Immutable; angles in rad except where a name says _deg."""

    t: float
    pose: tuple
    velocity: tuple
    pose_desired: tuple
    goal: tuple | None
    mode: str               # "hold", "track", "regulate", "on_station", "estop", "safe"
    estop: bool
    wrench_command: tuple
    wrench_allocated: tuple
    drag_estimate: tuple
    tugs: tuple[TugState, ...]
    closure: bool
    closure_margin: float
    alarms: tuple[str, ...]
    plan: dict | None
    stats: LoopStats
    events: tuple[dict, ...]
    hull: tuple
    gains: dict
    plant: str
    seq: int = 0
    live: dict | None = None  # live plants: link counters, signing, tracker, safe state
    command: dict | None = None  # {"station": in command or None, "previous": ..., "since_t": ...}
    wall_time: float = 0.0       # time.time() when this snapshot was published
    alarm_list: tuple = ()       # the alarm book's active list (console.loop.alarms.Alarm.as_dict), newest first
    alarms_unacked: int = 0      # alarms and warnings in it nobody acknowledged
    alarms_version: int = 0      # changes whenever the alarm book does (a client refetches GET /api/alarms)
    # The planned path of `plan`, ((t s, x m, y m, psi rad), ...) sampled at planning time: served by GET /api/plan,
    # not in as_dict (the stream would carry it ten times a second for nothing).
    plan_path: tuple | None = None
    proposal: dict | None = None  # a suggested layout on show (ghost tugs, capability before and after)
    regrasp: dict | None = None   # the re-grasp proposed, under way, or the last one done (stations, progress)
    environment: dict | None = None  # the estimated environment (console.loop.environment.environment_public)
    # While tracking: the pose against the plan's straight track line start -> goal (engine.trajectory
    # .track_offsets), m; None otherwise.
    cross_track_m: float | None = None   # signed, left of the direction of travel positive
    along_track_m: float | None = None   # from the plan's start
    route: dict | None = None            # GET /api/route (console.loop.route): None before any route

    @classmethod
    def at(cls, t: float, pose: Sequence[float], **fields: Any) -> Snapshot:
        """A snapshot with neutral values for every field not given: what a replayed instant is (plant
        "replay"), and what a drawing test needs. The viewer draws any Snapshot, live or recorded."""
        z = (0.0, 0.0, 0.0)
        base: dict[str, Any]   # field name -> value, of every field's type
        base = dict(t=float(t), pose=tuple(pose), velocity=z, pose_desired=tuple(pose), goal=None, mode="hold",
                    estop=False, wrench_command=z, wrench_allocated=z, drag_estimate=z, tugs=(), closure=True,
                    closure_margin=0.0, alarms=(), plan=None, stats=IDLE_STATS, events=(), hull=(), gains={},
                    plant="replay")
        return cls(**(base | fields))

    def as_dict(self) -> dict:
        """The wire form (GET /api/state, the SSE stream), derived from the fields: tuples as lists, tugs and stats
        as their own dicts; `stats` is sent as "loop", `closure` with `closure_margin` as {"ok", "margin"}, a
        missing `command` as nobody in command; `plan_path` is left out (GET /api/plan serves it)."""
        out: dict[str, Any] = {}
        for f in _WIRE_FIELDS:
            out[_WIRE_NAMES.get(f, f)] = _wire(getattr(self, f))
        out["closure"] = {"ok": self.closure, "margin": self.closure_margin}
        out["command"] = dict(self.command) if self.command is not None else \
            {"station": None, "previous": None, "since_t": None}
        return out


def tug_arrays(tugs: Sequence[TugState]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(B, u_max, available) of a tug list in its order: the effectiveness matrix of eq (5) from the contacts
    and push directions, each tug's limit (N), and which tugs are in the allocation. The one place a state's
    tugs become the engine's arrays (API capability, viewer, replay)."""
    # Imported here, not at the top: the state's types load without numerics (the API's models, ctl).
    import numpy as np

    from engine import effectiveness_matrix

    tugs = tuple(tugs)
    pts = np.array([[t.x, t.y] for t in tugs], dtype=float).reshape(-1, 2)
    B = effectiveness_matrix(pts, np.radians([t.alpha_deg for t in tugs]))
    return B, np.array([t.u_max for t in tugs], dtype=float), np.array([t.available for t in tugs], dtype=bool)


def _wire(v: Any) -> Any:
    """A field's JSON-ready value: tuples as lists (of lists: the hull; of dicts: the tugs), the rest as is."""
    if type(v) is tuple:
        if v and isinstance(v[0], (tuple, TugState)):
            return [_wire(x) for x in v]
        return list(v)
    if isinstance(v, (TugState, LoopStats)):
        return v.as_dict()
    return v


_NOT_SENT = {"plan_path", "closure_margin"}   # plan_path: GET /api/plan; closure_margin: inside "closure"
_WIRE_NAMES = {"stats": "loop"}
_WIRE_FIELDS = tuple(f.name for f in fields(Snapshot) if f.name not in _NOT_SENT)
