"""The elementary operations the engine's laws are written with, for a float and for a batch axis.

Each law of the paper (the vessel model (1)-(3) and its RK4, the controller (14)-(15), the sensor and velocity
estimator of Section VI) is written once, as a function of its inputs' components and of an `Ops` bundle. With
`SCALAR` the components are Python floats: the single run's hot path (one control step must stay within tens of
microseconds, and plain float arithmetic is several times faster than NumPy calls on length-3 arrays). With
`ARRAY` every component is an ndarray with the batch on its axes (engine.batch: one column per run): the very same
arithmetic, in the same order, so a batched run reproduces a single one to rounding (only `cos`, `sin` may differ
in the last bit between libm and NumPy).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from typing import NamedTuple, Protocol, TypeAlias

import numpy as np

__all__ = ["ARRAY", "SCALAR", "Num", "Ops", "Vec", "fixed_order_sum", "wrap_angle", "wrap_angles"]

Num: TypeAlias = float | np.ndarray
"""A float or an ndarray: a component the laws are written over (a float with `SCALAR`: one run; an ndarray of
runs with `ARRAY`), or what an elementwise function takes or gives (one number, or an array of them)."""


class Vec(Protocol):
    """A vector of components the laws unpack (`x, y, psi = pose`): a tuple or list of Nums, or an ndarray with
    the components on axis 0 (its rows, each a Num). One protocol rather than `Sequence[Num] | np.ndarray`: what
    the union unpacks to made mypy check every operation of a law over each of its members (ten times longer)."""

    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Num]: ...
    def __getitem__(self, i: int, /) -> Num: ...


_TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Wrap an angle (rad) to (-pi, pi]."""
    a = math.fmod(a + math.pi, _TWO_PI)
    if a <= 0.0:
        a += _TWO_PI
    return a - math.pi


def wrap_angles(a: Num) -> np.ndarray:
    """wrap_angle elementwise (ndarray in, ndarray out), bit for bit the same arithmetic."""
    a = np.fmod(a + math.pi, _TWO_PI)
    a = np.where(a <= 0.0, a + _TWO_PI, a)
    return a - math.pi


def fixed_order_sum(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Sum over `axis` (the tugs) in a fixed order, so a run's sums do not depend on the batch's width (NumPy's
    pairwise reductions group by the array's shape)."""
    if axis:
        x = np.moveaxis(x, axis, 0)
    if x.shape[0] < 2:
        return x[0].copy()
    acc = x[0] + x[1]
    for i in range(2, x.shape[0]):
        acc += x[i]
    return acc


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


def _clip_array(x: Num, lo: Num, hi: Num) -> np.ndarray:
    # Two ufunc calls (np.where twice took three times as long on a run's few numbers); for lo <= hi the same
    # numbers as _clip, NaN kept as NaN.
    return np.minimum(np.maximum(x, lo), hi)


def _select(cond: bool, a: Num, b: Num) -> Num:
    return a if cond else b


def _each(f: Callable[..., Num], *vectors: Sequence[Num]) -> tuple[Num, ...]:
    return tuple(map(f, *vectors))


def _each_array(f: Callable[..., Num], *vectors: Vec) -> np.ndarray:
    return np.asarray(f(*(np.asarray(v) for v in vectors)))


class Ops(NamedTuple):
    """cos, sin, wrap to (-pi, pi], clip(x, lo, hi), round half to even, select(cond, a, b), and
    each(f, *vectors): f applied component by component to vectors of equal length (a tuple back with `SCALAR`;
    with `ARRAY`, f applied once to the vectors stacked into arrays, the components on axis 0: the same
    arithmetic, one NumPy call per operation instead of one per component)."""

    cos: Callable
    sin: Callable
    wrap: Callable
    clip: Callable
    round: Callable
    select: Callable
    each: Callable


SCALAR = Ops(math.cos, math.sin, wrap_angle, _clip, round, _select, _each)
# np.rint is np.round without its Python wrapper (half to even, as round and np.round).
ARRAY = Ops(np.cos, np.sin, wrap_angles, _clip_array, np.rint, np.where, _each_array)
