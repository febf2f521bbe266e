"""The mapping from a finished human trial (`TrialData`) to the values of its `TrialRecord`.

Pure: no robot, no storage, no clock (the end time is an argument). What a row holds and
why is in docs/data-format.md: the robot's report of what physically happened, ΔT from the
robot clock, and no value (NaN, null on disk) for a strike or a launch that did not happen.
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Any, TypeGuard

from robota_gui.storage.records import NO_VALUE
from robota_gui.teleop.trial_machine import TrialData


def finite(value: object) -> TypeGuard[float]:
    """A real, finite number (not a bool, not NaN); narrows `value` for the type checker."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def robot_launch_ms(t: TrialData) -> float | None:
    """The launch on the robot clock: the LAUNCHED event's, else the robot's result's."""
    if t.t_launch_ms is not None:
        return t.t_launch_ms
    value = (t.robot_result or {}).get("t_launch_ms")
    return float(value) if finite(value) else None


def _robot_strike(t: TrialData) -> tuple[float, float, float, float | None]:
    """(ΔT, θ1, θ2, strike onset) as the robot reported the strike; NO_VALUE where there
    was none. Only the robot's reports count, never what the host sent or the stick held."""
    result = t.robot_result or {}
    is_late_strike = t.is_ball_passed and t.t_strike_ms is not None
    reported = t.strike_report_angles or t.strike_angles  # STRIKE_STARTED's, else its ACK's
    if finite(result.get("delay_ms")) and not is_late_strike:
        # The TRIAL_DONE's dt: the strike of this launch, timed on the robot clock.
        t1, t2 = result.get("theta1_deg"), result.get("theta2_deg")
        angles = (t1, t2) if finite(t1) and finite(t2) else reported or (NO_VALUE, NO_VALUE)
        return float(result["delay_ms"]), float(angles[0]), float(angles[1]), t.t_strike_ms
    if t.t_strike_ms is not None and (t.robot_result is None or is_late_strike):
        # A STRIKE_STARTED with no TRIAL_DONE that says otherwise: after the ball passed (a
        # late strike, whose TRIAL_DONE came first), or the result never came (a reboot, the
        # link lost). ΔT is onset - launch on the robot clock, never host time.
        t_launch_ms = robot_launch_ms(t)
        # Both stamps come in ms to 3 decimals: so does their difference (951.447, not the
        # 951.4470000000001 a float subtraction leaves in trials.jsonl).
        delay = round(t.t_strike_ms - t_launch_ms, 3) if t_launch_ms is not None else NO_VALUE
        t1, t2 = reported or (NO_VALUE, NO_VALUE)
        return delay, float(t1), float(t2), t.t_strike_ms
    # No strike: the robot said so (dt=-), or never reported one. Its t1/t2 then are a pose
    # (at the launch), not a strike's; the aim on screen is kept apart, in `extra`.
    return NO_VALUE, NO_VALUE, NO_VALUE, None


def _robot_speed(t: TrialData) -> float:
    """The v the robot launched at: its TRIAL_DONE's, else its LAUNCHED's, else the v of the
    LAUNCH it acknowledged; NO_VALUE when no launch was confirmed at all."""
    for value in ((t.robot_result or {}).get("speed"), t.launch_speed):
        if finite(value):
            return float(value)
    return NO_VALUE if t.is_launch_unconfirmed else t.speed_sent


def trial_values(
    t: TrialData,
    *,
    ended_at: datetime,
    aim: tuple[float, float],
    speed_mode: str,
    is_practice: bool,
) -> dict[str, Any]:
    """The keyword values of `SessionWriter.append_trial` for the decided trial `t`.

    Speed, ΔT and the angles are the robot's report of what happened, NO_VALUE (null on disk)
    for what did not: every trial without a strike is recorded the same way, whatever ended
    it. `aim` (θ1, θ2) is the aim on screen at the end; `extra` keeps it (or, when a strike
    was sent, the aim it was sent with) as `aim_theta1_deg`/`aim_theta2_deg`, and the speed
    the host sent as `commanded_speed`.
    """
    assert t.outcome is not None, "only a decided trial becomes a record"
    result = t.robot_result or {}
    delay, theta1, theta2, t_strike_ms = _robot_strike(t)
    is_late_strike = t.is_ball_passed and t.t_strike_ms is not None
    shown = t.strike_angles or aim
    extra: dict[str, Any] = {
        "t_launch_ms": robot_launch_ms(t),
        "t_strike_ms": t_strike_ms,
        "t_done_ms": t.t_done_ms,
        "is_struck": t.strike_angles is not None,
        "is_ball_passed": t.is_ball_passed,
        "is_late_strike": is_late_strike,
        "t_ball_passed_ms": t.t_passed_ms,
        "robot_outcome": result.get("outcome", result.get("out")),
        "input": t.input_name,
        "strike_trigger": t.trigger,
        "speed_mode": speed_mode,
        "commanded_speed": t.speed_sent,
        "aim_theta1_deg": float(shown[0]),
        "aim_theta2_deg": float(shown[1]),
        # Host times to the microsecond: the clock's float noise below it says nothing.
        "transitions": [[tr.state, round(tr.t_host_s, 6), tr.t_robot_ms] for tr in t.transitions],
        "practice": is_practice,
        "input_gap_ms_max": round(t.input_gap_ms_max, 1),
    }
    if t.outcome == "aborted":
        extra["abort_cause"] = str(t.abort_cause) if t.abort_cause else "unknown"
        extra["aborted_by"] = str(t.aborted_by) if t.aborted_by else "unknown"
    if t.window_stall_ms_max > 0.0:
        extra["window_stall_ms_max"] = round(t.window_stall_ms_max, 1)
    if t.is_swing_stopped:
        extra["is_swing_stopped"] = True
    if t.is_launch_unconfirmed:
        extra["is_launch_unconfirmed"] = True
    if is_late_strike:
        extra["note"] = "struck after the ball passed: the robot saw no contact"
    return dict(
        started_at=t.started_at,
        ended_at=ended_at,
        speed=_robot_speed(t),
        delay_ms=delay,
        theta1_deg=theta1,
        theta2_deg=theta2,
        outcome=t.outcome,
        outcome_source=t.outcome_source,
        reason=t.reason,
        extra=extra,
    )
