"""`tugswarm reallocate`: re-run allocation on a recording's commanded wrenches with another allocator or tug
layout, and compare with what was recorded (engine.metrics' ALLOCATION_METRICS: residual ||Bu - u_net||, effort
sum(u) dt, saturation, peak thrust)."""

from __future__ import annotations

from typing import Any

import numpy as np

from engine import Layout, load_scenario, make_allocator
from engine.metrics import add_deprecated_aliases, allocation_metrics

from .reader import Recording
from .schema import RecordingError

__all__ = ["reallocate"]


def _layout_from_config(cfg: dict) -> Layout:
    tg = cfg["tugs"]
    return Layout(np.array(tg["points"], dtype=float), np.radians(tg["alpha_deg"]), np.array(tg["u_max"], dtype=float))


def _figures(W, U, B, u_max, dt) -> dict:
    """engine.metrics' ALLOCATION_METRICS, and the deprecated aliases (time_saturated_s: the scalar here)."""
    m = allocation_metrics(dt, W, U @ B.T, U, u_max)
    m["time_saturated_per_tug_s"] = m["saturation_time_per_tug_s"]  # deprecated alias
    return add_deprecated_aliases(m, per_tug_saturation=False)


def reallocate(path, allocator: str, layout_source: str | None = None) -> dict:
    """Allocate every recorded u_net again; `layout_source` is a scenario name or file whose tug layout to use
    (default: the recorded one). Returns the recorded and the new figures side by side."""
    rec = Recording.open(path)
    a = rec.control_arrays()
    if a["t"].size == 0:
        raise RecordingError(f"{path}: no /control messages")
    try:
        recorded_layout = _layout_from_config(rec.config)
    except (KeyError, TypeError, ValueError):
        raise RecordingError(f"{path}: its /config has no tug layout") from None
    layout = recorded_layout if layout_source is None else load_scenario(layout_source).layout
    W = a["wrench_command"]
    dt = float(np.median(np.diff(a["t"]))) if a["t"].size > 1 else 0.0
    alloc = make_allocator(allocator, layout.B, layout.u_max)
    U = np.empty((W.shape[0], layout.n))
    for k in range(W.shape[0]):
        U[k] = alloc.solve(W[k])
    out: dict[str, Any] = {"recording": str(path), "ticks": int(W.shape[0]), "allocator": allocator,
           "layout": "recorded" if layout_source is None else layout_source,
           "new": _figures(W, U, layout.B, layout.u_max, dt)}
    R = np.nan_to_num(a["thrust"], nan=0.0)
    if R.shape[1] == recorded_layout.n:
        out["recorded"] = _figures(W, R, recorded_layout.B, recorded_layout.u_max, dt)
        out["recorded"]["allocator"] = rec.config.get("allocator")
        out["difference"] = {k: out["new"][k] - out["recorded"][k]
                             for k in ("peak_residual", "rms_residual", "effort_ns", "saturation_time_s",
                                       "peak_thrust_n")}
        out["difference"]["time_saturated_s"] = out["difference"]["saturation_time_s"]  # deprecated alias
    return out
