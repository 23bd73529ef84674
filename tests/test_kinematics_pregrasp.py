"""Hand pregrasp (Algorithm 2) on the paper's sphere (d 80 mm), cube (80 mm) and cylinder (r 35, l 140 mm)."""

import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from orchestrator.errors import InputError  # noqa: E402
from orchestrator.kinematics import coupling, hand  # noqa: E402
from orchestrator.kinematics.hand_pregrasp import (  # noqa: E402
    hand_can_reach, reach_predicate, solve_hand_pregrasp)

TWO_DEG = math.radians(2.0)


def sphere_points(r=0.040, n=400):
    i = np.arange(n) + 0.5
    phi, th = np.arccos(1 - 2 * i / n), math.pi * (1 + 5 ** 0.5) * i
    return r * np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], 1)


def cube_points(a=0.040):
    g = np.linspace(-a, a, 9)
    return np.array([p for x in g for y in g for s in (-a, a) for p in ((x, y, s), (x, s, y), (s, x, y))])


def cylinder_points(r=0.035, half=0.070):
    t = np.radians(np.arange(0, 360, 10))
    side = [(r * math.cos(a), r * math.sin(a), z) for z in np.linspace(-half, half, 15) for a in t]
    return np.array(side + [(0, 0, half), (0, 0, -half)])


def equator(r, z=0.0):
    a = np.radians([90, 210, 330])
    n = np.stack([np.cos(a), np.sin(a), np.zeros(3)], 1)
    return n * r + [0, 0, z], n


SPHERE = (*equator(0.040), sphere_points())
# two fingers on the face y = -40 mm, 50 mm apart (the spread axes' spacing), one on the opposite face
CUBE = (np.array([[-0.025, -0.04, 0.0], [0.025, -0.04, 0.0], [0.0, 0.04, 0.0]]),
        np.array([[0, -1.0, 0], [0, -1.0, 0], [0, 1.0, 0]]), cube_points())
# around the axis (Z) of the upright cylinder, 40 mm below its top
CYLINDER = (*equator(0.035, 0.030), cylinder_points())
OBJECTS = {"sphere": SPHERE, "cube": CUBE, "cylinder": CYLINDER}


def urdf_tips(result):
    """Tip centres (object frame) from the pinocchio model of the URDF, for the result's joints."""
    model = hand.load_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, hand.hand_q(result.joints))
    w_tcp = data.oMf[model.getFrameId("bh_tcp")]
    return np.array([(result.tcp * w_tcp.actInv(data.oMf[model.getFrameId(f)])).translation for f in hand.TIP_FRAMES])


def check_geometry(res, obj_pts):
    c_t = res.contacts.mean(axis=0)
    z = res.tcp.rotation[:, 2]
    # TCP axis through C_T, normal to the triangle, palm outside the object
    assert np.linalg.norm(np.cross(c_t - res.tcp.translation, z)) < 1e-9
    tri_n = np.cross(res.contacts[1] - res.contacts[0], res.contacts[2] - res.contacts[0])
    assert abs(np.dot(tri_n / np.linalg.norm(tri_n), z)) == pytest.approx(1.0)
    assert np.min((obj_pts - res.tcp.translation) @ z) >= 0.005 - 1e-9
    # the counts reproduce the reported joints (coupled) or at least the inner joints and spread
    j = coupling.counts_to_joints(res.q_m)
    assert j.inner == pytest.approx(res.joints.inner) and j.spread == pytest.approx(res.joints.spread)
    assert np.allclose(urdf_tips(res), res.tips(), atol=1e-8)
    assert np.linalg.norm(urdf_tips(res) - res.targets, axis=1) == pytest.approx(res.tip_error, abs=1e-8)
    # finger 3 opposes fingers 1 and 2
    assert sorted(res.assignment) == [0, 1, 2]


@pytest.mark.parametrize("name", OBJECTS)
def test_independent_joints_reach_the_paper_grasps_exactly(name):
    p, n, obj = OBJECTS[name]
    res = solve_hand_pregrasp(p, n, object_points=obj, coupled=False)
    assert res.ok, res.reason
    assert max(res.joint_error) < TWO_DEG
    assert max(res.tip_error) < 1e-4
    check_geometry(res, obj)


@pytest.mark.parametrize("name, expect_ok", [("sphere", False), ("cube", True), ("cylinder", False)])
def test_coupled_fingers_solve_or_name_why_not(name, expect_ok):
    """With outer = inner / 3 each finger is one curve; 3 contacts in a plane at 120 deg on a round
    object need the 3 tips at one height from different radial distances: 2.7-3.2 deg off."""
    p, n, obj = OBJECTS[name]
    res = solve_hand_pregrasp(p, n, object_points=obj)
    assert res.ok is expect_ok
    assert res.joints.outer == pytest.approx(tuple(v / 3 for v in res.joints.inner))
    check_geometry(res, obj)
    if expect_ok:
        assert max(res.joint_error) < TWO_DEG and res.reason == ""
    else:
        assert max(res.joint_error) >= TWO_DEG
        assert "finger" in res.reason and "deg" in res.reason and "mm" in res.reason
        assert max(res.joint_error) < math.radians(4.0)  # close: the best compromise is found


def test_sphere_solution_is_symmetric_and_the_assignment_is_reported():
    p, n, obj = SPHERE
    res = solve_hand_pregrasp(p, n, object_points=obj, coupled=False)
    assert res.joints.inner[0] == pytest.approx(res.joints.inner[1], abs=1e-6)
    assert np.allclose(res.contacts, p[list(res.assignment)])
    assert np.allclose(res.targets, res.contacts + hand.TIP_RADIUS * res.normals)


def test_tip_radius_is_a_parameter():
    p, n, obj = CUBE
    small = solve_hand_pregrasp(p, n, object_points=obj, tip_radius=0.005, coupled=False)
    assert small.ok and np.allclose(small.targets, small.contacts + 0.005 * small.normals)
    with pytest.raises(InputError, match="tip radius"):
        solve_hand_pregrasp(p, n, tip_radius=0.0)


def test_unreachable_grasp_names_the_finger_and_the_distance():
    p, n = equator(0.150)  # a 300 mm object: no finger reaches round it
    res = solve_hand_pregrasp(p, n, object_points=sphere_points(0.150))
    assert not res.ok
    assert "finger" in res.reason and ("mm" in res.reason or "deg" in res.reason)


def test_bad_input_is_an_input_error():
    with pytest.raises(InputError, match="collinear"):
        solve_hand_pregrasp([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]], np.eye(3))
    with pytest.raises(InputError, match="zero length"):
        solve_hand_pregrasp(CUBE[0], [[0, 0, 0], [0, 1, 0], [0, 1, 0]])


def test_hand_can_reach_is_conservative():
    for name, (p, n, obj) in OBJECTS.items():
        assert hand_can_reach(p, n, object_points=obj, coupled=False) is True, name
    assert hand_can_reach(*equator(0.150)) is False  # rejected by the fast check
    assert hand_can_reach(*SPHERE[:2], object_points=SPHERE[2]) is False  # coupled: 2.7 deg off
    reach = reach_predicate(CUBE[0], CUBE[1], object_points=CUBE[2])
    assert reach(CUBE[0]) is True


def test_contacts_deep_below_the_palm_side_of_the_object_are_reported():
    p, n = equator(0.035)  # round the middle of a 500 mm tall cylinder: the palm cannot get near
    tall = cylinder_points(half=0.25)
    res = solve_hand_pregrasp(p, n, object_points=tall)
    assert not res.ok and "extends" in res.reason


@pytest.mark.parametrize("up", [(0, 0, 1.0), (0, 0, -1.0)])
def test_palm_comes_from_the_up_side_when_both_sides_work(up):
    p, n, obj = SPHERE
    res = solve_hand_pregrasp(p, n, object_points=obj, up=up, coupled=False)
    assert res.ok
    assert np.dot(res.tcp.rotation[:, 2], up) == pytest.approx(-1.0)  # palm Z points down onto the object
    assert np.dot(res.tcp.translation, up) > 0.04
