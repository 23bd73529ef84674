"""Motor-encoder coupling of the BH8-280 (paper eq. 3)."""

import math
import sys
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from orchestrator.errors import InputError  # noqa: E402
from orchestrator.kinematics import coupling  # noqa: E402

finger = st.floats(0, 17500)
spread = st.floats(0, 3150)


@given(finger, finger, finger, spread)
def test_counts_angles_counts_round_trip(a, b, c, d):
    j = coupling.counts_to_joints((a, b, c, d))
    back = coupling.joints_to_counts(j)
    assert back == pytest.approx((a, b, c, d), abs=1e-6)
    for k in range(3):
        assert j.outer[k] == pytest.approx(j.inner[k] / 3.0)


def test_full_ranges_are_the_bh8_280_joint_ranges():
    j = coupling.counts_to_joints((17500, 17500, 17500, 3150))
    assert math.degrees(j.inner[0]) == pytest.approx(140.0)
    assert math.degrees(j.outer[1]) == pytest.approx(46.667, abs=1e-3)  # "about 47"
    assert math.degrees(j.spread) == pytest.approx(180.0)
    zero = coupling.counts_to_joints((0, 0, 0, 0))
    assert zero.spread == 0.0 and zero.inner == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("counts, field", [((17501, 0, 0, 0), "q_M1"), ((0, -1, 0, 0), "q_M2"),
                                           ((0, 0, float("nan"), 0), "q_M3"), ((0, 0, 0, 3151), "q_M4")])
def test_out_of_range_counts_are_rejected(counts, field):
    with pytest.raises(InputError) as exc:
        coupling.counts_to_joints(counts)
    assert exc.value.field == field and "outside the encoder range" in str(exc.value)


def test_inverse_rejects_angles_outside_ranges_or_off_the_coupling():
    with pytest.raises(InputError, match="outside"):
        coupling.inner_to_counts(math.radians(141))
    with pytest.raises(InputError, match="outside"):
        coupling.spread_to_counts(math.radians(-1))
    j = coupling.HandJoints(0.1, (0.3, 0.3, 0.3), (0.1, 0.2, 0.1))
    with pytest.raises(InputError, match="finger 2.*third"):
        coupling.joints_to_counts(j)
    with pytest.raises(InputError, match="4 motor counts"):
        coupling.counts_to_joints((1, 2, 3))
