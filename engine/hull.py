"""Hull geometry and tug contacts, eq (4)-(5): the geometry that produces the effectiveness matrix B.

A hull is a convex polygon in the body frame, its vertices counter-clockwise about the centroid (the body
origin). A tug contact is the point where the tug pushes and its push direction alpha (rad, from the body
x axis, counter-clockwise). Contacts come in three forms: (theta, alpha) with the point on the hull boundary on
the ray at angle theta from the centroid (the paper's eq (4)); polar (r, theta) as in the paper's layout (23);
or a body-frame point (x, y).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["PAPER_LAYOUT", "Hull", "Layout", "default_bias_max", "effectiveness_matrix"]


def effectiveness_matrix(points: ArrayLike, alpha: ArrayLike) -> np.ndarray:
    """B of eq (5), shape (3, N): column i = [cos a_i, sin a_i, -y_i cos a_i + x_i sin a_i]."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    a = np.asarray(alpha, dtype=float).reshape(-1)
    if p.shape[0] != a.size:
        raise ValueError(f"alpha: {a.size} push directions for {p.shape[0]} contact points")
    c, s = np.cos(a), np.sin(a)
    return np.vstack([c, s, -p[:, 1] * c + p[:, 0] * s])


class Hull:
    """A convex hull polygon, stored with its centroid at the origin."""

    def __init__(self, vertices: ArrayLike, name: str = "polygon", *, recenter: bool = True) -> None:
        v = np.asarray(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise ValueError("hull.vertices: need at least 3 [x, y] vertices")
        if not np.all(np.isfinite(v)):
            raise ValueError("hull.vertices: must be finite")
        area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
        if abs(area2) < 1e-12:
            raise ValueError("hull.vertices: polygon has zero area")
        if area2 < 0:
            v = v[::-1].copy()
            area2 = -area2
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        if np.any(cross < -1e-12 * max(1.0, float(np.max(np.abs(v))) ** 2)):
            raise ValueError("hull.vertices: polygon is not convex")
        if recenter:
            x, y = v[:, 0], v[:, 1]
            xn, yn = np.roll(x, -1), np.roll(y, -1)
            k = x * yn - xn * y
            cx = float(np.sum((x + xn) * k) / (3.0 * area2))
            cy = float(np.sum((y + yn) * k) / (3.0 * area2))
            v = v - [cx, cy]
        if not self._contains_origin(v):
            raise ValueError("hull.vertices: the body origin must lie inside the hull")
        self.vertices = v
        self.vertices.flags.writeable = False
        self.name = name

    @staticmethod
    def _contains_origin(v: np.ndarray) -> bool:
        e = np.roll(v, -1, axis=0) - v
        return bool(np.all(e[:, 0] * (-v[:, 1]) - e[:, 1] * (-v[:, 0]) > 0))

    # Built-in hulls -------------------------------------------------------------------------------------
    @classmethod
    def rectangle(cls, length: float, width: float) -> Hull:
        """A rectangular barge, length along body x (m)."""
        if not (length > 0 and width > 0 and math.isfinite(length) and math.isfinite(width)):
            raise ValueError(f"hull: length and width must be positive, got {length!r}, {width!r}")
        a, b = length / 2, width / 2
        return cls([[-a, -b], [a, -b], [a, b], [-a, b]], name=f"rectangle {length:g} m x {width:g} m")

    @classmethod
    def yard_patrol(cls) -> Hull:
        """The 1:36 USNA yard-patrol model of Section VI: about 1.0 m x 0.3 m, a tapered bow at +x."""
        v = [[-0.5, -0.15], [0.22, -0.15], [0.4, -0.09], [0.5, 0.0], [0.4, 0.09], [0.22, 0.15], [-0.5, 0.15]]
        return cls(v, name="yard-patrol 1:36")

    @classmethod
    def paper_sim(cls) -> Hull:
        """A symmetric hexagon whose boundary holds every contact of the paper's layout (23)."""
        v = [[-0.6, 0.0], [-0.19, -0.19], [0.19, -0.19], [0.6, 0.0], [0.19, 0.19], [-0.19, 0.19]]
        return cls(v, name="paper-sim hexagon", recenter=False)

    # Boundary queries -------------------------------------------------------------------------------------
    def _ray(self, theta: float) -> tuple[float, int]:
        """Distance from the centroid to the boundary along angle theta, and the edge index hit."""
        d = np.array([math.cos(theta), math.sin(theta)])
        v = self.vertices
        e = np.roll(v, -1, axis=0) - v
        # Solve t d = v_k + s e_k for each edge; keep the edge with s in [0, 1] and t > 0.
        den = d[0] * (-e[:, 1]) - d[1] * (-e[:, 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (v[:, 0] * (-e[:, 1]) - v[:, 1] * (-e[:, 0])) / den
            s = (d[0] * v[:, 1] - d[1] * v[:, 0]) / den
        ok = np.isfinite(t) & (t > 0) & (s >= -1e-12) & (s <= 1 + 1e-12)
        k = int(np.argmin(np.where(ok, t, np.inf)))
        return float(t[k]), k

    def boundary_point(self, theta: float) -> np.ndarray:
        """[x, y] of the boundary point on the ray at angle theta (rad) from the centroid, eq (4)."""
        t, _ = self._ray(theta)
        return np.array([t * math.cos(theta), t * math.sin(theta)])

    def contact(self, *, theta: float | None = None, r: float | None = None, x: float | None = None,
                y: float | None = None) -> tuple[tuple[float, float], float]:
        """A tug's contact point [m, body frame] and its polar angle from the centroid [rad], given as one of:
        a point (x, y); polar (r, theta); or theta alone, the hull's boundary on that ray (eq (4)). The one
        place scenario files, fleet files and the console's tug edits turn a contact into a point."""
        if x is not None or y is not None:
            if x is None or y is None:
                raise ValueError("a contact point needs both x and y")
            return (float(x), float(y)), math.atan2(y, x)
        if theta is None:
            raise ValueError("a contact needs theta, or x and y")
        if r is not None:
            return (r * math.cos(theta), r * math.sin(theta)), float(theta)
        bx, by = self.boundary_point(theta)
        return (float(bx), float(by)), float(theta)

    def inward_normal(self, theta: float) -> float:
        """Push direction alpha (rad) along the inward normal of the edge at angle theta."""
        t, k = self._ray(theta)
        v = self.vertices
        n = len(v)
        p = t * np.array([math.cos(theta), math.sin(theta)])
        edges = [k]
        # At a vertex, bisect the normals of the two edges that meet there.
        if np.hypot(*(p - v[k])) < 1e-9:
            edges.append((k - 1) % n)
        elif np.hypot(*(p - v[(k + 1) % n])) < 1e-9:
            edges.append((k + 1) % n)
        nx = ny = 0.0
        for j in edges:
            e = v[(j + 1) % n] - v[j]
            le = math.hypot(e[0], e[1])
            nx, ny = nx - e[1] / le, ny + e[0] / le  # the left normal of a CCW edge points inward
        return math.atan2(ny, nx)

    def theta_of(self, point: Sequence[float] | np.ndarray) -> float:
        """The angle theta of a body-frame point (the inverse of boundary_point for boundary points)."""
        return math.atan2(float(point[1]), float(point[0]))

    def project(self, point: Sequence[float] | np.ndarray) -> tuple[float, np.ndarray]:
        """Snap a body-frame point to the boundary along its ray from the centroid: (theta, point)."""
        th = self.theta_of(point)
        return th, self.boundary_point(th)

    def boundary_distance(self, point: ArrayLike) -> float:
        """Distance (m) from a body-frame point to the hull's boundary (its nearest edge), inside or outside."""
        p = np.asarray(point, dtype=float).reshape(2)
        a = self.vertices
        b = np.roll(a, -1, axis=0)
        e = b - a
        t = np.clip(np.einsum("ij,ij->i", p - a, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-300), 0.0, 1.0)
        d = p - (a + t[:, None] * e)
        return float(np.sqrt(np.min(np.einsum("ij,ij->i", d, d))))

    def size(self) -> tuple[float, float]:
        """Extent (m) along body x and y."""
        dx, dy = np.ptp(self.vertices, axis=0)
        return float(dx), float(dy)


@dataclass(frozen=True)
class Layout:
    """The tug set: contact points (N, 2) in the body frame (m), push directions alpha (N,) (rad), limits (N,) (N)."""

    points: np.ndarray
    alpha: np.ndarray
    u_max: np.ndarray

    def __post_init__(self) -> None:
        p = np.array(self.points, dtype=float).reshape(-1, 2)
        a = np.array(self.alpha, dtype=float).reshape(-1)
        u = np.broadcast_to(np.asarray(self.u_max, dtype=float), a.shape).copy()
        if p.shape[0] != a.size:
            raise ValueError(f"tugs: {p.shape[0]} contact points but {a.size} push directions")
        for name, arr in (("points", p), ("alpha", a), ("u_max", u)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"tugs.{name}: must be finite")
        if np.any(u <= 0):
            raise ValueError(f"tugs.u_max: must be > 0, got {u.tolist()}")
        for arr in (p, a, u):
            arr.flags.writeable = False
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "u_max", u)

    @property
    def n(self) -> int:
        return int(self.alpha.size)

    @property
    def B(self) -> np.ndarray:
        return effectiveness_matrix(self.points, self.alpha)

    @property
    def theta(self) -> np.ndarray:
        return np.arctan2(self.points[:, 1], self.points[:, 0])

    @classmethod
    def polar(cls, r: ArrayLike, theta: ArrayLike, alpha: ArrayLike, u_max: ArrayLike) -> Layout:
        """Contacts in the paper's polar form (23): x = r cos theta, y = r sin theta (angles in rad)."""
        r = np.asarray(r, dtype=float)
        th = np.asarray(theta, dtype=float)
        # Layout.__post_init__ takes any array-likes (a float u_max: every tug's), its fields declare the result
        return cls(np.column_stack([r * np.cos(th), r * np.sin(th)]), alpha, u_max)  # type: ignore[arg-type]

    @classmethod
    def on_hull(cls, hull: Hull, theta: ArrayLike, alpha: ArrayLike | None = None,
                u_max: ArrayLike = 1.0) -> Layout:
        """Contacts on the hull boundary at angles theta (rad); alpha defaults to the inward normals."""
        th = np.asarray(theta, dtype=float).reshape(-1)
        pts = np.array([hull.boundary_point(t) for t in th]).reshape(-1, 2)
        al = np.array([hull.inward_normal(t) for t in th]) if alpha is None else np.asarray(alpha, dtype=float)
        return cls(pts, al, u_max)  # type: ignore[arg-type]  # a float u_max: every tug's (Layout.__post_init__)

    def replace(self, i: int, *, point: ArrayLike | None = None, alpha: float | None = None,
                u_max: float | None = None) -> Layout:
        """A copy with tug i changed."""
        p, a, u = self.points.copy(), self.alpha.copy(), self.u_max.copy()
        if point is not None:
            p[i] = point
        if alpha is not None:
            a[i] = alpha
        if u_max is not None:
            u[i] = u_max
        return Layout(p, a, u)

    def as_dict(self) -> dict:
        return {
            "points": self.points.tolist(),
            "theta_deg": np.degrees(self.theta).tolist(),
            "alpha_deg": np.degrees(self.alpha).tolist(),
            "u_max": self.u_max.tolist(),
        }


#: The paper's layout (23): (r (m), theta (deg), alpha (deg)) per tug.
PAPER_LAYOUT = (
    (0.60, 0.0, 180.0),
    (0.27, 45.0, 270.0),
    (0.19, 90.0, 270.0),
    (0.60, 180.0, 0.0),
    (0.27, 315.0, 90.0),
    (0.19, 270.0, 90.0),
)


def default_bias_max(layout: Layout) -> tuple[float, float, float]:
    """The load estimate's projection bound where a scenario does not set `controller.bias_max`: per axis, the
    largest |Fx|, |Fy|, |Mz| the whole swarm could ever push against (sum_i |B_ji| u_max_i; a load beyond it
    could not be held anyway)."""
    b = np.abs(layout.B) @ np.asarray(layout.u_max, dtype=float)
    return (float(b[0]), float(b[1]), float(b[2]))
