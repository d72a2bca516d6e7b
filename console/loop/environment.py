"""The environment as the loop publishes it (issue 20): the controller's load estimate b_hat as an operator reads
it (engine.capability.environment_report: world and body load, the equivalent current from the drag estimate),
and, for the Capability panel, the limiting current per direction at the present heading, intact and after the
worst single loss (engine.capability.current_capability), recomputed when the layout, availability or heading
(by more than HEADING_STEP_DEG) changes."""

from __future__ import annotations

import math

import numpy as np

from engine.capability import CurrentCapability, current_capability, environment_report, math_to_compass

__all__ = ["environment_public", "CapabilityCache", "HEADING_STEP_DEG", "current_capability_public"]

#: The capability table is recomputed when the heading has moved by more than this (deg).
HEADING_STEP_DEG = 1.0


def environment_public(controller, pose) -> dict:
    """Snapshot.environment: environment_report of the controller's b_hat at the pose's heading, with the drag
    estimate, plus `estimate_on` (False where controller.gamma_bias is 0: b_hat then stays 0)."""
    psi = float(pose[2])
    d = environment_report(controller.load_estimate, controller.th_hat, psi)
    d["estimate_on"] = bool(controller.bias_on)
    return d


class CapabilityCache:
    """The current capability table of the autopilot's layout and mask at the barge's heading, cached."""

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._heading = math.nan
        self.table: CurrentCapability | None = None

    def get(self, B: np.ndarray, u_max: np.ndarray, mask: np.ndarray, drag, psi: float) -> CurrentCapability:
        heading = float(math_to_compass(psi))
        key = (B.tobytes(), np.asarray(u_max).tobytes(), np.asarray(mask).tobytes(), tuple(float(a) for a in drag[:2]))
        dh = abs((heading - self._heading + 180.0) % 360.0 - 180.0) if math.isfinite(self._heading) else math.inf
        if self.table is None or key != self._key or dh > HEADING_STEP_DEG:
            self.table = current_capability(B, u_max, drag, heading, mask)
            self._key, self._heading = key, heading
        return self.table


def current_capability_public(snapshot, B: np.ndarray, u_max: np.ndarray, mask: np.ndarray) -> dict:
    """GET /api/capability/current: the current capability table (engine.capability) of a snapshot's tugs at
    its heading, with the snapshot's drag estimate; `worst_tug_id` as the tugs' own ids; `present` the estimated
    environment (Snapshot.environment)."""
    heading = float(math_to_compass(snapshot.pose[2]))
    cap = current_capability(B, u_max, snapshot.drag_estimate, heading, mask)
    out = cap.as_dict()
    ids = [t.id for t in snapshot.tugs]
    out["worst_tug_id"] = [ids[i - 1] if 0 < i <= len(ids) else 0 for i in out["worst_tug_id"]]
    out["present"] = snapshot.environment
    return out
