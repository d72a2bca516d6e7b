"""Latency benchmark of the allocation methods, side by side.

Benchmarks are not part of the control loop, so this module may read a clock:
time.perf_counter, and only that.
"""

from __future__ import annotations

import time

import numpy as np

from engine import force_closure
from engine.allocation.base import Allocator, FloatArray
from engine.allocation.bvls_alloc import BvlsAllocator
from engine.allocation.daqp_alloc import DaqpAllocator
from engine.allocation.osqp_alloc import OsqpAllocator

DAQP_BENCH_MAX_N = 100  # DAQP's dense workspace makes larger N pointless


def rectangle_layout(n: int, seed: int = 0, length: float = 10.0, width: float = 3.0) -> FloatArray:
    """B (3, n) for n tugs spread around a length x width hull, pushing inward within +-60 deg.

    Redrawn (same seed stream) until it has force closure.
    """
    rng = np.random.default_rng(seed)
    perimeter = 2.0 * (length + width)
    while True:
        p = np.sort(rng.uniform(0.0, perimeter, n))
        x, y, normal = np.empty(n), np.empty(n), np.empty(n)
        for i, s in enumerate(p):
            if s < length:  # bottom side, pushing +y
                x[i], y[i], normal[i] = s - length / 2, -width / 2, np.pi / 2
            elif s < length + width:  # right side, pushing -x
                x[i], y[i], normal[i] = length / 2, s - length - width / 2, np.pi
            elif s < 2 * length + width:  # top side, pushing -y
                x[i], y[i], normal[i] = length / 2 - (s - length - width), width / 2, -np.pi / 2
            else:  # left side, pushing +x
                x[i], y[i], normal[i] = -length / 2, width / 2 - (s - 2 * length - width), 0.0
        a = normal + rng.uniform(-np.pi / 3, np.pi / 3, n)
        # Paper eq 5: column i = [cos a, sin a, -y cos a + x sin a].
        B = np.vstack([np.cos(a), np.sin(a), -y * np.cos(a) + x * np.sin(a)])
        if force_closure(B):
            return B


def wrench_sequence(B: FloatArray, u_max: float, steps: int, seed: int = 0) -> list[FloatArray]:
    """A slowly varying demand that saturates about a quarter of the time.

    A direction d turns by about 0.01 rad per step; the demand is c B u(d), with u(d)
    a smoothed version of the thrusts reaching furthest along d (the zonotope's
    support point) and c sweeping 0.4 to 1.1, so c > 1 is mostly out of reach.
    """
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0.0, 2.0 * np.pi, 3)
    rate = np.array([1.0, 1.3, 0.7]) * 0.01
    axis_scale = np.abs(B).max(axis=1)  # puts moments and forces on a par
    ws = []
    for k in range(steps):
        d = np.sin(phase + rate * k) / axis_scale
        x = d @ B
        u = u_max / (1.0 + np.exp(-8.0 * x / np.abs(x).max()))
        ws.append((0.75 + 0.35 * np.sin(0.013 * k)) * (B @ u))
    return ws


def _median_us(alloc: Allocator, ws: list[FloatArray]) -> float:
    alloc.solve(ws[0])  # first call pays the cold start
    times = np.empty(len(ws))
    for k, w in enumerate(ws):
        t0 = time.perf_counter()
        alloc.solve(w)
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def _median_us_fn(fn, ws: list[FloatArray]) -> float:
    fn(ws[0])
    times = np.empty(len(ws))
    for k, w in enumerate(ws):
        t0 = time.perf_counter()
        fn(w)
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def bench_allocators(sizes: tuple[int, ...] = (6, 24, 100, 1000), repeats: int = 300, u_max: float = 50.0) -> list[dict]:
    """Median per-solve latency (us) of daqp (N <= 100), osqp and bvls, one dict per N.

    Each method is warm-started along the same slowly varying sequence of ``repeats``
    wrenches on a seeded random layout with force closure. Keys: "N", "daqp_us"
    (None above DAQP_BENCH_MAX_N), "osqp_us", "bvls_us"; and the default method three ways:
    "held_us" (make_allocator once, then solve), "oneshot_us" (engine.allocate per call, which keeps the set-up
    solvers of recent geometries), "fresh_us" (a new allocator per call: what a one-shot cost before that cache).
    """
    from engine.allocation import allocate, default_allocator_name, make_allocator

    rows = []
    for n in sizes:
        B = rectangle_layout(n, seed=n)
        ws = wrench_sequence(B, u_max, repeats, seed=n)
        rows.append(
            {
                "N": n,
                "daqp_us": _median_us(DaqpAllocator(B, u_max), ws) if n <= DAQP_BENCH_MAX_N else None,
                "osqp_us": _median_us(OsqpAllocator(B, u_max), ws),
                "bvls_us": _median_us(BvlsAllocator(B, u_max), ws),
                "held_us": _median_us(make_allocator(default_allocator_name(n), B, u_max), ws),
                "oneshot_us": _median_us_fn(lambda w, B=B: allocate(B, w, u_max), ws),
                "fresh_us": _median_us_fn(lambda w, B=B, n=n: make_allocator(default_allocator_name(n), B, u_max).solve(w),
                                          ws[: max(20, len(ws) // 10)]),
            }
        )
    return rows
