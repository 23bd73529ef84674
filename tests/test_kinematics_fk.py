"""The URDFs against their DH tables, with a DH implementation written here (not the package's)."""

import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.kinematics import arm, hand  # noqa: E402


def craig(a, alpha, d, theta):
    """Craig's modified DH: Rx(alpha) Tx(a) Rz(theta) Tz(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d], [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1]])


def standard(a, alpha, d, theta):
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])


# robots.md, in m and rad; Dw = 84 mm as documented in hand.py
AW, A1, A2, A3, DW, D3, PHI2, PHI3 = 0.025, 0.050, 0.070, 0.050, 0.084, 0.0095, 0.0, math.radians(42)


def bh8_tip(k, t1, t2, t3):
    r, j = (-1, 1, 0)[k], (1, 1, -1)[k]
    T = craig(r * AW, 0, DW, r * t1 - math.pi / 2 * j) @ craig(A1, math.pi / 2, 0, t2 + PHI2)
    T = T @ craig(A2, 0, 0, t3 + PHI3) @ craig(A3, -math.pi / 2, D3, 0)
    return T


VIPER = dict(d=[0.505, 0, 0, 0.795, 0, 0.105], a=[0.150, 0.760, 0.140, 0, 0, 0],
             alpha=[-math.pi / 2, 0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0], off=[-math.pi / 2, -math.pi / 2, 0, 0, 0, 0])


def viper_flange(q):
    T = np.eye(4)
    for i in range(6):
        T = T @ standard(VIPER["a"][i], VIPER["alpha"][i], VIPER["d"][i], q[i] + VIPER["off"][i])
    return T


def test_committed_urdfs_are_the_generated_ones():
    assert (ROOT / "orchestrator/robots/bh8_280.urdf").read_text() == hand.urdf_text()
    assert (ROOT / "orchestrator/robots/viper_s1700d.urdf").read_text() == arm.urdf_text()
    assert hand.DW == DW


def test_hand_urdf_matches_dh_table_at_random_joints():
    model = pin.buildModelFromUrdf(str(ROOT / "orchestrator/robots/bh8_280.urdf"))
    data = model.createData()
    rng = np.random.default_rng(5)
    for _ in range(50):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        pin.framesForwardKinematics(model, data, q)
        jq = {name: q[model.joints[model.getJointId(name)].idx_q] for name in model.names[1:]}
        for k in range(3):
            f = f"f{k + 1}"
            spread = jq.get(f"{f}_spread_joint", 0.0)
            T = bh8_tip(k, spread, jq[f"{f}_inner_joint"], jq[f"{f}_outer_joint"])
            M = data.oMf[model.getFrameId(f"{f}_tip")]
            assert np.allclose(M.homogeneous, T, atol=1e-8), f
    # mirrored spread: at the same joint value fingers 1 and 2 are symmetric about the YZ plane
    q = np.zeros(model.nq)
    q[model.joints[model.getJointId("f1_spread_joint")].idx_q] = q[model.joints[model.getJointId("f2_spread_joint")].idx_q] = 0.7
    pin.framesForwardKinematics(model, data, q)
    p1, p2 = (data.oMf[model.getFrameId(f)].translation for f in ("f1_tip", "f2_tip"))
    assert np.allclose(p1 * [-1, 1, 1], p2, atol=1e-9)


def test_fast_analytic_finger_model_matches_the_urdf():
    from orchestrator.kinematics.coupling import HandJoints

    model, rng = hand.load_model(), np.random.default_rng(2)
    data = model.createData()
    for _ in range(20):
        j = HandJoints(rng.uniform(0, math.pi), tuple(rng.uniform(0, 2.4, 3)), tuple(rng.uniform(0, 0.8, 3)))
        pin.framesForwardKinematics(model, data, hand.hand_q(j))
        tcp = data.oMf[model.getFrameId("bh_tcp")]
        for k, f in enumerate(hand.TIP_FRAMES):
            assert np.allclose(tcp.actInv(data.oMf[model.getFrameId(f)].translation), hand.tips_tcp(j)[k], atol=1e-8)


def test_arm_urdf_matches_dh_table_at_random_joints():
    model = pin.buildModelFromUrdf(str(ROOT / "orchestrator/robots/viper_s1700d.urdf"))
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        pin.framesForwardKinematics(model, data, q)
        assert np.allclose(data.oMf[model.getFrameId("flange")].homogeneous, viper_flange(q), atol=1e-8)
    assert np.degrees(model.lowerPositionLimit) == pytest.approx([-180, -110, -235, -200, -140, -360])
    assert np.degrees(model.upperPositionLimit) == pytest.approx([180, 155, 80, 200, 140, 360])
    assert np.degrees(model.velocityLimit) == pytest.approx([197, 170, 187, 400, 400, 600])


def test_arm_max_horizontal_wrist_centre_reach_is_1717_mm():
    model = pin.buildModelFromUrdf(str(ROOT / "orchestrator/robots/viper_s1700d.urdf"))
    data = model.createData()
    best = 0.0
    # wrist centre = origin of DH frame 4 (link5 origin); scan the arm joints J2, J3 over their ranges
    for q2 in np.radians(np.linspace(-110, 155, 266)):
        for q3 in np.radians(np.linspace(-235, 80, 316)):
            pin.framesForwardKinematics(model, data, np.array([0, q2, q3, 0, 0, 0]))
            w = data.oMf[model.getFrameId("link5")].translation
            best = max(best, math.hypot(w[0], w[1]))
    assert best == pytest.approx(1.717, abs=1e-3)
    assert arm.WRIST_REACH == pytest.approx(0.150 + 0.760 + math.hypot(0.140, 0.795))
