"""Stick position to striking-arm angles: the linear map of the joystick square onto the joint
ranges, and the deflection measure that starts a strike. Pure functions, no devices."""

from __future__ import annotations

import math

from robota_gui.robot.interface import JointLimits


def stick_to_angles(arm_x: float, arm_y: float, limits: JointLimits) -> tuple[float, float]:
    """(θ1, θ2) in degrees for a stick at (arm_x, arm_y) in [-1, 1]².

    x runs θ1 from its minimum (left) to its maximum (right), y runs θ2 from its minimum
    (pulled back) to its maximum (pushed away); the centre is the middle of both ranges.
    """
    ux = (min(max(arm_x, -1.0), 1.0) + 1.0) / 2.0
    uy = (min(max(arm_y, -1.0), 1.0) + 1.0) / 2.0
    # Written as a weighted mean so both ends are hit exactly (the hitting pose is at a limit).
    theta1 = limits.theta1_min_deg * (1.0 - ux) + limits.theta1_max_deg * ux
    theta2 = limits.theta2_min_deg * (1.0 - uy) + limits.theta2_max_deg * uy
    return theta1, theta2


def angles_to_stick(
    theta1_deg: float, theta2_deg: float, limits: JointLimits
) -> tuple[float, float]:
    """The stick position that aims at (θ1, θ2); inverse of `stick_to_angles` (clamped)."""
    span1 = limits.theta1_max_deg - limits.theta1_min_deg
    span2 = limits.theta2_max_deg - limits.theta2_min_deg
    x = 2.0 * (theta1_deg - limits.theta1_min_deg) / span1 - 1.0 if span1 else 0.0
    y = 2.0 * (theta2_deg - limits.theta2_min_deg) / span2 - 1.0 if span2 else 0.0
    return min(max(x, -1.0), 1.0), min(max(y, -1.0), 1.0)


def deflection(arm_x: float, arm_y: float) -> float:
    """How far the stick is from its centre, 0 (centred) .. 1 (at its rim or beyond)."""
    return min(math.hypot(arm_x, arm_y), 1.0)
