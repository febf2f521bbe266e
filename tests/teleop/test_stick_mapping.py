"""The stick square maps linearly onto the joint ranges, and back."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robota_gui.robot import JointLimits
from robota_gui.teleop import angles_to_stick, deflection, stick_to_angles

LIMITS = JointLimits()


def test_corners_and_centre_reach_the_joint_limits():
    assert stick_to_angles(-1, -1, LIMITS) == (LIMITS.theta1_min_deg, LIMITS.theta2_min_deg)
    assert stick_to_angles(1, 1, LIMITS) == (LIMITS.theta1_max_deg, LIMITS.theta2_max_deg)
    t1, t2 = stick_to_angles(0, 0, LIMITS)
    assert t1 == pytest.approx((LIMITS.theta1_min_deg + LIMITS.theta1_max_deg) / 2)
    assert t2 == pytest.approx((LIMITS.theta2_min_deg + LIMITS.theta2_max_deg) / 2)


def test_out_of_range_stick_is_clamped_not_extrapolated():
    assert stick_to_angles(5, -5, LIMITS) == (LIMITS.theta1_max_deg, LIMITS.theta2_min_deg)


@settings(deadline=None)  # pure math: a starved CI machine must not fail it on time
@given(st.floats(-105, 21.27), st.floats(-105, 21.27))
def test_angles_to_stick_inverts_the_map(t1, t2):
    x, y = angles_to_stick(t1, t2, LIMITS)
    back = stick_to_angles(x, y, LIMITS)
    assert back[0] == pytest.approx(t1, abs=1e-9)
    assert back[1] == pytest.approx(t2, abs=1e-9)


def test_deflection_is_distance_from_centre_capped_at_one():
    assert deflection(0, 0) == 0
    assert deflection(0.3, 0.4) == pytest.approx(0.5)
    assert deflection(1, 1) == 1.0
