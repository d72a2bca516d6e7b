"""Geometry the scene draws with: the yaw quaternion, polylines as segments, the hull's prism, a snapshot's
planned path. Pure functions (numpy), safe from any thread."""

from __future__ import annotations

import math

import numpy as np

from engine.trajectory import mission_axes

__all__ = ["planned_path", "prism", "quat_yaw", "rgb", "segments", "yaw_quat"]


def yaw_quat(psi: float) -> tuple[float, float, float, float]:
    """wxyz of a rotation by psi (rad) about +z."""
    return (math.cos(psi / 2.0), 0.0, 0.0, math.sin(psi / 2.0))


def quat_yaw(wxyz) -> float:
    """The yaw (rad, about +z) of a wxyz quaternion."""
    w, x, y, z = (float(a) for a in wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def planned_path(plan: dict | None, n: int = 200) -> np.ndarray | None:
    """(n, 3) poses of the trapezoid described by a snapshot's `plan` dict, or None (no plan, or regulation).

    Pure: rebuilds the axes (engine.trajectory.mission_axes: the straight track line, or eq (24) per axis) from
    start, goal, velocity and acceleration (what the planner used), so it is safe from any thread and never reads
    the autopilot."""
    if not plan or plan.get("regulate") or "start" not in plan or "velocity" not in plan:
        return None

    axes = mission_axes(plan["start"], plan["goal"], plan["velocity"], plan["acceleration"],
                        bool(plan.get("synchronized", True)), plan.get("max_speed_mps"))
    T = max(ax.tf for ax in axes)
    if T <= 0.0:
        return None
    t = np.linspace(0.0, T, n)
    return np.column_stack([ax.sample_array(t)[0] for ax in axes])


def segments(points: np.ndarray, z: float | None = None, closed: bool = False) -> np.ndarray:
    """(k, 2, 3) float32 segments of a polyline through points (m, 2 or 3)."""
    p = np.asarray(points, dtype=np.float32)
    if p.shape[1] == 2 or z is not None:
        p = np.column_stack([p[:, :2], np.full(len(p), 0.0 if z is None else z, np.float32)])
    if closed:
        p = np.vstack([p, p[:1]])
    if len(p) < 2:
        p = np.vstack([p, p]) if len(p) else np.zeros((2, 3), np.float32)
    return np.stack([p[:-1], p[1:]], axis=1).astype(np.float32)


def prism(vertices: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a convex polygon (CCW) extruded from z = 0 to `height`."""
    v = np.asarray(vertices, dtype=np.float32)
    n = len(v)
    bottom = np.column_stack([v, np.zeros(n, np.float32)])
    top = np.column_stack([v, np.full(n, height, np.float32)])
    verts = np.vstack([bottom, top]).astype(np.float32)
    faces = [(n, n + i, n + i + 1) for i in range(1, n - 1)]          # deck (fan, CCW from above)
    faces += [(0, i + 1, i) for i in range(1, n - 1)]                 # bottom
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]                   # sides, outward for CCW
    return verts, np.array(faces, dtype=np.uint32)


def rgb(c) -> np.ndarray:
    return np.array(c, dtype=np.uint8)
