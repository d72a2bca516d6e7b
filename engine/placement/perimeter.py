"""The hull's perimeter as arc length `s` (m, counter-clockwise from vertex 0): stations, inward normals,
spacing; the tolerances and default sizes of placement."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from ..hull import Hull

_PAR = 1e-9      # relative |b_j x b_k| at or below which two columns count as parallel
_TOL = 1e-9      # objective values at or below this (N, or factor) count as zero: no closure
_REL = 1e-9      # relative improvement a move must make to be taken


class PlacementError(ValueError):
    """Inputs no placement can satisfy (too few tugs, spacing that does not fit, bad arguments)."""


def min_tugs(tolerate: int = 0) -> int:
    """Fewest tugs that can keep force closure after any loss of `tolerate` tugs in the planar wrench space.

    Every open half-space of R^3 must hold at least k + 1 pushes. In general position a plane through two
    pushes leaves the other N - 2 on its two sides; tilting it puts both pushes on the fuller side, so the
    other side holds at most (N - 2) // 2: N >= 2k + 4 (4 for closure, 6 for single-loss tolerance)."""
    return 2 * int(tolerate) + 4


def default_length(hull: Hull) -> float:
    """Half the hull's largest dimension (m): the moment scale of the capability objective."""
    v = hull.vertices
    d = np.sqrt(((v[:, None, :] - v[None, :, :]) ** 2).sum(-1))
    return 0.5 * float(d.max())


def default_spacing(hull: Hull, n: int) -> float:
    """A default minimum spacing (m) along the hull between contacts: a tenth of the largest dimension (a tug's
    beam on a barge), at most half the mean gap perimeter / N."""
    return min(0.2 * default_length(hull), Perimeter(hull).length / (2.0 * n))


# ----------------------------------------------------------------------------------------------------------
# the perimeter


class Perimeter:
    """Arc-length parametrisation of a hull's boundary, with the push directions allowed at each point."""

    def __init__(self, hull: Hull) -> None:
        v = np.asarray(hull.vertices, dtype=float)
        e = np.roll(v, -1, axis=0) - v
        ln = np.hypot(e[:, 0], e[:, 1])
        self.hull = hull
        self.vertices = v
        self.edges = e
        self.edge_length = ln
        self.start = np.concatenate(([0.0], np.cumsum(ln)[:-1]))  # arc length of vertex k
        self.length = float(ln.sum())
        nrm = np.arctan2(e[:, 0], -e[:, 1])  # inward (left) normal of a CCW edge: (-e_y, e_x)
        self.normal = nrm
        # At vertex k the normal cone runs CCW from the normal of edge k-1 to that of edge k.
        turn = np.mod(nrm - np.roll(nrm, 1), 2 * math.pi)
        self.vertex_lo = np.roll(nrm, 1)
        self.vertex_hi = np.roll(nrm, 1) + turn

    def wrap(self, s: ArrayLike) -> np.ndarray:
        return np.mod(s, self.length)

    def locate(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(edge index, fraction along it) of arc positions s."""
        s = self.wrap(np.asarray(s, dtype=float))
        k = np.clip(np.searchsorted(self.start, s, side="right") - 1, 0, len(self.start) - 1)
        return k, (s - self.start[k]) / self.edge_length[k]

    def point(self, s: ArrayLike) -> np.ndarray:
        """Body-frame points (..., 2) at arc positions s."""
        k, f = self.locate(s)
        return self.vertices[k] + f[..., None] * self.edges[k]

    def vertex_at(self, s: float, tol: float = 1e-9) -> int:
        """Index of the vertex at arc position s (scalar), or -1."""
        s = float(self.wrap(s))
        d = np.abs(self.start - s)
        d = np.minimum(d, self.length - d)
        k = int(np.argmin(d))
        return k if d[k] <= tol else -1

    def allowed(self, s: float, cone: float) -> tuple[float, float]:
        """The allowed push directions (rad, lo <= hi) at arc position s: within `cone` of an inward normal
        (at a vertex, of any direction of its normal cone)."""
        k = self.vertex_at(s)
        if k >= 0:
            return float(self.vertex_lo[k] - cone), float(self.vertex_hi[k] + cone)
        e, _ = self.locate(s)
        n = float(self.normal[int(e)])
        return n - cone, n + cone

    def project(self, points: ArrayLike) -> np.ndarray:
        """Arc positions of the boundary points nearest to body-frame points (k, 2)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        v, e, ln = self.vertices, self.edges, self.edge_length
        f = np.clip(np.einsum("kej,ej->ke", p[:, None, :] - v[None], e) / ln**2, 0.0, 1.0)
        q = v[None] + f[..., None] * e[None]
        d = np.hypot(*(p[:, None, :] - q).transpose(2, 0, 1))
        k = np.argmin(d, axis=1)
        return self.wrap(self.start[k] + f[np.arange(len(p)), k] * ln[k])

    def arc_distance(self, a: ArrayLike, b: ArrayLike) -> np.ndarray:
        """Shortest distance along the perimeter between arc positions a and b (broadcast)."""
        d = np.abs(self.wrap(np.asarray(a, dtype=float)) - self.wrap(np.asarray(b, dtype=float)))
        return np.minimum(d, self.length - d)

    def stations(self, step: float, cone: float, n_dir: int | None = None,
                 extra: Iterable[tuple[float, float]] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Candidate stations (arc position, push direction): a grid of `step` (m) on every edge plus every vertex
        (with its normal cone fanned out), plus `extra` (s, alpha) pairs. Returns (s (M,), alpha (M,))."""
        S, A = [], []
        nd = 1 if cone <= 0 else (n_dir or 5)
        offs = np.linspace(-cone, cone, nd) if nd > 1 else np.zeros(1)
        for k, (s0, ln) in enumerate(zip(self.start, self.edge_length)):
            m = max(1, int(math.ceil(ln / step)))
            ss = s0 + ln * np.arange(1, m) / m
            for o in offs:
                S.append(ss)
                A.append(np.full(ss.size, self.normal[k] + o))
            lo, hi = self.vertex_lo[k] - cone, self.vertex_hi[k] + cone
            nv = max(3, int(math.ceil((hi - lo) / math.radians(10.0))) + 1)
            S.append(np.full(nv, s0))
            A.append(np.linspace(lo, hi, nv))
        for s, a in extra:
            S.append(np.array([float(self.wrap(s))]))
            A.append(np.array([float(a)]))
        return np.concatenate(S), np.concatenate(A)
