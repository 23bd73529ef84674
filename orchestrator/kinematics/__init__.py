"""Hand and arm kinematics for the pregrasp: BH8-280 coupling, hand and arm models (pinocchio),
Algorithm 2, arm IK, the approach trajectory and the fingertip closing paths. SI units (m, rad)."""

from .closing import ClosingMotion, closing_motion, finger_closing_paths
from .coupling import HandJoints, counts_to_joints, joints_to_counts
from .hand_pregrasp import HandPregrasp, hand_can_reach, reach_predicate, solve_hand_pregrasp

__all__ = ["ClosingMotion", "HandJoints", "HandPregrasp", "closing_motion", "counts_to_joints", "finger_closing_paths",
           "hand_can_reach", "joints_to_counts", "reach_predicate", "solve_hand_pregrasp"]
