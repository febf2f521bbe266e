"""The safety policy over its whole state space: input gaps, swing stops, late strikes and the
ball passing. Each rule is checked for every combination of its discrete inputs (table-driven)
and, for the times, over random values (hypothesis, derandomized). Pure: no robot, no clock."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robota_gui.storage.records import AbortCause
from robota_gui.teleop.safety_policy import (
    HEARTBEAT_LAPSE_MS,
    InputVerdict,
    TimeAction,
    feeder_stall_ms,
    input_abort_reason,
    is_swinging,
    judge_input,
    judge_time,
    late_window_left_ms,
    stall_abort_reason,
)
from robota_gui.teleop.teleop_types import NO_STRIKE_REASON
from robota_gui.teleop.trial_machine import TrialState

S = TrialState
BOOLS = (False, True)
LIMIT_MS = 1000.0
TIMEOUT_MS = 4000.0
DELAY_MAX_MS = 1200.0
#: Gaps around the limit: none, short, just under, at, just over, far over.
GAPS = (0.0, 1.0, LIMIT_MS - 1e-6, LIMIT_MS, LIMIT_MS + 1e-6, 1e9)

times = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


# ----- input gaps -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("is_ok", "gap_ms", "swinging", "in_flight", "passed", "stall"),
    list(itertools.product(BOOLS, GAPS, BOOLS, BOOLS, BOOLS, BOOLS)),
)
def test_every_input_case_gets_the_documented_verdict(
    is_ok, gap_ms, swinging, in_flight, passed, stall
):
    verdict = judge_input(
        is_input_ok=is_ok,
        gap_ms=gap_ms,
        abort_after_ms=LIMIT_MS,
        is_swinging=swinging,
        is_in_flight=in_flight,
        is_ball_passed=passed,
        is_stall=stall,
    )
    if is_ok:
        expected = InputVerdict.PLAY  # fresh input: play on, whatever else holds
    elif stall:
        expected = InputVerdict.HOLD  # the window's stall: never a STOP, never an abort
    elif swinging:
        expected = InputVerdict.STOP_SWING  # on the first tick of a gap, however short
    elif in_flight and (gap_ms > LIMIT_MS or passed):
        expected = InputVerdict.ABORT
    else:
        expected = InputVerdict.HOLD  # out of flight nothing is aborted, whatever the gap
    assert verdict is expected


@settings(derandomize=True, max_examples=300)
@given(
    short=st.floats(0.0, 1e5),
    extra=st.floats(0.0, 1e5),
    limit=st.floats(100.0, 10_000.0),
)
def test_a_longer_gap_never_softens_the_verdict(short, extra, limit):
    """In flight, a gap that aborts keeps aborting as it grows, and a gap that holds held at
    every shorter length."""
    kw = dict(is_input_ok=False, abort_after_ms=limit, is_swinging=False, is_in_flight=True)
    a = judge_input(gap_ms=short, is_ball_passed=False, **kw)
    b = judge_input(gap_ms=short + extra, is_ball_passed=False, **kw)
    assert (a, b) != (InputVerdict.ABORT, InputVerdict.HOLD)
    assert a is (InputVerdict.ABORT if short > limit else InputVerdict.HOLD)


@pytest.mark.parametrize(
    ("heartbeat", "is_ok", "age_ms"),
    list(itertools.product(BOOLS, BOOLS, (0.0, 20.0, HEARTBEAT_LAPSE_MS, 107.0, 1e6))),
)
def test_only_a_silent_heartbeat_source_is_a_stall(heartbeat, is_ok, age_ms):
    """A released deadman or a held stop key (fresh heartbeat), a pad (no heartbeat) or fresh
    input is never the window's stall; a lost input with a lapsed heartbeat is, for its age."""
    stall = feeder_stall_ms(has_heartbeat=heartbeat, is_input_ok=is_ok, input_age_ms=age_ms)
    is_stall = heartbeat and not is_ok and age_ms >= HEARTBEAT_LAPSE_MS
    assert stall == (age_ms if is_stall else None)


def test_a_stall_past_its_allowance_is_named_as_the_windows():
    words = stall_abort_reason(612.4, allowance_ms=500, passed=True, swing=False)
    assert words == (
        "the window stalled: no keyboard heartbeat for 612 ms, longer than the 500 ms a stall "
        "is allowed; the ball passed during it"
    )
    assert stall_abort_reason(600, allowance_ms=500, passed=False, swing=True).endswith(
        "(the swing was stopped)"
    )


def test_the_abort_reason_names_the_gap_or_the_ball():
    assert input_abort_reason("stale", gap_ms=1234.4, abort_after_ms=1000, passed=False) == (
        "input lost: stale for 1234 ms, longer than the limit of 1000 ms"
    )
    assert input_abort_reason("stale", gap_ms=5, abort_after_ms=1000, passed=True) == (
        "input lost: stale; the ball passed during the gap"
    )


# ----- swing stops ------------------------------------------------------------------------------

#: Telemetry as (t_robot_ms, strike_arm), around a strike onset at 100 ms; None: none yet.
TELEMETRY = (None, (50.0, "striking"), (100.0, "idle"), (150.0, "striking"), (150.0, "idle"))


@pytest.mark.parametrize(
    ("state", "sent", "stopped", "home_sent", "t_strike_ms", "tel"),
    list(itertools.product(S, BOOLS, BOOLS, BOOLS, (None, 100.0), TELEMETRY)),
)
def test_a_swing_is_in_progress_exactly_when_documented(
    state, sent, stopped, home_sent, t_strike_ms, tel
):
    swinging = is_swinging(
        state,
        is_strike_sent=sent,
        is_swing_stopped=stopped,
        is_home_sent=home_sent,
        t_strike_ms=t_strike_ms,
        tel_t_robot_ms=tel[0] if tel else None,
        tel_strike_arm=tel[1] if tel else "",
    )
    may_swing = state in (S.STRIKING, S.OUTCOME) or (state is S.RESET and not home_sent)
    if not sent or stopped or not may_swing:
        assert not swinging
    elif tel is None or t_strike_ms is None or tel[0] <= t_strike_ms:
        assert swinging  # nothing heard since the onset: assume it still swings
    else:
        assert swinging is (tel[1] == "striking")


@pytest.mark.parametrize(
    ("state", "passed", "in_flight", "home_sent", "t_strike_ms", "tel"),
    list(itertools.product(S, BOOLS, BOOLS, BOOLS, (None, 100.0), TELEMETRY)),
)
def test_a_gap_during_any_swing_stops_it(state, passed, in_flight, home_sent, t_strike_ms, tel):
    """Whatever the state, the ball or the gap: an input lost while the arm swings is a STOP."""
    swinging = is_swinging(
        state,
        is_strike_sent=True,
        is_swing_stopped=False,
        is_home_sent=home_sent,
        t_strike_ms=t_strike_ms,
        tel_t_robot_ms=tel[0] if tel else None,
        tel_strike_arm=tel[1] if tel else "",
    )
    for gap_ms in GAPS:
        verdict = judge_input(
            is_input_ok=False,
            gap_ms=gap_ms,
            abort_after_ms=LIMIT_MS,
            is_swinging=swinging,
            is_in_flight=in_flight,
            is_ball_passed=passed,
        )
        assert (verdict is InputVerdict.STOP_SWING) is swinging


# ----- the ball passing and late strikes ----------------------------------------------------------


@settings(derandomize=True, max_examples=300)
@given(
    limit=st.floats(100.0, 5000.0),
    launch=st.one_of(st.none(), times),
    now=st.one_of(st.none(), times),
    host=times,
)
def test_the_late_window_runs_on_the_robot_clock_when_known(limit, launch, now, host):
    left = late_window_left_ms(
        limit, t_launch_robot_ms=launch, robot_now_ms=now, since_launch_host_ms=host
    )
    if launch is None or now is None:
        assert left == limit - host
    else:
        assert left == limit - (now - launch)  # the host clock plays no part


def _time(state, **kw):
    args = dict(
        is_ball_passed=False,
        is_launch_unknown=False,
        t_launch_robot_ms=0.0,
        t_strike_robot_ms=None,
        late_left_ms=100.0,
        since_launch_ms=0.0,
        since_strike_ms=0.0,
        since_strike_report_ms=0.0,
        has_swung=False,
        result_timeout_ms=TIMEOUT_MS,
        delay_max_ms=DELAY_MAX_MS,
    )
    args.update(kw)
    return judge_time(state, **args)


#: Elapsed times around the result timeout.
ELAPSED = (0.0, TIMEOUT_MS, TIMEOUT_MS + 1e-6, 1e9)


#: Every combination of the discrete inputs and the times around each threshold (~9 000).
TIME_CASES = list(
    itertools.product(
        S, BOOLS, BOOLS, (-1.0, 0.0, 1.0), ELAPSED, (None, 500.0, 1200.0, 1500.0), BOOLS, ELAPSED
    )
)


def test_every_time_case_gets_the_documented_verdict():
    for case in TIME_CASES:
        try:
            _check_time_case(*case)
        except AssertionError as exc:  # name the case that broke
            raise AssertionError(f"(state, passed, unknown, ...) = {case}") from exc


def _check_time_case(state, passed, unknown, late_left, since, t_strike, swung, since_report):
    verdict = _time(
        state,
        is_ball_passed=passed,
        is_launch_unknown=unknown,
        t_strike_robot_ms=t_strike,
        late_left_ms=late_left,
        since_launch_ms=since,
        since_strike_ms=since,
        since_strike_report_ms=since_report,
        has_swung=swung,
    )
    abort = TimeAction.ABORT
    if state is S.LAUNCHED and passed:
        # The ball passed: only the late window counts, never the result timeout.
        assert verdict == (
            None if late_left > 0 else type(verdict)(abort, AbortCause.NO_STRIKE, NO_STRIKE_REASON)
        )
    elif state is S.LAUNCHED:
        if since <= TIMEOUT_MS:
            assert verdict is None
        else:
            assert verdict.action is abort and verdict.cause is AbortCause.NO_RESULT
            assert ("may have been launched" in verdict.reason) is unknown
    elif state is S.STRIKING and passed and t_strike is not None:
        # A late strike: at or past the ΔT limit it is no strike in time, even once swung.
        if t_strike >= DELAY_MAX_MS:
            assert verdict.action is abort and verdict.cause is AbortCause.NO_STRIKE
            assert f"{t_strike:.0f} ms after the launch" in verdict.reason
        elif swung or since_report > TIMEOUT_MS:
            assert verdict.action is TimeAction.DECIDE and verdict.cause is None
        else:
            assert verdict is None
    elif state is S.STRIKING:
        if since <= TIMEOUT_MS:
            assert verdict is None
        else:
            assert verdict.action is abort and verdict.cause is AbortCause.NO_RESULT
    else:
        assert verdict is None  # time decides nothing out of flight


@settings(derandomize=True, max_examples=400)
@given(
    state=st.sampled_from(list(S)),
    passed=st.booleans(),
    launch=times,
    strike=st.one_of(st.none(), times),
    late_left=times,
    since=times,
    since_report=times,
    swung=st.booleans(),
    delay_max=st.floats(100.0, 5000.0),
)
def test_time_verdicts_are_coherent_anywhere(
    state, passed, launch, strike, late_left, since, since_report, swung, delay_max
):
    """Over random clocks: only an undecided trial in flight is touched, an abort always names
    its cause and its words, and only a late strike is decided by time."""
    verdict = _time(
        state,
        is_ball_passed=passed,
        t_launch_robot_ms=launch,
        t_strike_robot_ms=strike,
        late_left_ms=late_left,
        since_launch_ms=since,
        since_strike_ms=since,
        since_strike_report_ms=since_report,
        has_swung=swung,
        delay_max_ms=delay_max,
    )
    if verdict is None:
        return
    assert state in (S.LAUNCHED, S.STRIKING)
    if verdict.action is TimeAction.ABORT:
        assert verdict.cause in (AbortCause.NO_STRIKE, AbortCause.NO_RESULT) and verdict.reason
    else:
        assert state is S.STRIKING and passed and strike is not None
        assert strike - launch < delay_max
