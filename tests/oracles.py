"""Independent checks the tests hold the engine to: written here, from first principles, not with the engine's
own code (engine.grasp has its own force-closure and attainable-set code; these must agree with it)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls


def has_force_closure(B: np.ndarray) -> bool:
    """True if nonnegative thrusts reach every wrench: each of +-e_k is in the cone of B's columns (then every
    vector is, as a nonnegative combination of those six), checked by NNLS residuals."""
    scale = max(1.0, float(np.abs(B).max()))
    for k in range(3):
        for sign in (1.0, -1.0):
            e = np.zeros(3)
            e[k] = sign
            if nnls(B, e)[1] > 1e-9 * scale:
                return False
    return True
