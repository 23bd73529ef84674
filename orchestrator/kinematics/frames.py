"""Frames and poses: object frame WobjO, user frame WobjU, arm base. Poses are pinocchio SE3 (m, rad).

At the user boundary a pose is x, y, z in mm and ZYZ Euler angles in degrees (intrinsic z-y'-z'',
the same as scipy's ``Rotation.from_euler('ZYZ', ...)``): R = Rz(a) @ Ry(b) @ Rz(c).
Chain: base_T_obj = base_T_user @ user_T_obj.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..errors import InputError


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def zyz_to_matrix(a: float, b: float, c: float) -> np.ndarray:
    """Intrinsic ZYZ Euler angles (rad) -> rotation matrix Rz(a) Ry(b) Rz(c)."""
    return rot_z(a) @ rot_y(b) @ rot_z(c)


def matrix_to_zyz(R: np.ndarray) -> tuple[float, float, float]:
    """Rotation matrix -> intrinsic ZYZ angles (rad), b in [0, pi]; at b = 0 or pi, c = 0 by convention."""
    R = np.asarray(R, dtype=float)
    b = math.atan2(math.hypot(R[0, 2], R[1, 2]), R[2, 2])
    if math.sin(b) > 1e-9:
        a = math.atan2(R[1, 2], R[0, 2])
        c = math.atan2(R[2, 1], -R[2, 0])
    elif R[2, 2] > 0:  # b = 0: only a + c is defined
        a, c = math.atan2(R[1, 0], R[0, 0]), 0.0
    else:  # b = pi: only a - c is defined
        a, c = math.atan2(-R[0, 1], -R[0, 0]), 0.0
    return a, b, c


def pose_from_user(xyz_mm, zyz_deg, *, source: str | None = None, field: str = "pose") -> pin.SE3:
    """User pose (x, y, z mm; ZYZ deg) -> SE3 (m, rad)."""
    try:
        p = np.asarray(xyz_mm, dtype=float).reshape(3)
        e = np.asarray(zyz_deg, dtype=float).reshape(3)
    except (TypeError, ValueError) as exc:
        raise InputError(f"expected 3 numbers for the position (mm) and 3 ZYZ angles (deg): {exc}",
                         source=source, field=field) from None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(e))):
        raise InputError("pose values must be finite numbers", source=source, field=field)
    return pin.SE3(zyz_to_matrix(*np.radians(e)), p / 1000.0)


def pose_to_user(M: pin.SE3) -> tuple[list[float], list[float]]:
    """SE3 -> (x, y, z mm; ZYZ deg)."""
    return (M.translation * 1000.0).tolist(), list(np.degrees(matrix_to_zyz(M.rotation)))


def frame_from_z(origin: np.ndarray, z_axis: np.ndarray, x_hint: np.ndarray | None = None) -> pin.SE3:
    """A right-handed frame at ``origin`` whose Z axis is ``z_axis``; X is ``x_hint`` made orthogonal."""
    z = np.asarray(z_axis, dtype=float)
    z = z / np.linalg.norm(z)
    if x_hint is None or np.linalg.norm(np.cross(z, x_hint)) < 1e-6:
        x_hint = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.asarray(x_hint, dtype=float) - np.dot(x_hint, z) * z
    x /= np.linalg.norm(x)
    return pin.SE3(np.column_stack([x, np.cross(z, x), z]), np.asarray(origin, dtype=float))


def transform_points(M: pin.SE3, points: np.ndarray) -> np.ndarray:
    """Apply M to points (N, 3) -> (N, 3)."""
    return np.asarray(points) @ M.rotation.T + M.translation


def inverse_transform_points(M: pin.SE3, points: np.ndarray) -> np.ndarray:
    """Apply M^-1 to points (N, 3) -> (N, 3)."""
    return (np.asarray(points) - M.translation) @ M.rotation
