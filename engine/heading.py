"""Headings as people read them, and as the engine computes them: the one place the two conventions meet.

The engine, the API's `psi`/`psi_deg` fields and every equation use the math angle: radians counter-clockwise
from +x (east). Everything a person reads or types (dashboard, viewer, `ctl`, alarm and event texts, reports,
polars) is a compass heading: degrees clockwise from north (+y), in [0, 360), written "HDG 075.0".

Only `math` at import (numpy inside the array forms): the console's client and `ctl` format headings without
loading the numerics.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: numpy is imported inside the array forms
    import numpy as np
    from numpy.typing import ArrayLike

    from .ops import Num

__all__ = [
    "compass_deg",
    "compass_rounded",
    "compass_to_math",
    "hdg_text",
    "math_to_compass",
    "pose_text",
    "psi_of_compass",
]


def compass_to_math(deg: ArrayLike) -> Num:
    """Compass degrees (clockwise from north) -> math angle in radians (counter-clockwise from east); arrays
    element-wise."""
    import numpy as np
    return np.radians(90.0 - np.asarray(deg, dtype=float))


def math_to_compass(rad: ArrayLike) -> np.ndarray:
    """Math angle (rad, counter-clockwise from east) -> compass degrees in [0, 360); arrays element-wise."""
    import numpy as np
    d = np.mod(90.0 - np.degrees(np.asarray(rad, dtype=float)), 360.0)
    return np.where(d >= 360.0, 0.0, d)


def compass_deg(psi: float) -> float:
    """The compass heading (deg, [0, 360)) of one math angle psi (rad): math_to_compass for one number."""
    d = (90.0 - math.degrees(float(psi))) % 360.0
    return 0.0 if d >= 360.0 else d


def psi_of_compass(heading_deg: float) -> float:
    """The math angle (rad, (-pi, pi]) of one compass heading (deg)."""
    a = math.radians(90.0 - float(heading_deg))
    return math.atan2(math.sin(a), math.cos(a))


def compass_rounded(psi: float, decimals: int = 1) -> float:
    """compass_deg rounded to `decimals`, a heading that rounds up to 360 given as 0 (what a person reads)."""
    d = round(compass_deg(psi), decimals)
    return 0.0 if d >= 360.0 else d


def hdg_text(psi: float, decimals: int = 1) -> str:
    """'HDG 075.0': the compass heading of the math angle psi (rad), three digits before the point."""
    d = compass_rounded(psi, decimals)
    width = 3 + (decimals + 1 if decimals > 0 else 0)
    return f"HDG {d:0{width}.{decimals}f}"


def pose_text(x: float, y: float, psi: float, *, digits: int = 2) -> str:
    """'(10.00 m, 5.00 m, HDG 060.0)': a pose (m, m, math rad) as an operator reads it."""
    return f"({x:.{digits}f} m, {y:.{digits}f} m, {hdg_text(psi)})"
