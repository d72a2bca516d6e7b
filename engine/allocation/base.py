"""Allocation interface: distribute a body-frame wrench over one-way tugs.

The geometry (effectiveness matrix ``B``, built elsewhere) is kept apart from the
method that inverts it, as in PX4's control_allocator.

Conventions
-----------
- ``B``: ndarray (3, N) float64, rows [Fx, Fy, Mz] in the body frame; column i is
  tug i's wrench per unit push (paper eq 5).
- ``u_max``: a float or an (N,) array, each >= 0 (one-way thrust: 0 <= u_i <= u_max_i).
- ``mask``: (N,) bool, True = available. A masked-out tug gets exactly 0 and is out of
  the problem.
- ``w``: the demanded wrench, shape (3,).

The optimization methods solve problem (20)-(21),

    min ||B u - w||^2   s.t.  0 <= u <= u_max,

and among its optimal u (a whole face when N > 3) pick the minimum-effort one, the
unique minimizer of ||u||^2. They do so through the Tikhonov problem

    min ||B u - w||^2 + eps ||u||^2,   eps = EPS_REL * max_i ||b_i||^2,

whose unique solution converges to that minimum-norm optimum as eps -> 0. With
EPS_REL = 1e-9 the bias measured below 1e-7 of u_max in u and 1e-10 (relative to
max(1, ||w||^2)) in the objective, far under any actuator's resolution.
"""

from __future__ import annotations

import abc
import math
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

EPS_REL: float = 1e-9
"""Tikhonov weight relative to the largest squared column norm of B."""


class AllocationError(ValueError):
    """Bad input to an allocator (shape, NaN, negative limit) or an unusable layout."""


def tikhonov_eps(B: FloatArray) -> float:
    """Return the minimum-effort weight eps for B (EPS_REL times max ||b_i||^2)."""
    scale = float(np.max(np.einsum("ij,ij->j", B, B), initial=0.0))
    # A zero B has no scale; any positive weight then gives u = 0.
    return EPS_REL * scale if scale > 0.0 else EPS_REL


def check_geometry(B: ArrayLike, u_max: float | ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Validate a layout; return read-only copies of B (3, N) and u_max (N,)."""
    try:
        Bf = np.array(B, dtype=np.float64, order="C")
    except (TypeError, ValueError) as exc:
        raise AllocationError(f"B must be a real (3, N) array: {exc}") from None
    if Bf.ndim != 2 or Bf.shape[0] != 3 or Bf.shape[1] < 1:
        raise AllocationError(f"B must have shape (3, N) with N >= 1, got {Bf.shape}")
    if not np.isfinite(Bf).all():
        raise AllocationError("B contains NaN or infinite entries")
    n = Bf.shape[1]
    try:
        um = np.array(u_max, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise AllocationError(f"u_max must be a float or an (N,) array: {exc}") from None
    if um.ndim == 0:
        um = np.full(n, float(um))
    elif um.shape != (n,):
        raise AllocationError(f"u_max must be a float or have shape ({n},) to match B, got {um.shape}")
    if not np.isfinite(um).all():
        raise AllocationError("u_max contains NaN or infinite entries")
    if (um < 0.0).any():
        raise AllocationError(f"u_max must be >= 0 (one-way thrust), got min {um.min():g}")
    Bf.flags.writeable = False
    um.flags.writeable = False
    return Bf, um


def check_wrench(w: ArrayLike, name: str = "w") -> FloatArray:
    """Return w as a float64 (3,) array; raise AllocationError naming ``name`` if bad."""
    try:
        wf = np.asarray(w, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise AllocationError(f"{name} must be a real (3,) wrench: {exc}") from None
    if wf.shape != (3,):
        raise AllocationError(f"{name} must have shape (3,) [Fx, Fy, Mz], got {wf.shape}")
    # Three Python floats are cheaper to check than an np.isfinite reduction.
    a, b, c = wf.tolist()
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        raise AllocationError(f"{name} contains NaN or infinite entries")
    return wf


def check_mask(mask: ArrayLike, n: int, name: str = "mask") -> BoolArray | None:
    """Return mask as an (n,) bool array, or None when every tug is available."""
    m = np.asarray(mask)
    if m.shape != (n,):
        raise AllocationError(f"{name} must have shape ({n},) to match B, got {m.shape}")
    if m.dtype != np.bool_:
        # 0/1 integers are accepted; anything else (indices, floats) is a caller bug.
        if m.dtype.kind not in "iu" or not np.isin(m, (0, 1)).all():
            raise AllocationError(f"{name} must be a boolean array (True = available), got dtype {m.dtype}")
        m = m.astype(np.bool_)
    return None if m.all() else m


def residual_norm2(B: FloatArray, u: FloatArray, w: FloatArray) -> float:
    """The objective of (20): ||B u - w||^2."""
    r = B @ u - w
    return float(r @ r)


class Allocator(abc.ABC):
    """One allocation method for one geometry.

    Subclasses implement ``_setup`` (called on every geometry change) and ``_solve``;
    ``solve`` adds the cheap checks and enforces the output contract: a fresh (N,)
    array within [0, u_max] exactly, masked-out tugs exactly 0.
    """

    name: ClassVar[str]

    def __init__(self, B: ArrayLike, u_max: float | ArrayLike) -> None:
        self.set_geometry(B, u_max)

    def set_geometry(self, B: ArrayLike, u_max: float | ArrayLike) -> None:
        """Install a new layout (all validation happens here); resets any warm start."""
        self._B, self._u_max = check_geometry(B, u_max)
        self._setup()

    @property
    def B(self) -> FloatArray:
        """The effectiveness matrix (3, N), read-only."""
        return self._B

    @property
    def u_max(self) -> FloatArray:
        """Per-tug thrust limits (N,), read-only."""
        return self._u_max

    @property
    def n(self) -> int:
        """Number of tugs N."""
        return self._B.shape[1]

    def solve(self, w: ArrayLike, mask: ArrayLike | None = None) -> FloatArray:
        """Return tug thrusts u (N,) for wrench w; ``mask`` (N,) bool, True = available."""
        wf = check_wrench(w)
        m = None if mask is None else check_mask(mask, self._B.shape[1])
        return self.solve_checked(wf, m)

    def solve_checked(self, wf: FloatArray, m: BoolArray | None) -> FloatArray:
        """`solve` for inputs already validated by check_wrench / check_mask (m None = all available)."""
        # np.maximum allocates, so the caller never aliases solver memory (and is
        # cheaper than np.clip).
        u = np.maximum(self._solve(wf, m), 0.0)
        np.minimum(u, self._u_max, out=u)
        if m is not None:
            u[~m] = 0.0
        return u

    @abc.abstractmethod
    def _setup(self) -> None:
        """Build per-geometry state from self._B and self._u_max."""

    @abc.abstractmethod
    def _solve(self, w: FloatArray, mask: BoolArray | None) -> FloatArray:
        """Return an (N,) thrust vector (may alias internal memory; mask is None if all available)."""
