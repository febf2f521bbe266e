"""Robot-event reconciliation: each kind of event, with and without a trial in flight, folded
into the trial as the robot reported it; and what a TRIAL_DONE means. Pure: no robot, no loop."""

from __future__ import annotations

import itertools
from datetime import UTC, datetime

import pytest

from robota_gui.robot.interface import RobotEvent, RobotState
from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop.robot_events import (
    ResultAction,
    RobotAction,
    RobotClock,
    judge_result,
    reconcile,
)
from robota_gui.teleop.teleop_types import NO_STRIKE_REASON
from robota_gui.teleop.trial_machine import Transition, TrialData, TrialState


def _trial(**kw) -> TrialData:
    t = TrialData(
        started_at=datetime(2026, 1, 1, tzinfo=UTC),
        t_launch_host_s=0.0,
        speed_sent=0.5,
        transitions=[Transition(TrialState.ARMED, 0.0), Transition(TrialState.LAUNCHED, 0.0)],
    )
    for k, v in kw.items():
        setattr(t, k, v)
    return t


def _ev(kind, t_robot_ms=100.0, trial_id=None, **data):
    return RobotEvent(kind, t_robot_ms, 5.0, trial_id, data)


BOOLS = (False, True)


@pytest.mark.parametrize(
    ("reason", "in_flight", "latched"), list(itertools.product(("host", "button"), BOOLS, BOOLS))
)
def test_the_robots_own_stop_latches_once_and_our_echo_never(reason, in_flight, latched):
    r = reconcile(_ev("estop", reason=reason), _trial(), is_in_flight=in_flight,
                  is_stop_latched=latched)  # fmt: skip
    if reason == "host" or latched:
        assert r.action is RobotAction.NONE
    else:
        assert r.action is RobotAction.LATCH and r.reason == "the robot's emergency stop (button)"


@pytest.mark.parametrize(
    ("ev", "cause"),
    [
        (_ev("watchdog"), AbortCause.ROBOT_WATCHDOG),
        (_ev("error", wire="BOOT"), AbortCause.ROBOT_REBOOTED),
    ],
)
@pytest.mark.parametrize("in_flight", BOOLS)
def test_a_watchdog_or_reboot_aborts_only_a_ball_in_flight(ev, cause, in_flight):
    t = _trial()
    r = reconcile(ev, t, is_in_flight=in_flight, is_stop_latched=False)
    assert r.action is (RobotAction.ABORT if in_flight else RobotAction.NONE)
    assert r.cause is (cause if in_flight else None)
    assert t == _trial()  # the trial's record is not touched


@pytest.mark.parametrize("has_trial", BOOLS)
def test_a_lost_link_is_reported_with_or_without_a_trial(has_trial):
    r = reconcile(_ev("link_lost"), _trial() if has_trial else None, is_in_flight=False,
                  is_stop_latched=False)  # fmt: skip
    assert r.action is RobotAction.LINK_LOST


def test_the_robots_reports_set_the_trial_once_each():
    t = _trial(strike_angles=(10.0, 20.0))
    kw = dict(is_in_flight=True, is_stop_latched=False)
    assert reconcile(_ev("launched", 100.0, speed=0.7), t, **kw).action is RobotAction.NONE
    reconcile(_ev("launched", 999.0, speed=0.1), t, **kw)  # a repeat changes nothing
    assert (t.t_launch_ms, t.launch_speed) == (100.0, 0.7)
    assert t.transitions[1].t_robot_ms == 100.0  # the host's "launched", on the robot clock
    reconcile(_ev("strike_started", 400.0, theta1_deg=11.0, theta2_deg=21.0), t, **kw)
    reconcile(_ev("strike_started", 999.0, theta1_deg=0.0, theta2_deg=0.0), t, **kw)
    assert (t.t_strike_ms, t.strike_report_angles, t.t_strike_event_host_s) == (
        400.0,
        (11.0, 21.0),
        5.0,
    )
    r = reconcile(_ev("trial_done", 900.0, outcome="hit", delay_ms=300.0), t, **kw)
    assert r.action is RobotAction.RESULT and t.t_done_ms == 900.0
    assert reconcile(_ev("trial_done", 950.0, outcome="miss"), t, **kw).action is RobotAction.NONE
    assert t.robot_result == {"outcome": "hit", "delay_ms": 300.0}


def test_a_strike_report_without_our_strike_and_non_numbers_are_not_taken():
    t = _trial()
    kw = dict(is_in_flight=True, is_stop_latched=False)
    reconcile(_ev("strike_started", 400.0, theta1_deg=1.0, theta2_deg=2.0), t, **kw)
    assert t.t_strike_ms is None  # no strike of ours was sent
    reconcile(_ev("launched", 100.0, speed=float("nan")), t, **kw)
    assert t.t_launch_ms == 100.0 and t.launch_speed is None


@pytest.mark.parametrize("kind", ["launched", "strike_started", "trial_done"])
def test_scripted_trials_and_no_trial_are_left_alone(kind):
    t = _trial(strike_angles=(1.0, 2.0))
    kw = dict(is_in_flight=True, is_stop_latched=False)
    assert reconcile(_ev(kind, trial_id=7, outcome="hit"), t, **kw).action is RobotAction.NONE
    assert t == _trial(strike_angles=(1.0, 2.0))
    assert reconcile(_ev(kind, outcome="hit"), None, **kw).action is RobotAction.NONE


@pytest.mark.parametrize(
    ("data", "why"),
    [
        ({"refusal": "BUSY", "reason": "arm moving"}, "BUSY: arm moving"),
        ({"refusal": "ESTOP"}, "ESTOP"),
        ({}, "no reason given"),
    ],
)
def test_a_trial_the_robot_never_ran_says_why(data, why):
    t = _trial()
    r = reconcile(_ev("trial_done", is_started=False, **data), t, is_in_flight=True,
                  is_stop_latched=False)  # fmt: skip
    assert (r.action, r.reason) == (RobotAction.NOT_STARTED, why)
    assert t.robot_result is None


@pytest.mark.parametrize(
    ("result", "struck", "action", "cause", "by"),
    [
        ({"outcome": "aborted", "reason": "x"}, True, "abort", AbortCause.ROBOT_ABORTED, "robot"),
        ({"out": "aborted"}, False, "abort", AbortCause.ROBOT_ABORTED, "robot"),
        ({"outcome": "miss"}, False, "ball_passed", None, None),  # no dt: the ball passed
        ({"outcome": "miss", "delay_ms": float("nan")}, True, "ball_passed", None, None),
        ({"outcome": "hit", "delay_ms": 300.0}, False, "abort", AbortCause.NO_STRIKE, "system"),
        ({"outcome": "hit", "delay_ms": 300.0}, True, "decide", None, None),
        ({"out": "unknown", "delay_ms": 300.0}, True, "decide", None, None),
    ],
)
def test_what_a_trial_done_means(result, struck, action, cause, by):
    t = _trial(robot_result=result, strike_angles=(1.0, 2.0) if struck else None)
    v = judge_result(t)
    assert (v.action, v.cause) == (ResultAction(action), cause)
    assert v.by is (AbortedBy(by) if by else None)
    if action == "decide":
        assert v.out == result.get("outcome", result.get("out"))
    if cause is AbortCause.NO_STRIKE:
        assert v.reason == NO_STRIKE_REASON
    if cause is AbortCause.ROBOT_ABORTED:
        assert v.reason.startswith("the robot aborted the trial (")


def test_the_robot_clock_carries_the_freshest_stamp_on():
    clock = RobotClock()
    assert clock.now_ms(None, 10.0) is None
    clock.note(RobotEvent("launched", 1000.0, 10.0))
    clock.note(RobotEvent("link_lost", None, 11.0))  # no stamp: ignored
    assert clock.now_ms(None, 10.5) == pytest.approx(1500.0)
    older = RobotState(900.0, 9.0, 0.0, 0.0, "idle", "idle", False)
    assert clock.now_ms(older, 10.5) == pytest.approx(1500.0)  # the event is fresher
    newer = RobotState(2000.0, 10.2, 0.0, 0.0, "idle", "idle", False)
    assert clock.now_ms(newer, 10.5) == pytest.approx(2300.0)
    assert clock.now_ms(newer, 9.0) == pytest.approx(2000.0)  # never carried backwards
