"""Thrust allocation (paper section IV): tug thrusts u from a body-frame wrench.

For a control loop hold an allocator (``make_allocator``): it keeps its set-up
solver and warm start between calls. ``allocate`` is the one-shot convenience; it
keeps the set-up solvers of its last 16 geometries, so it costs nearly the same.
"""

from __future__ import annotations

import struct
import threading
from collections import OrderedDict

import numpy as np
from numpy.typing import ArrayLike

from .base import AllocationError, Allocator, FloatArray, check_geometry, check_mask, check_wrench
from .bvls_alloc import BvlsAllocator
from .commutation import CommutationAllocator, commutation_thrusts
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


_CACHE_SIZE = 16
_cache: OrderedDict[bytes, tuple[Allocator, threading.Lock]] = OrderedDict()
_cache_lock = threading.Lock()


def _geometry_key(B: ArrayLike, u_max: float | ArrayLike) -> bytes | None:
    """The bytes of a layout given as float64 arrays (a geometry seen before was validated then)."""
    if not (isinstance(B, np.ndarray) and B.dtype == np.float64 and B.ndim == 2):
        return None
    if isinstance(u_max, (int, float)) and not isinstance(u_max, bool):
        ub = struct.pack("<d", float(u_max))
    elif isinstance(u_max, np.ndarray) and u_max.dtype == np.float64:
        ub = b"a" + u_max.tobytes()
    else:
        return None
    return struct.pack("<II", *B.shape) + B.tobytes() + ub


def allocate(B: ArrayLike, wrench: ArrayLike, u_max: float | ArrayLike, mask: ArrayLike | None = None) -> FloatArray:
    """Solve problem (20)-(21) once: minimum-effort u (N,) with 0 <= u <= u_max.

    Validates every input once (AllocationError names the bad argument). The set-up
    solver of the last few geometries is kept (keyed by B and u_max), so repeated calls
    on one layout cost about what a held allocator's do; the answer does not depend on
    what was solved before (the methods are exact; a warm start only saves iterations).
    """
    key = _geometry_key(B, u_max)
    hit = None
    if key is not None:
        with _cache_lock:
            hit = _cache.get(key)
            if hit is not None:
                _cache.move_to_end(key)
    if hit is None:
        Bf, um = check_geometry(B, u_max)
        if key is None:
            key = _geometry_key(Bf, um)
        # Bf, um are validated read-only copies: the allocator takes them without a second check.
        cls = ALLOCATORS[default_allocator_name(Bf.shape[1])]
        alloc = cls.__new__(cls)
        alloc._B, alloc._u_max = Bf, um
        alloc._setup()
        hit = (alloc, threading.Lock())
        if key is not None:  # always, for the float64 copies check_geometry returns
            with _cache_lock:
                _cache[key] = hit
                while len(_cache) > _CACHE_SIZE:
                    _cache.popitem(last=False)
    alloc, lock = hit
    w = check_wrench(wrench, "wrench")
    m = None if mask is None else check_mask(mask, alloc.n)
    with lock:  # allocators keep warm-start state: one caller at a time per geometry
        return alloc.solve_checked(w, m)


__all__ = [
    "ALLOCATORS",
    "AllocationError",
    "Allocator",
    "BvlsAllocator",
    "CommutationAllocator",
    "DaqpAllocator",
    "OsqpAllocator",
    "allocate",
    "commutation_thrusts",
    "default_allocator_name",
    "make_allocator",
]
