"""What the loop publishes after every tick: immutable snapshots, read by the API, the viewer, the recorder and
the live taps without locks (the loop is their only writer)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from engine import effectiveness_matrix

__all__ = ["IDLE_STATS", "LoopStats", "Snapshot", "TugState", "tug_arrays"]


@dataclass(frozen=True)
class TugState:
    id: int
    x: float
    y: float
    theta_deg: float
    alpha_deg: float
    u_max: float
    thrust: float
    saturated: bool
    enabled: bool
    link: str        # "sim", or for live tugs "OK" / "STALE" / "LOST"
    available: bool  # enabled and link healthy: in the allocation
    # Live tugs only (None for the simulated plant):
    system_id: int | None = None
    armed: bool | None = None
    mode: str | None = None
    packet_loss: float | None = None
    last_ack: str | None = None
    heartbeat_age_s: float | None = None
    accepted: bool = True            # False after a loss until the operator accepts the tug back
    name: str = ""                   # shown beside the id: the fleet file's name, `tug-<id>` for simulated tugs
    thrust_feedback: float | None = None   # N: what the plant says the tug applied (None: the plant cannot tell)

    def as_dict(self) -> dict:
        return self.__dict__.copy()


@dataclass(frozen=True)
class LoopStats:
    rate_hz: float
    ticks: int
    late_ticks: int
    tick_ms_p50: float
    tick_ms_p99: float
    queue_depth: int
    missed_ticks: int = 0    # periods skipped when the schedule re-anchored (included in late_ticks)
    clock: str = "wall"      # the loop's clock (console.loop.clock): "wall" or "lockstep"
    speed: float | None = 1.0  # mission seconds per real second (serve --speed); None: lockstep, unpaced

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
        return {
            "t": self.t, "pose": list(self.pose), "velocity": list(self.velocity),
            "pose_desired": list(self.pose_desired), "goal": None if self.goal is None else list(self.goal),
            "mode": self.mode, "estop": self.estop,
            "wrench_command": list(self.wrench_command), "wrench_allocated": list(self.wrench_allocated),
            "drag_estimate": list(self.drag_estimate), "tugs": [t.as_dict() for t in self.tugs],
            "closure": {"ok": self.closure, "margin": self.closure_margin},
            "alarms": list(self.alarms), "plan": self.plan, "loop": self.stats.as_dict(),
            "gains": self.gains, "plant": self.plant, "seq": self.seq, "events": list(self.events),
            "hull": [list(p) for p in self.hull], "live": self.live,
            "command": dict(self.command) if self.command is not None else
            {"station": None, "previous": None, "since_t": None},
            "wall_time": self.wall_time,
            "alarm_list": list(self.alarm_list), "alarms_unacked": self.alarms_unacked,
            "alarms_version": self.alarms_version, "proposal": self.proposal, "regrasp": self.regrasp,
            "environment": self.environment,
            "cross_track_m": self.cross_track_m, "along_track_m": self.along_track_m,
            "route": self.route,
        }


def tug_arrays(tugs: Sequence[TugState]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(B, u_max, available) of a tug list in its order: the effectiveness matrix of eq (5) from the contacts
    and push directions, each tug's limit (N), and which tugs are in the allocation. The one place a state's
    tugs become the engine's arrays (API capability, viewer, replay)."""
    tugs = tuple(tugs)
    pts = np.array([[t.x, t.y] for t in tugs], dtype=float).reshape(-1, 2)
    B = effectiveness_matrix(pts, np.radians([t.alpha_deg for t in tugs]))
    return B, np.array([t.u_max for t in tugs], dtype=float), np.array([t.available for t in tugs], dtype=bool)

