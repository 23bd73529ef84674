"""The pose in which a rigid body comes to rest on a horizontal table (quasi-static toppling).

A body placed on a table with its lowest point under it is in equilibrium only when its centre of
mass lies over its support: the convex hull of the points touching the table (for a soft body,
grown by the radius of its contact patch under its own weight). Otherwise it tips: about its lowest
vertex towards the centre of mass, or about the edge of its support nearest to the centre of mass's
projection, until another point touches; then again, until the support holds it. This is the
quasi-static limit of toppling (no rebound, no sliding: rotations only, the centre of mass
descending at each step), on the convex hull of the given points (a polyhedron's points that touch a
plane are hull vertices).

The grasp-body model puts the table contact on the mesh nodes (a penalty per node), so a body on a
single node or on a line of nodes is held against tipping by nothing but the fingers; the
orchestrator turns such a body onto its resting pose before it plans the grasp
(:func:`orchestrator.run.pipeline.prepare_object`), as a real object settles on the table before the
robot sees it. SI units (m, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RestingPose", "resting_pose", "contact_patch", "rotate"]

#: relative height tolerance (of the body size) for points that touch the table together (round-off)
_TOUCH_TOL = 1e-9


@dataclass(frozen=True)
class RestingPose:
    """Where a body placed on the table comes to rest: ``rotation`` (3, 3), to apply about the
    centre of mass, ``support`` the indices of the points on the table in that pose, ``offset`` (m)
    the distance of the centre of mass's projection from the support's convex hull before any
    rotation (0 inside), ``angle`` (rad) the total rotation, ``pivots`` the number of tipping steps."""

    rotation: np.ndarray
    support: tuple[int, ...]
    offset: float
    angle: float
    pivots: int

    @property
    def moved(self) -> bool:
        return self.pivots > 0


def contact_patch(weight: float, radius: float, modulus: float, nu: float) -> tuple[float, float]:
    """The contact patch of an elastic sphere of ``radius`` (m), Young's modulus ``modulus`` (Pa) and
    Poisson's ratio ``nu`` resting under its ``weight`` (N) on a rigid plane (Hertz): its radius
    a = (3 W R / (4 E*))^(1/3) with E* = E / (1 - nu^2), and the indentation a^2 / R (m)."""
    e_star = modulus / (1.0 - nu * nu)
    a = float((3.0 * weight * radius / (4.0 * e_star)) ** (1.0 / 3.0))
    return a, a * a / radius


def _touching(points: np.ndarray, tol: float) -> np.ndarray:
    z = points[:, 2]
    return np.flatnonzero(z <= z.min() + tol)


def _nearest_on_hull(xy: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, tuple[int, ...], float]:
    """The point of the convex hull of ``xy`` (k, 2) nearest to ``q`` (2,): (point, the indices into
    ``xy`` of the vertex or edge it lies on (empty when q is inside), distance)."""
    from scipy.spatial import ConvexHull, QhullError

    k = len(xy)
    if k == 1:
        return xy[0], (0,), math.hypot(*(q - xy[0]))
    try:
        ring = list(ConvexHull(xy).vertices) if k >= 3 else None
    except QhullError:   # collinear points: the support is a segment
        ring = None
    if ring is None:
        d = xy - xy[0]
        axis = d[np.argmax(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])]
        t = d[:, 0] * axis[0] + d[:, 1] * axis[1]
        ring = [int(np.argmin(t)), int(np.argmax(t))]
    else:
        # inside a proper polygon (counter-clockwise ring from qhull)?
        inside = True
        for a, b in zip(ring, ring[1:] + ring[:1]):
            e, r = xy[b] - xy[a], q - xy[a]
            if e[0] * r[1] - e[1] * r[0] < 0:
                inside = False
                break
        if inside:
            return q, (), 0.0
    best = (np.inf, None, ())
    edges = list(zip(ring, ring[1:] + ring[:1])) if len(ring) >= 3 else [tuple(ring)]
    for a, b in edges:
        e = xy[b] - xy[a]
        r = q - xy[a]
        t = float(np.clip((r[0] * e[0] + r[1] * e[1]) / (e[0] * e[0] + e[1] * e[1]), 0.0, 1.0))
        p = xy[a] + t * e
        d = math.hypot(*(q - p))
        on = (a,) if t == 0.0 else (b,) if t == 1.0 else (a, b)
        if d < best[0] - 1e-15:
            best = (d, p, on)
    return best[1], best[2], best[0]


# Elementwise arithmetic in a fixed order, never BLAS (``@``, ``np.dot``, ``einsum``) or vectorised sums,
# whose last bits depend on the CPU's kernels: the turned mesh's coordinates are literals of the body
# model, whose text is the FMU's cache key (the same rule as orchestrator.model.portable).

def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1], u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def rotate(R: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points`` (..., 3) turned by the rotation matrix ``R`` (3, 3), portably (R p for each row)."""
    return np.stack([_dot(points, R[k]) for k in range(3)], axis=-1)


def _matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    return np.array([[A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j] for j in range(3)] for i in range(3)])


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / math.sqrt(float(_dot(axis, axis)))
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * _matmul(K, K)


def resting_pose(points, com, *, patch_radius: float = 0.0, sink: float = 0.0, max_pivots: int = 100) -> RestingPose:
    """The resting pose of a rigid body with these ``points`` (N, 3), m (its mesh nodes: the hull
    vertices are the ones that matter) and centre of mass ``com`` (3,), z up, placed on a table
    under its lowest point.

    The body stays as it is when the centre of mass's projection lies within ``patch_radius`` (m) of
    the support, the hull of the points within ``sink`` (m) of the lowest (a soft body sinks that
    much into its contact patch, which carries that much offset: :func:`contact_patch`). Otherwise it tips about the support's vertex or
    edge nearest the projection, downhill for the centre of mass, to the smallest angle at which
    another point touches; and again, up to ``max_pivots`` steps (a body that keeps rolling, e.g. a
    sphere whose mesh is not balanced, stops there). Rotations are about the centre of mass's
    horizontal position; the returned ``rotation`` is to be applied to the points about ``com``."""
    pts0 = np.asarray(points, float)
    c = np.asarray(com, float)
    size = float(np.ptp(pts0, axis=0).max())
    tol = max(_TOUCH_TOL * size, float(sink))
    from scipy.spatial import ConvexHull

    hull_idx = np.unique(ConvexHull(pts0).vertices)
    total = np.eye(3)
    offset0 = None
    pivots = 0
    for _ in range(max_pivots + 1):
        p = rotate(total, pts0[hull_idx] - c)      # hull points in the present pose, about the COM
        on = _touching(p, tol)
        nearest, at, dist = _nearest_on_hull(p[on, :2], np.zeros(2))
        if offset0 is None:
            offset0 = dist
        if dist <= patch_radius or pivots == max_pivots:
            break
        pivot_pts = p[on][list(at)]
        q = np.array([nearest[0], nearest[1], p[:, 2].min()])   # the pivot point on the table
        if len(at) == 2:           # about the support's edge
            axis = pivot_pts[1] - pivot_pts[0]
            axis[2] = 0.0
        else:                      # about a vertex: the axis is horizontal, normal to the COM's direction
            d = -q[:2]
            axis = np.array([-d[1], d[0], 0.0])
        axis /= math.sqrt(float(_dot(axis, axis)))
        # rotating by +angle about the axis through q must lower the COM (at the origin)
        if _cross(axis, -q)[2] > 0:
            axis = -axis
        r = p - q
        r_perp = r - _dot(r, axis)[:, None] * axis
        A = r_perp[:, 2]                            # z(angle) = A cos + B sin
        B = _cross(axis, r_perp)[:, 2]
        # smallest angle in (0, pi) at which a point not on the axis comes down to the table
        cand = []
        for a_, b_, rp in zip(A, B, r_perp):
            if math.sqrt(float(_dot(rp, rp))) <= tol or b_ >= 0:  # on the axis, or rising
                continue
            ang = math.atan2(a_, -b_)                 # root of a cos + b sin = 0 with z decreasing
            if ang > 1e-12:
                cand.append(ang)
        if not cand:
            break
        angle = min(cand)
        R = _rotation(axis, angle)
        # rotate about q: p' = q + R (p - q); as a rotation about the COM plus a translation
        total = _matmul(R, total)
        pivots += 1
    on = _touching(rotate(total, pts0 - c), tol)
    angle = math.acos(max(-1.0, min(1.0, (np.trace(total) - 1.0) / 2.0)))
    return RestingPose(total, tuple(int(i) for i in on), float(offset0), angle, pivots)
