"""Thrust allocation (paper section IV): tug thrusts u from a body-frame wrench.

For a control loop hold an allocator (``make_allocator``): it keeps its set-up
solver and warm start between calls. ``allocate`` is the one-shot convenience.
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from .base import AllocationError, Allocator, FloatArray, check_geometry, check_mask, check_wrench
from .bvls_alloc import BvlsAllocator
from .commutation import CommutationAllocator
from .daqp_alloc import DaqpAllocator
from .osqp_alloc import OsqpAllocator

ALLOCATORS: dict[str, type[Allocator]] = {
    cls.name: cls for cls in (DaqpAllocator, OsqpAllocator, BvlsAllocator, CommutationAllocator)
}

DAQP_MAX_N = 64
"""Largest N for which the dense-workspace DAQP method is the default."""


def make_allocator(name: str, B: ArrayLike, u_max: float | ArrayLike) -> Allocator:
    """Return the allocator called ``name`` set up for layout B with limits u_max."""
    try:
        cls = ALLOCATORS[name]
    except (KeyError, TypeError):
        raise AllocationError(f"unknown allocator {name!r}; valid names: {', '.join(sorted(ALLOCATORS))}") from None
    return cls(B, u_max)


def default_allocator_name(n: int) -> str:
    """The default method for N tugs: "daqp" up to DAQP_MAX_N, else "osqp"."""
    if int(n) < 1:
        raise AllocationError(f"n must be >= 1, got {n}")
    return "daqp" if n <= DAQP_MAX_N else "osqp"


def allocate(B: ArrayLike, wrench: ArrayLike, u_max: float | ArrayLike, mask: ArrayLike | None = None) -> FloatArray:
    """Solve problem (20)-(21) once: minimum-effort u (N,) with 0 <= u <= u_max.

    Validates every input (AllocationError names the bad argument). Each call sets a
    solver up from scratch; loops should use ``make_allocator`` instead.
    """
    Bf, um = check_geometry(B, u_max)
    w = check_wrench(wrench, "wrench")
    m = None if mask is None else check_mask(mask, Bf.shape[1])
    return make_allocator(default_allocator_name(Bf.shape[1]), Bf, um).solve(w, m)


__all__ = [
    "ALLOCATORS",
    "AllocationError",
    "Allocator",
    "BvlsAllocator",
    "CommutationAllocator",
    "DaqpAllocator",
    "OsqpAllocator",
    "allocate",
    "default_allocator_name",
    "make_allocator",
]
