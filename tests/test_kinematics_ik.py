"""Arm IK: round trips on random reachable poses; unreachable poses are reported, never silently wrong."""

import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from orchestrator.kinematics import arm  # noqa: E402


def _errors(q, target):
    err = pin.log6(arm.fk(q).actInv(target)).vector
    return np.linalg.norm(err[:3]), np.linalg.norm(err[3:])


def test_random_reachable_poses_round_trip():
    model = arm.load_model()
    rng = np.random.default_rng(11)
    for _ in range(25):
        q_true = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        target = arm.fk(q_true)
        q_current = np.clip(q_true + rng.normal(0, 0.4, 6), model.lowerPositionLimit, model.upperPositionLimit)
        r = arm.solve_ik(target, q_current)
        assert r.ok, r.reason
        ep, er = _errors(r.q, target)
        assert ep < 1e-4 and er < 1e-3
        assert np.all(r.q >= model.lowerPositionLimit - 1e-12) and np.all(r.q <= model.upperPositionLimit + 1e-12)


def test_nearest_solution_is_the_current_one_when_it_is_a_solution():
    q = np.radians([80, -10, 50, 20, 40, -30])
    r = arm.solve_ik(arm.fk(q), q)
    assert r.ok and np.allclose(r.q, q, atol=1e-4)


def test_tcp_frame_is_the_palm_centre_on_the_flange():
    q = np.radians([10, 20, -30, 40, 50, 60])
    flange, tcp = arm.fk(q, "flange"), arm.fk(q, "tcp")
    assert np.allclose(tcp.translation, flange.translation + 0.084 * flange.rotation[:, 2])
    assert np.allclose(tcp.rotation, flange.rotation)


@pytest.mark.parametrize("target", [
    pin.SE3(np.eye(3), np.array([2.5, 0.0, 0.5])),  # beyond the reach
    pin.SE3(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, -1.6])),  # deep under the base
])
def test_unreachable_poses_are_reported(target):
    r = arm.solve_ik(target, arm.HOME)
    assert not r.ok
    assert r.reason
    if math.isfinite(r.position_error):
        ep, er = _errors(r.q, target)
        assert ep == pytest.approx(r.position_error, abs=1e-9)


def test_ok_is_never_a_wrong_answer_on_a_grid_of_poses():
    rng = np.random.default_rng(3)
    R = np.diag([1.0, -1.0, -1.0])
    for _ in range(15):
        p = rng.uniform([-2.0, -2.0, -1.0], [2.0, 2.0, 2.5])
        r = arm.solve_ik(pin.SE3(R, p), arm.HOME, seeds=4)
        if r.ok:
            ep, er = _errors(r.q, pin.SE3(R, p))
            assert ep < 1e-4 and er < 1e-3
        else:
            assert r.reason
