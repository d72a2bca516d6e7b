"""Gains outside a sane range (issue 22 item 3): a standing warning while a controller gain is more than
`FACTOR` times the scenario's, or less than its 1/`FACTOR` (kp 200 on paper-sim, whose kp is 10, made all six tugs
chatter between 0 and 50 N). The gains are still applied: the warning says what was set and what is sane."""

from __future__ import annotations

__all__ = ["FACTOR", "gains_warning"]

FACTOR = 10.0


def gains_warning(now: dict, start: dict) -> str | None:
    """One line naming every gain outside [start / FACTOR, start * FACTOR] (gains whose start is 0 are not judged);
    None when all are sane."""
    out = []
    for name in ("kp", "kr"):
        v, v0 = float(now[name]), float(start[name])
        if v0 > 0 and not (v0 / FACTOR <= v <= v0 * FACTOR):
            out.append(f"{name} {v:g} (scenario {v0:g}; sane {v0 / FACTOR:g} to {v0 * FACTOR:g})")
    for i, (v, v0) in enumerate(zip(now["gamma"], start["gamma"])):
        if v0 > 0 and not (v0 / FACTOR <= v <= v0 * FACTOR):
            out.append(f"gamma[{'xyψ'[i]}] {v:g} (scenario {v0:g}; sane {v0 / FACTOR:g} to {v0 * FACTOR:g})")
    if not out:
        return None
    return "gains outside a sane range: " + ", ".join(out) + ": expect thrust chatter or a sluggish response"
