"""Run metrics: one definition for every place that reports on a run.

`simulate` (engine.sim.Simulation.summary), the batch (engine.batch, hence `campaign`'s Parquet table),
`report` and `reallocate` (console) all compute their figures here, from the per-tick series of a run, by
`MetricsAccumulator` (streaming over ticks, any number of runs side by side) or `series_metrics` (one run's
whole series at once, through the same accumulator). Same names, same shapes, same units in every output.

Per tick k, with pose P, desired pose P_d, commanded wrench u_net (14), allocated wrench B u, thrusts u:

    tracking error e_k = |(x, y) - (x_d, y_d)|          heading error h_k = |wrap(psi - psi_d)|
    residual r_k = ||B u - u_net||                      saturated tug i: u_i >= u_max_i (1 - 1e-9)
    utilization c_k = |u_net| / capability along u_net (the attainable set of the tugs then available;
                      capped at 100; `engine.grasp.AttainableSet.utilization`); attainable iff c_k <= 1
    outside the goal: |(x, y) - goal| > goal_tolerance_m or |wrap(psi - psi_goal)| > goal_tolerance_deg

| name | unit | shape | definition |
| --- | --- | --- | --- |
| `success` | bool | scalar | reached, and peak_tracking_error_m <= criteria.max_tracking_error_m |
| `reached` | bool | scalar | within the goal tolerance from some tick to the end |
| `time_to_goal_s` | s | scalar | first time from which the barge stays within the tolerance (NaN: not reached) |
| `final_position_error_m` | m | scalar | |(x, y) - goal| at the last tick |
| `final_heading_error_deg` | deg | scalar | |wrap(psi - psi_goal)| at the last tick |
| `peak_tracking_error_m` | m | scalar | max_k e_k |
| `rms_tracking_error_m` | m | scalar | sqrt(mean_k e_k^2) |
| `peak_heading_tracking_error_deg` | deg | scalar | max_k h_k |
| `saturation_time_s` | s | scalar | dt x ticks with any tug saturated |
| `effort_ns` | N s | scalar | dt x sum over ticks and tugs of u |
| `peak_thrust_n` | N | scalar | max over ticks and tugs of u |
| `peak_residual` | N, N m | scalar | max_k r_k |
| `min_capability_margin` | 1 | scalar | min_k (1 - c_k) (< 0: asked for more than the tugs could give) |
| `closure_lost` | bool | scalar | a tug loss left the swarm without force closure |
| `closure_lost_at_s` | s | scalar | when (NaN: never) |
| `plan_duration_s` | s | scalar | the planned trapezoid's duration (0 when regulating) |
| `plan_slowed` | bool | scalar | the goal was slowed for capability (Remark 3.2) |
| `final_x_m`, `final_y_m`, `final_psi_deg` | m, m, deg | scalar | the last pose |
| `final_drag_xu`, `final_drag_yv`, `final_drag_nr` | N s/m, N s/m, N m s | scalar | the last drag estimate |
| `peak_thrust_per_tug_n` | N | (N,) list | max over ticks of u_i |
| `saturation_time_per_tug_s` | s | (N,) list | dt x ticks with tug i saturated |
| `final_tracking_error_m` | m | scalar | e_k at the last tick |
| `rms_residual` | N, N m | scalar | sqrt(mean_k r_k^2) |
| `peak_residual_attainable` | N, N m | scalar | max of r_k over the ticks whose command was attainable (0 if none) |
| `attainable_fraction` | 1 | scalar | fraction of ticks whose command was attainable |

The first 23 are `RUN_METRICS` (the columns of a campaign's Parquet table, in that order); the last six are
`SERIES_METRICS`, reported where a run's whole series is at hand (simulate, report). `reallocate` compares
`ALLOCATION_METRICS` (peak and rms residual, effort, saturation time overall and per tug, peak thrust overall
and per tug), the figures that involve no pose. A figure a
source cannot know is NaN (None for a flag) and null in JSON (`json_ready`): a recording holds no availability
mask or plan, so `report` and `reallocate` give null for the capability figures, closure and the plan.

Deprecated names (`DEPRECATED`), still written beside the canonical ones with their old values and shapes, to
be removed in a later release:

| old name | where | now |
| --- | --- | --- |
| `time_saturated_s` | simulate, report: per tug (list) | `saturation_time_per_tug_s` |
| `time_saturated_s` | reallocate: any tug (scalar) | `saturation_time_s` |
| `time_saturated_per_tug_s` | reallocate | `saturation_time_per_tug_s` |
| `peak_heading_error_deg` | report | `peak_heading_tracking_error_deg` |
| `final_goal_error_m` | report | `final_position_error_m` |

`peak_thrust_n` changed shape in simulate's and report's JSON: it was a per-tug list there (and a scalar in the
batch and reallocate); it is the scalar everywhere now, the list is `peak_thrust_per_tug_n`.

Pure numerics: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from types import EllipsisType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .ops import wrap_angles

if TYPE_CHECKING:
    from .trajectory import Plan

__all__ = [
    "ALLOCATION_METRICS",
    "DEPRECATED",
    "RUN_METRICS",
    "SATURATION",
    "SERIES_METRICS",
    "MetricsAccumulator",
    "SuccessCriteria",
    "add_deprecated_aliases",
    "allocation_metrics",
    "empty_metrics",
    "json_ready",
    "series_metrics",
]

#: thrust >= u_max * SATURATION counts as saturated
SATURATION = 1.0 - 1e-9

#: The metrics of one run, in table order (units in the names; angles in degrees): a campaign's columns.
RUN_METRICS = (
    "success", "reached", "time_to_goal_s", "final_position_error_m", "final_heading_error_deg",
    "peak_tracking_error_m", "rms_tracking_error_m", "peak_heading_tracking_error_deg",
    "saturation_time_s", "effort_ns", "peak_thrust_n", "peak_residual", "min_capability_margin",
    "closure_lost", "closure_lost_at_s", "plan_duration_s", "plan_slowed",
    "final_x_m", "final_y_m", "final_psi_deg", "final_drag_xu", "final_drag_yv", "final_drag_nr",
)

#: Figures of a run's whole series (simulate, report, reallocate).
SERIES_METRICS = ("peak_thrust_per_tug_n", "saturation_time_per_tug_s", "final_tracking_error_m", "rms_residual",
                  "peak_residual_attainable", "attainable_fraction")

#: The figures of the allocation alone (what `reallocate` compares): no pose involved.
ALLOCATION_METRICS = ("peak_residual", "rms_residual", "effort_ns", "saturation_time_s", "saturation_time_per_tug_s",
                      "peak_thrust_n", "peak_thrust_per_tug_n")

#: Deprecated key -> canonical key (see the module's table for where each one appears and its old shape).
DEPRECATED = {
    "time_saturated_s": "saturation_time_per_tug_s (simulate, report) / saturation_time_s (reallocate)",
    "time_saturated_per_tug_s": "saturation_time_per_tug_s",
    "peak_heading_error_deg": "peak_heading_tracking_error_deg",
    "final_goal_error_m": "final_position_error_m",
}

_FLAGS = ("success", "reached", "closure_lost", "plan_slowed")


@dataclass(frozen=True)
class SuccessCriteria:
    """What counts as a successful run: the barge ends within the goal tolerance (default 5 cm, 2 deg; and stays from
    `time_to_goal_s` on), and its position tracking error never exceeds `max_tracking_error_m`."""

    goal_tolerance_m: float = 0.05
    goal_tolerance_deg: float = 2.0
    max_tracking_error_m: float = math.inf

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or v <= 0:
                raise ValueError(f"success.{f.name}: must be a positive number, got {v!r}")
            object.__setattr__(self, f.name, float(v))


def empty_metrics() -> dict:
    """RUN_METRICS of a run that did not run: NaN, and False for the flags."""
    out = {k: math.nan for k in RUN_METRICS}
    out.update({k: False for k in _FLAGS})
    return out


class MetricsAccumulator:
    """The reductions of the table above over ticks, for R runs side by side (the last axis).

    Feed blocks of consecutive ticks with `add` (component-major: pose (K, 3, R), thrusts (K, N, R); K = all
    ticks for a whole log), or one tick at a time with `tick` (buffered, handed to `add` in blocks of `block`
    ticks: a batch's tick then costs a few copies, not the reductions), then read `results`. The reductions run
    along the tick axis per run and sums add tick after tick in order (`_running_sum`), so a run's figures do not
    depend on which other runs share its batch, nor on how its ticks were grouped into blocks."""

    def __init__(self, n_tugs: int, R: int, u_max: np.ndarray, goal: np.ndarray,
                 criteria: SuccessCriteria | None = None, block: int = 256) -> None:
        self.criteria = criteria or SuccessCriteria()
        self.n_tugs, self.block = n_tugs, int(block)
        self._buf: dict[str, np.ndarray] | None = None
        self._k0 = self._nbuf = 0
        self._buf_live = False
        self.u_sat = np.asarray(u_max, dtype=float).reshape(n_tugs, R) * SATURATION
        self.goal = np.asarray(goal, dtype=float).reshape(3, R)
        z = np.zeros(R)
        self.ticks = z.copy()
        self.peak_track, self.sum_track2, self.peak_head, self.last_track = z.copy(), z.copy(), z.copy(), z.copy()
        self.sat_ticks = z.copy()
        self.sat_ticks_tug = np.zeros((n_tugs, R))
        self.effort = np.zeros((n_tugs, R))
        self.peak_thrust = np.zeros((n_tugs, R))
        self.peak_resid, self.sum_resid2 = z.copy(), z.copy()
        self.peak_resid_att, self.att_ticks = z.copy(), z.copy()
        self.min_margin = np.full(R, math.inf)
        self.util_known = True
        self.last_out = np.full(R, -1, dtype=np.int64)

    def tick(self, k: int, pose: np.ndarray, pose_d: np.ndarray, w: np.ndarray, wa: np.ndarray, u: np.ndarray,
             util: np.ndarray | None = None, live: np.ndarray | None = None) -> None:
        """Tick k of every run (consecutive from the first): pose, pose_d, w, wa (3, R), u (N, R), util (R,) or
        None, live (R,) or None; as `add` with K = 1, buffered."""
        b = self._buf
        if b is None:
            R = self.ticks.shape[0]
            K, N = self.block, self.n_tugs
            b = self._buf = {"pose": np.zeros((K, 3, R)), "pose_d": np.zeros((K, 3, R)), "w": np.zeros((K, 3, R)),
                             "wa": np.zeros((K, 3, R)), "u": np.zeros((K, N, R)), "util": np.zeros((K, R)),
                             "live": np.ones((K, R), dtype=bool)}
        if self._nbuf == 0:
            self._k0 = k
        i = self._nbuf
        b["pose"][i], b["pose_d"][i], b["w"][i], b["wa"][i], b["u"][i] = pose, pose_d, w, wa, u
        if util is None:
            self.util_known = False   # as `add` says it (the buffered utilization is then not reported)
        else:
            b["util"][i] = util
        if live is not None:
            b["live"][i] = live
            self._buf_live = True
        elif self._buf_live:
            b["live"][i] = True
        self._nbuf = i + 1
        if self._nbuf == self.block:
            self.flush()

    def flush(self) -> None:
        """Hand the ticks buffered by `tick` to `add` (`results` does it itself)."""
        n, b = self._nbuf, self._buf
        if not n or b is None:
            return
        self._nbuf = 0
        self.add(self._k0, b["pose"][:n], b["pose_d"][:n], b["w"][:n], b["wa"][:n], b["u"][:n],
                 b["util"][:n] if self.util_known else None, b["live"][:n] if self._buf_live else None)
        self._buf_live = False

    def add(self, k0: int, pose: np.ndarray, pose_d: np.ndarray, w: np.ndarray, wa: np.ndarray, u: np.ndarray,
            util: np.ndarray | None = None, live: np.ndarray | None = None) -> None:
        """Ticks k0, k0 + 1, ... : pose, pose_d, w (u_net), wa (B u) (K, 3, R), u (K, N, R), util (K, R) or None
        (unknown: the capability figures become NaN), live (K, R) bool or None (False: the run has ended)."""
        track = np.hypot(pose[:, 0] - pose_d[:, 0], pose[:, 1] - pose_d[:, 1])
        head = np.abs(wrap_angles(pose[:, 2] - pose_d[:, 2]))
        e = wa - w
        resid = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2])
        sat = u >= self.u_sat
        gp = np.hypot(pose[:, 0] - self.goal[0], pose[:, 1] - self.goal[1])
        gh = np.abs(wrap_angles(pose[:, 2] - self.goal[2]))
        cr = self.criteria
        out = (gp > cr.goal_tolerance_m) | (gh > math.radians(cr.goal_tolerance_deg))
        K = track.shape[0]
        if util is None:
            self.util_known = False
            util = np.zeros_like(track)
        att = util <= 1.0
        if live is not None:
            z = ~live
            track, head, resid, util = (np.where(z, 0.0, a) for a in (track, head, resid, util))
            sat = sat & live[:, None, :]
            out, att = out & live, att & live
            u = np.where(z[:, None, :], 0.0, u)
            n_live = live.sum(axis=0)
            last = K - 1 - np.argmax(live[::-1], axis=0)
            self.last_track = np.where(n_live > 0, track[last, np.arange(track.shape[1])], self.last_track)
        else:
            n_live = K
            self.last_track = track[-1].copy()
        if K == 1:  # one tick: the reductions over ticks are the tick itself
            top, total = (lambda a: a[0]), (lambda a: a[0])
        else:
            top, total = (lambda a: a.max(axis=0)), (lambda a: a.sum(axis=0))  # counts and maxima: exact
        self.ticks += n_live
        np.maximum(self.peak_track, top(track), out=self.peak_track)
        self.sum_track2 = _running_sum(self.sum_track2, track * track)
        np.maximum(self.peak_head, top(head), out=self.peak_head)
        self.sat_ticks += total(sat.any(axis=1))
        self.sat_ticks_tug += total(sat)
        self.effort = _running_sum(self.effort, u)
        np.maximum(self.peak_thrust, top(u), out=self.peak_thrust)
        np.maximum(self.peak_resid, top(resid), out=self.peak_resid)
        self.sum_resid2 = _running_sum(self.sum_resid2, resid * resid)
        np.maximum(self.peak_resid_att, top(np.where(att, resid, 0.0)), out=self.peak_resid_att)
        self.att_ticks += total(att)
        np.minimum(self.min_margin, (1.0 - util).min(axis=0), out=self.min_margin)
        if K == 1:
            self.last_out = np.where(out[0], k0, self.last_out)
        else:
            lastout = k0 + K - 1 - np.argmax(out[::-1], axis=0)
            self.last_out = np.where(out.any(axis=0), lastout, self.last_out)

    def results(self, dt: float, final_pose: ArrayLike, final_drag: ArrayLike, *,
                closure_lost_at: Sequence[float] | np.ndarray | None = None,
                plans: Sequence[Plan | EllipsisType | None] | None = None, steps: ArrayLike | None = None,
                series: bool = False) -> list[dict]:
        """Per run: RUN_METRICS (and SERIES_METRICS with `series`). final_pose, final_drag (3, R); closure_lost_at
        (R,) (NaN: never; None: unknown); plans: per run an engine.trajectory.Plan, None (regulating) or ... (not
        known); steps (R,): the last tick index of each run (default: ticks - 1)."""
        self.flush()
        R = self.ticks.shape[0]
        cr = self.criteria
        steps = self.ticks - 1 if steps is None else np.asarray(steps)
        fp, th = np.asarray(final_pose, dtype=float), np.asarray(final_drag, dtype=float)
        out = []
        for j in range(R):
            last = int(self.last_out[j])
            reached = last < steps[j]
            peak = float(self.peak_track[j])
            g = self.goal[:, j]
            lost = math.nan if closure_lost_at is None else float(closure_lost_at[j])
            plan = None if plans is None else plans[j]
            nan = math.nan
            d = dict(
                success=bool(reached and peak <= cr.max_tracking_error_m),
                reached=bool(reached),
                time_to_goal_s=(last + 1) * dt if reached else nan,
                final_position_error_m=float(math.hypot(fp[0, j] - g[0], fp[1, j] - g[1])),
                final_heading_error_deg=float(abs(math.degrees(float(wrap_angles(fp[2, j] - g[2]))))),
                peak_tracking_error_m=peak,
                rms_tracking_error_m=float(math.sqrt(self.sum_track2[j] / self.ticks[j])),
                peak_heading_tracking_error_deg=float(math.degrees(self.peak_head[j])),
                saturation_time_s=float(self.sat_ticks[j] * dt),
                effort_ns=float(math.fsum(self.effort[:, j]) * dt),
                peak_thrust_n=float(self.peak_thrust[:, j].max()),
                peak_residual=float(self.peak_resid[j]),
                min_capability_margin=float(self.min_margin[j]) if self.util_known else nan,
                closure_lost=None if closure_lost_at is None else bool(not math.isnan(lost)),
                closure_lost_at_s=lost,
                plan_duration_s=(nan if plan is ... else float(plan.duration) if plan is not None else 0.0),
                plan_slowed=None if plan is ... else bool(plan is not None and plan.slowed),
                final_x_m=float(fp[0, j]), final_y_m=float(fp[1, j]), final_psi_deg=float(math.degrees(fp[2, j])),
                final_drag_xu=float(th[0, j]), final_drag_yv=float(th[1, j]), final_drag_nr=float(th[2, j]),
            )
            if series:
                d.update(
                    peak_thrust_per_tug_n=self.peak_thrust[:, j].tolist(),
                    saturation_time_per_tug_s=(self.sat_ticks_tug[:, j] * dt).tolist(),
                    final_tracking_error_m=float(self.last_track[j]),
                    rms_residual=float(math.sqrt(self.sum_resid2[j] / self.ticks[j])),
                    peak_residual_attainable=float(self.peak_resid_att[j]) if self.util_known else nan,
                    attainable_fraction=float(self.att_ticks[j] / self.ticks[j]) if self.util_known else nan,
                )
            out.append(d)
        return out


def _running_sum(acc: np.ndarray, a: np.ndarray) -> np.ndarray:
    """acc + a[0] + a[1] + ... added in that order (a cumulative sum is sequential, where `sum` pairs terms by the
    array's shape): the same bits whether ticks come one at a time or in blocks, alone or beside other runs."""
    if a.shape[0] == 1:
        return acc + a[0]
    return np.cumsum(np.concatenate([acc[None], a]), axis=0)[-1]


def series_metrics(dt: float, pose: ArrayLike, pose_desired: ArrayLike, wrench_command: ArrayLike,
                   wrench_allocated: ArrayLike, thrust: ArrayLike, drag_estimate: ArrayLike, u_max: ArrayLike,
                   goal: ArrayLike, *, utilization: ArrayLike | None = None, closure_lost_at: float | None = None,
                   plan: Plan | EllipsisType | None = ..., criteria: SuccessCriteria | None = None) -> dict:
    """RUN_METRICS and SERIES_METRICS of one run from its series (K, 3) / thrust (K, N); utilization (K,) or
    None (unknown); closure_lost_at (s, NaN never) or None (unknown); plan an engine.trajectory.Plan, None
    (regulating) or ... (unknown)."""
    thrust = np.asarray(thrust, dtype=float)
    K, N = thrust.shape

    def col(a: ArrayLike, n: int = 3) -> np.ndarray:
        return np.asarray(a, dtype=float).reshape(K, n, 1)

    acc = MetricsAccumulator(N, 1, np.asarray(u_max, dtype=float).reshape(N, 1),
                             np.asarray(goal, dtype=float).reshape(3, 1), criteria)
    acc.add(0, col(pose), col(pose_desired), col(wrench_command), col(wrench_allocated), col(thrust, N),
            None if utilization is None else np.asarray(utilization, dtype=float).reshape(K, 1))
    P, D = np.asarray(pose, dtype=float), np.asarray(drag_estimate, dtype=float)
    return acc.results(dt, P[-1].reshape(3, 1), D[-1].reshape(3, 1),
                       closure_lost_at=None if closure_lost_at is None else [closure_lost_at],
                       plans=[plan], series=True)[0]


def allocation_metrics(dt: float, wrench_command: ArrayLike, wrench_allocated: ArrayLike, thrust: ArrayLike,
                       u_max: ArrayLike) -> dict:
    """ALLOCATION_METRICS of a series of commands (K, 3), their allocated wrenches (K, 3) and thrusts (K, N)."""
    W = np.asarray(wrench_command, dtype=float)
    z = np.zeros_like(W)
    m = series_metrics(dt, z, z, W, wrench_allocated, thrust, z, u_max, (0.0, 0.0, 0.0))
    return {k: m[k] for k in ALLOCATION_METRICS}


def add_deprecated_aliases(d: dict, *, per_tug_saturation: bool = True) -> dict:
    """Write the deprecated keys beside the canonical ones (see the module): `time_saturated_s` is the per-tug
    list (simulate, report) or, with per_tug_saturation False, the scalar (reallocate)."""
    if "saturation_time_per_tug_s" in d:
        d["time_saturated_s"] = d["saturation_time_per_tug_s"] if per_tug_saturation else d["saturation_time_s"]
    return d


def json_ready(d: object) -> Any:  # JSON-like data of any shape: the same shape back (tuples as lists)
    """d with NaN (unknown / never) as None, recursively: strict JSON."""
    if isinstance(d, dict):
        return {k: json_ready(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [json_ready(v) for v in d]
    if isinstance(d, float) and math.isnan(d):
        return None
    return d
