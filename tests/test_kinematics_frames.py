"""ZYZ Euler conversions against scipy, user-boundary poses."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, strategies as st
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from orchestrator.errors import InputError  # noqa: E402
from orchestrator.kinematics import frames  # noqa: E402

angle = st.floats(-math.pi, math.pi)


@given(angle, angle, angle)
def test_zyz_matrix_matches_scipy_intrinsic(a, b, c):
    assert np.allclose(frames.zyz_to_matrix(a, b, c), Rotation.from_euler("ZYZ", [a, b, c]).as_matrix(), atol=1e-12)


@given(angle, st.floats(1e-3, math.pi - 1e-3), angle)
def test_matrix_to_zyz_agrees_with_scipy(a, b, c):
    R = Rotation.from_euler("ZYZ", [a, b, c]).as_matrix()
    mine = np.array(frames.matrix_to_zyz(R))
    theirs = Rotation.from_matrix(R).as_euler("ZYZ")
    assert np.allclose(np.cos(mine - theirs), 1.0, atol=1e-9)
    assert np.allclose(frames.zyz_to_matrix(*mine), R, atol=1e-9)


@pytest.mark.parametrize("b", [0.0, math.pi])
def test_gimbal_lock_still_reproduces_the_rotation(b):
    R = frames.zyz_to_matrix(0.4, b, 0.3)
    assert np.allclose(frames.zyz_to_matrix(*frames.matrix_to_zyz(R)), R, atol=1e-12)


def test_user_pose_round_trip_in_mm_and_degrees():
    M = frames.pose_from_user([700, -20, 40], [30, 45, -60])
    assert np.allclose(M.translation, [0.7, -0.02, 0.04])
    assert np.allclose(M.rotation, Rotation.from_euler("ZYZ", [30, 45, -60], degrees=True).as_matrix())
    xyz, zyz = frames.pose_to_user(M)
    assert np.allclose(xyz, [700, -20, 40]) and np.allclose(zyz, [30, 45, -60])
    with pytest.raises(InputError, match="finite"):
        frames.pose_from_user([0, 0, float("inf")], [0, 0, 0])


def test_frame_chain_base_user_object():
    base_T_user = frames.pose_from_user([100, 0, 0], [90, 0, 0])
    user_T_obj = frames.pose_from_user([0, 200, 0], [0, 0, 0])
    # the object is 200 mm along the user frame's Y, which is the base's -X
    assert np.allclose((base_T_user * user_T_obj).translation, [-0.1, 0.0, 0.0])
