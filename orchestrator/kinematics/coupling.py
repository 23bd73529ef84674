"""BH8-280 motor-encoder coupling (paper eq. 3) and its inverse.

Counts q_M1..q_M3 in [0, 17500] close fingers 1-3: inner joint = q/125 deg, outer joint = q/375 deg
(the 1:3 free-motion coupling). q_M4 in [0, 3150] spreads fingers 1 and 2: angle = (2/35) * q deg,
finger 1 positive, finger 2 mirrored. Inside the package angles are radians; the URDF's spread
joints of fingers 1 and 2 have mirrored axes, so both take the same positive joint value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

FINGER_COUNTS_MAX = 17500
SPREAD_COUNTS_MAX = 3150
INNER_DEG_PER_COUNT = 1.0 / 125.0
OUTER_DEG_PER_COUNT = 1.0 / 375.0
SPREAD_DEG_PER_COUNT = 2.0 / 35.0

INNER_RANGE = (0.0, math.radians(FINGER_COUNTS_MAX * INNER_DEG_PER_COUNT))  # 0..140 deg
OUTER_RANGE = (0.0, math.radians(FINGER_COUNTS_MAX * OUTER_DEG_PER_COUNT))  # 0..46.67 deg
SPREAD_RANGE = (0.0, math.radians(SPREAD_COUNTS_MAX * SPREAD_DEG_PER_COUNT))  # 0..180 deg

_TOL = 1e-9


@dataclass(frozen=True)
class HandJoints:
    """Joint angles of the hand (rad): spread (shared by fingers 1, 2), inner[3], outer[3]."""

    spread: float
    inner: tuple[float, float, float]
    outer: tuple[float, float, float]


def _check_counts(value: float, upper: int, field: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v < -_TOL or v > upper + _TOL:
        raise InputError(f"{v:g} counts is outside the encoder range [0, {upper}]", field=field)
    return min(max(v, 0.0), float(upper))


def counts_to_joints(q_m: tuple[float, float, float, float] | np.ndarray) -> HandJoints:
    """Encoder counts (q_M1, q_M2, q_M3, q_M4) -> joint angles (rad) in free motion (eq. 3)."""
    if len(q_m) != 4:
        raise InputError(f"expected 4 motor counts q_M1..q_M4, got {len(q_m)}", field="q_M")
    fingers = [_check_counts(q_m[k], FINGER_COUNTS_MAX, f"q_M{k + 1}") for k in range(3)]
    spread = _check_counts(q_m[3], SPREAD_COUNTS_MAX, "q_M4")
    return HandJoints(
        spread=math.radians(spread * SPREAD_DEG_PER_COUNT),
        inner=tuple(math.radians(q * INNER_DEG_PER_COUNT) for q in fingers),
        outer=tuple(math.radians(q * OUTER_DEG_PER_COUNT) for q in fingers),
    )


def inner_to_counts(inner: float, field: str = "inner") -> float:
    """Inner joint angle (rad) -> finger motor counts (float; round for the controller)."""
    return _check_angle(inner, INNER_RANGE, field) / math.radians(INNER_DEG_PER_COUNT)


def spread_to_counts(spread: float, field: str = "spread") -> float:
    """Spread angle of finger 1 (rad, finger 2 mirrored) -> q_M4 counts."""
    return _check_angle(spread, SPREAD_RANGE, field) / math.radians(SPREAD_DEG_PER_COUNT)


def joints_to_counts(joints: HandJoints, *, coupling_tol: float = math.radians(1e-3)) -> tuple[float, float, float, float]:
    """Inverse of :func:`counts_to_joints`; each outer angle must be a third of its inner angle (free motion)."""
    out = []
    for k in range(3):
        if abs(joints.outer[k] - joints.inner[k] / 3.0) > coupling_tol:
            raise InputError(
                f"finger {k + 1}: outer {math.degrees(joints.outer[k]):.3f} deg is not a third of inner "
                f"{math.degrees(joints.inner[k]):.3f} deg (the 1:3 coupling of free motion)", field=f"finger{k + 1}")
        out.append(inner_to_counts(joints.inner[k], f"finger{k + 1}.inner"))
    out.append(spread_to_counts(joints.spread))
    return tuple(out)


def _check_angle(angle: float, rng: tuple[float, float], field: str) -> float:
    a = float(angle)
    if not math.isfinite(a) or a < rng[0] - 1e-9 or a > rng[1] + 1e-9:
        raise InputError(f"{math.degrees(a):.3f} deg is outside [{math.degrees(rng[0]):g}, "
                         f"{math.degrees(rng[1]):.3f}] deg", field=field)
    return min(max(a, rng[0]), rng[1])
