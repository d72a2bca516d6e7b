"""The paper's baseline [2]: commutation over opposing pairs of tugs.

For layouts like (23), where tugs come in pairs pushing in exactly opposite
directions (b_j = -b_i), three pairs act like three two-way thrusters. The signed
pair forces are f = P^{-1} w with P the 3 x 3 matrix of one column per pair; f+
goes to one tug of each pair and f- to the other, then each is clipped to its
u_max. There is no saturation handling: an unattainable w is simply clipped, which
is the point of comparison with the optimization methods.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike

from .base import AllocationError, Allocator, BoolArray, FloatArray

PAIR_TOL = 1e-6  # |b_i + b_j| allowed, relative to max(1, |b_i|), for an opposing pair
_MAX_PAIRS_SEARCHED = 40  # C(40, 3) = 9880 candidate triples


def find_opposing_pairs(B: FloatArray, tol: float = PAIR_TOL) -> list[tuple[int, int]]:
    """Disjoint pairs (i, j), i < j, of nonzero columns with b_j = -b_i within tol (greedy, in order)."""
    n = B.shape[1]
    scale = np.maximum(1.0, np.abs(B).max(axis=0))
    taken = np.abs(B).max(axis=0) <= tol  # a zero column opposes nothing
    pairs = []
    for i in range(n):
        if taken[i]:
            continue
        close = (np.abs(B + B[:, [i]]).max(axis=0) <= tol * scale[i]) & ~taken
        close[: i + 1] = False
        js = np.flatnonzero(close)
        if js.size:
            taken[i] = taken[js[0]] = True
            pairs.append((i, int(js[0])))
    return pairs


def commutation_thrusts(f: ArrayLike, positive: ArrayLike, negative: ArrayLike, n: int) -> np.ndarray:
    """Split signed pair forces f into thrusts: f+ to each pair's `positive` tug, f- to its `negative` one.

    One allocation: f, positive, negative (3,), returns u (n,). Many (engine.batch): (3, C) each, one column per
    problem, returns (n, C). Tugs in no pair get 0; clipping to u_max and masks are the caller's (as for every
    Allocator)."""
    f = np.asarray(f, dtype=float)
    u = np.zeros((n, *f.shape[1:]))
    # Plain fancy indexing (np.put_along_axis builds the same index in Python, several times the cost per tick).
    cols = () if f.ndim == 1 else (np.arange(f.shape[1]),)
    u[(np.asarray(positive), *cols)] = np.maximum(f, 0.0)
    u[(np.asarray(negative), *cols)] = np.maximum(-f, 0.0)
    return u


class CommutationAllocator(Allocator):
    """Commutation over three opposing pairs (paper ref [2]); raises AllocationError on other layouts.

    Of all triples of pairs the best conditioned one is used (largest volume of the
    normalized columns); tugs in no chosen pair stay at 0. Commutation cannot
    compensate a missing tug: with a mask the pair's other tug still gets its own
    share and the masked-out tug's share is dropped (0), so B u no longer equals w.
    """

    name = "commutation"

    def _setup(self) -> None:
        B = self._B
        pairs = find_opposing_pairs(B)
        if len(pairs) < 3:
            raise AllocationError(
                f"commutation needs three pairs of tugs pushing in exactly opposite directions "
                f"(b_j = -b_i); this layout has {len(pairs)}: {pairs}"
            )
        cand = pairs[:_MAX_PAIRS_SEARCHED]
        reps = np.array([B[:, i] / np.linalg.norm(B[:, i]) for i, _ in cand])  # (k, 3)
        triples = np.array(list(combinations(range(len(cand)), 3)))
        vol = np.abs(np.linalg.det(reps[triples]))
        best = int(np.argmax(vol))
        if vol[best] < 1e-9:
            raise AllocationError(
                f"commutation needs three opposing pairs with linearly independent directions; "
                f"the pairs {pairs} span fewer than three wrench directions"
            )
        chosen = [cand[k] for k in triples[best]]
        self._pairs = tuple(chosen)
        self._rep = np.array([i for i, _ in chosen])
        self._partner = np.array([j for _, j in chosen])
        self._P_inv = np.linalg.inv(B[:, self._rep])

    @property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        """The three (positive, negative) tug index pairs in use."""
        return self._pairs

    @property
    def positive(self) -> np.ndarray:
        """(3,) the tug of each pair that takes a positive pair force (a copy)."""
        return self._rep.copy()

    @property
    def negative(self) -> np.ndarray:
        """(3,) the tug of each pair that takes a negative pair force (a copy)."""
        return self._partner.copy()

    @property
    def pair_inverse(self) -> np.ndarray:
        """P^-1 (3, 3): the signed pair forces f = P^-1 w of a wrench (a copy)."""
        return self._P_inv.copy()

    def _solve(self, w: FloatArray, mask: BoolArray | None) -> FloatArray:
        return commutation_thrusts(self._P_inv @ w, self._rep, self._partner, self._B.shape[1])
