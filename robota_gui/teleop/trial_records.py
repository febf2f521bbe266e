"""The mapping from a finished human trial (`TrialData`) to the values of its `TrialRecord`.

Pure: no robot, no storage, no clock (the end time is an argument). What a row holds and
why is in docs/data-format.md; ΔT always comes from the robot clock.
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Any

from robota_gui.teleop.trial_machine import TrialData


def finite(value: object) -> bool:
    """A real, finite number (not a bool, not NaN)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _finite_or(value: object, fallback: float) -> float:
    return float(value) if isinstance(value, int | float) and finite(value) else fallback


def robot_launch_ms(t: TrialData) -> float | None:
    """The launch on the robot clock: the LAUNCHED event's, else the robot's result's."""
    if t.t_launch_ms is not None:
        return t.t_launch_ms
    value = (t.robot_result or {}).get("t_launch_ms")
    return float(value) if isinstance(value, int | float) and finite(value) else None


def trial_values(
    t: TrialData,
    *,
    ended_at: datetime,
    fallback_aim: tuple[float, float],
    speed_mode: str,
    is_practice: bool,
) -> dict[str, Any]:
    """The keyword values of `SessionWriter.append_trial` for the decided trial `t`.

    `fallback_aim` (θ1, θ2) is used only when neither the robot nor the strike gave angles
    (an abort before any strike): the aim the stick held.
    """
    assert t.outcome is not None, "only a decided trial becomes a record"
    result = t.robot_result or {}
    speed = _finite_or(result.get("speed"), t.speed_sent)
    t_launch_ms = robot_launch_ms(t)
    # Robot clock only (onset - launch), as the robot's own dt: never host time. No strike
    # happened (0.0) only in an aborted trial.
    measured = (
        t.t_strike_ms - t_launch_ms
        if t.t_strike_ms is not None and t_launch_ms is not None
        else 0.0
    )
    delay = _finite_or(result.get("delay_ms"), measured)
    angles = t.strike_angles or (math.nan, math.nan)
    is_late_strike = t.is_ball_passed and t.t_strike_ms is not None
    if is_late_strike:
        # The robot's result holds the pose at the launch; the strike's end angles count.
        theta1, theta2 = angles
    else:
        theta1 = _finite_or(result.get("theta1_deg"), angles[0])
        theta2 = _finite_or(result.get("theta2_deg"), angles[1])
    if not (finite(theta1) and finite(theta2)):
        theta1, theta2 = fallback_aim
    extra: dict[str, Any] = {
        "t_launch_ms": t_launch_ms,
        "t_strike_ms": t.t_strike_ms,
        "t_done_ms": t.t_done_ms,
        "is_struck": t.strike_angles is not None,
        "is_ball_passed": t.is_ball_passed,
        "is_late_strike": is_late_strike,
        "t_ball_passed_ms": t.t_passed_ms,
        "robot_outcome": result.get("outcome", result.get("out")),
        "input": t.input_name,
        "strike_trigger": t.trigger,
        "speed_mode": speed_mode,
        "transitions": [[tr.state, tr.t_host_s, tr.t_robot_ms] for tr in t.transitions],
        "practice": is_practice,
        "input_gap_ms_max": round(t.input_gap_ms_max, 1),
    }
    if t.outcome == "aborted":
        extra["abort_cause"] = str(t.abort_cause) if t.abort_cause else "unknown"
        extra["aborted_by"] = str(t.aborted_by) if t.aborted_by else "unknown"
    if t.is_swing_stopped:
        extra["is_swing_stopped"] = True
    if is_late_strike:
        extra["note"] = "struck after the ball passed: the robot saw no contact"
    return dict(
        started_at=t.started_at,
        ended_at=ended_at,
        speed=speed,
        delay_ms=delay,
        theta1_deg=float(theta1),
        theta2_deg=float(theta2),
        outcome=t.outcome,
        outcome_source=t.outcome_source,
        reason=t.reason,
        extra=extra,
    )
