"""The safety policy of a human trial, as pure functions of the trial's state, the input's age
and what the robot last reported (docs/data-format.md, "Input loss").

No threads, no clock and no robot here: every time is an argument, so each rule can be tested
over its whole state space (tests/teleop/test_safety_policy.py). `TeleopLoop` asks these on
every control tick and carries out the answer (a STOP, an abort, a late strike's outcome).

- Input gaps: a swing in progress is stopped on the tick the loss is seen; a ball in flight is
  given up only when the gap outlasts the limit or the ball passed during it; otherwise the
  arm is held until the input returns (`judge_input`).
- Window stalls: a heartbeat source gone silent means the process feeding it (the window,
  for the keyboard) stalled (`feeder_stall_ms`). Up to the stall allowance that only holds the
  arm; past it the gap is a lost input, recorded as the window's stall.
- A swing is in progress from the strike's sending until the robot reports the strike arm out
  of its swing, or our STOP halted it (`is_swinging`).
- The ball passing and late strikes: once the robot says the ball passed unstruck, a late
  strike may still come until ΔT reaches the robot's `delay_max_ms`; such a strike is a miss
  once its swing has ended (the paper, section II-B). Silence from the robot past the result
  timeout ends the trial (`judge_time`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from robota_gui.storage.records import AbortCause
from robota_gui.teleop.teleop_types import NO_STRIKE_REASON
from robota_gui.teleop.trial_machine import TrialState


class InputVerdict(enum.StrEnum):
    """What to do about the input on this tick (see `judge_input`)."""

    PLAY = "play"  # input is fresh: play on
    HOLD = "hold"  # a gap: no new motion, wait for the input to return
    STOP_SWING = "stop_swing"  # a gap during a swing: STOP the swing now
    ABORT = "abort"  # the gap outlasted the limit, or the ball passed during it


def judge_input(
    *,
    is_input_ok: bool,
    gap_ms: float,
    abort_after_ms: float,
    is_swinging: bool,
    is_in_flight: bool,
    is_ball_passed: bool,
    is_stall: bool = False,
) -> InputVerdict:
    """The input-loss policy, one tick at a time.

    A stall of the process that feeds the input (`is_stall`: see `feeder_stall_ms`), while it
    is shorter than the stall allowance, only holds the arm: the operator did nothing, and the
    input comes back with the process. Otherwise a swing in progress is stopped on the tick the
    loss is seen, whatever else holds; a ball in flight is given up only when the gap outlasts
    `abort_after_ms` or the ball passed during it; otherwise the arm is held until the input
    returns.
    """
    if is_input_ok:
        return InputVerdict.PLAY
    if is_stall:
        return InputVerdict.HOLD
    if is_swinging:
        return InputVerdict.STOP_SWING
    if is_in_flight and (gap_ms > abort_after_ms or is_ball_passed):
        return InputVerdict.ABORT
    return InputVerdict.HOLD


#: A heartbeat older than this (ms) is a lapse: the feeding thread beats every 20 ms, and a
#: source calls its input stale only past its timeout (100 ms by default).
HEARTBEAT_LAPSE_MS = 50.0


def feeder_stall_ms(*, has_heartbeat: bool, is_input_ok: bool, input_age_ms: float) -> float | None:
    """How long the process feeding a heartbeat source (the window, for the keyboard) has been
    silent, when that silence is why the input is lost; None for any other loss (a released
    deadman, a held stop key, an unplugged or stale device with no heartbeat of its own)."""
    if has_heartbeat and not is_input_ok and input_age_ms >= HEARTBEAT_LAPSE_MS:
        return input_age_ms
    return None


def stall_abort_reason(stall_ms: float, *, allowance_ms: float, passed: bool, swing: bool) -> str:
    """The words of an abort for a stall of the window past its allowance."""
    what = f"the window stalled: no keyboard heartbeat for {stall_ms:.0f} ms, longer than the "
    what += f"{allowance_ms:.0f} ms a stall is allowed"
    if swing:
        return f"{what} (the swing was stopped)"
    return f"{what}; the ball passed during it" if passed else what


def input_abort_reason(why: str, *, gap_ms: float, abort_after_ms: float, passed: bool) -> str:
    """The words of an abort for a lost input (`why`: the input's own reason)."""
    if passed:
        return f"input lost: {why}; the ball passed during the gap"
    return (
        f"input lost: {why} for {gap_ms:.0f} ms, longer than the limit of {abort_after_ms:.0f} ms"
    )


def is_swinging(
    state: TrialState,
    *,
    is_strike_sent: bool,
    is_swing_stopped: bool,
    is_home_sent: bool,
    t_strike_ms: float | None,
    tel_t_robot_ms: float | None,
    tel_strike_arm: str,
) -> bool:
    """A strike of this trial is (or may still be) in motion: it was sent, no STOP of ours
    halted it, and the robot has not reported the strike arm out of its swing since its onset
    (`tel_*`: the robot's latest telemetry, None when there is none)."""
    if not is_strike_sent or is_swing_stopped:
        return False
    if state == TrialState.RESET and is_home_sent:
        return False  # homing (sent only once the swing had ended) is not the swing
    if state not in (TrialState.STRIKING, TrialState.OUTCOME, TrialState.RESET):
        return False
    if tel_t_robot_ms is None or t_strike_ms is None or tel_t_robot_ms <= t_strike_ms:
        return True  # nothing heard since the onset: assume it still swings
    return tel_strike_arm == "striking"


def late_window_left_ms(
    limit_ms: float,
    *,
    t_launch_robot_ms: float | None,
    robot_now_ms: float | None,
    since_launch_host_ms: float,
) -> float:
    """Robot ms left for a late strike (until ΔT reaches the robot's `delay_max_ms`); on the
    host clock only when the robot clock is not known."""
    if t_launch_robot_ms is None or robot_now_ms is None:
        return limit_ms - since_launch_host_ms
    return limit_ms - (robot_now_ms - t_launch_robot_ms)


class TimeAction(enum.StrEnum):
    ABORT = "abort"  # the trial ends aborted (`cause`, `reason`)
    DECIDE = "decide"  # a late strike's swing is over: the robot's word on the ball stands


@dataclass(frozen=True)
class TimeVerdict:
    action: TimeAction
    cause: AbortCause | None = None
    reason: str = ""


def judge_time(
    state: TrialState,
    *,
    is_ball_passed: bool,
    is_launch_unknown: bool,
    t_launch_robot_ms: float | None,
    t_strike_robot_ms: float | None,
    late_left_ms: float,
    since_launch_ms: float,
    since_strike_ms: float,
    since_strike_report_ms: float,
    has_swung: bool,
    result_timeout_ms: float,
    delay_max_ms: float,
) -> TimeVerdict | None:
    """What time alone decides for an undecided trial on this tick; None: wait.

    In "launched": once the ball passed, no strike before the late window ran out
    (`late_left_ms`, see `late_window_left_ms`) is no strike; else no result within
    `result_timeout_ms` of the launch. In "striking": a late strike (its robot onset known)
    that came at or past `delay_max_ms` is no strike in time, and one before it is decided
    once its swing ended (`has_swung`) or the robot stayed silent past the result timeout
    since its report; any other strike with no result within the timeout is no result.
    """
    if state == TrialState.LAUNCHED:
        if is_ball_passed:
            if late_left_ms <= 0.0:
                return TimeVerdict(TimeAction.ABORT, AbortCause.NO_STRIKE, NO_STRIKE_REASON)
            return None
        if since_launch_ms > result_timeout_ms:
            reason = (
                "no answer to the launch from the robot: the ball may have been launched"
                if is_launch_unknown
                else "no result from the robot after the launch"
            )
            return TimeVerdict(TimeAction.ABORT, AbortCause.NO_RESULT, reason)
        return None
    if state != TrialState.STRIKING:
        return None
    if is_ball_passed and t_strike_robot_ms is not None:
        assert t_launch_robot_ms is not None  # a ball passed with no launch time aborts first
        delay_ms = t_strike_robot_ms - t_launch_robot_ms
        if delay_ms >= delay_max_ms:
            reason = (
                f"no strike in time: the strike came {delay_ms:.0f} ms after the launch, "
                f"at or past the robot's ΔT limit of {delay_max_ms:.0f} ms"
            )
            return TimeVerdict(TimeAction.ABORT, AbortCause.NO_STRIKE, reason)
        # Without telemetry the end of the swing is never seen: decide after the result timeout.
        if has_swung or since_strike_report_ms > result_timeout_ms:
            return TimeVerdict(TimeAction.DECIDE)
        return None
    if since_strike_ms > result_timeout_ms:
        return TimeVerdict(
            TimeAction.ABORT, AbortCause.NO_RESULT, "no result from the robot after the strike"
        )
    return None
