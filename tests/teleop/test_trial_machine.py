"""The pure trial state machine: every (state, event) pair, in the table or not, and the
stick's strike trigger. No robot, no thread, no clock: times are arguments. The input-loss
and time rules are tests/teleop/test_safety_policy.py's."""

from __future__ import annotations

import itertools
from datetime import UTC, datetime

import pytest

from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop.trial_machine import (
    TRANSITIONS,
    Transition,
    TrialData,
    TrialEvent,
    TrialMachine,
    TrialState,
    is_deflection_strike_due,
)

S, E = TrialState, TrialEvent

#: The table written out by hand: a change to TRANSITIONS must be made here too, on purpose.
EXPECTED = {
    (S.IDLE, E.SESSION_STARTED): S.ARMED,
    (S.ARMED, E.LAUNCH_SENT): S.LAUNCHED,
    (S.LAUNCHED, E.STRIKE_SENT): S.STRIKING,
    (S.LAUNCHED, E.ABORTED): S.OUTCOME,
    (S.STRIKING, E.DECIDED): S.OUTCOME,
    (S.STRIKING, E.ABORTED): S.OUTCOME,
    (S.OUTCOME, E.SAVED): S.RESET,
    (S.RESET, E.READY): S.ARMED,
    (S.LAUNCHED, E.NOT_STARTED): S.ARMED,
    (S.STRIKING, E.NOT_STARTED): S.ARMED,
    (S.OUTCOME, E.NOT_STARTED): S.ARMED,
    **{(s, E.SESSION_ENDED): S.IDLE for s in S},
}
ALL_PAIRS = list(itertools.product(TrialState, TrialEvent))


def _trial(now_s: float = 10.0) -> TrialData:
    return TrialData(
        started_at=datetime(2026, 12, 17, tzinfo=UTC),
        t_launch_host_s=now_s,
        speed_sent=0.9,
        transitions=[Transition(S.ARMED, now_s)],
    )


def _machine_in(state: TrialState, *, with_trial: bool) -> TrialMachine:
    m = TrialMachine()
    m.state = state
    m.trial = _trial() if with_trial else None
    return m


def test_the_table_is_the_documented_one():
    assert TRANSITIONS == EXPECTED


@pytest.mark.parametrize(("state", "event"), [p for p in ALL_PAIRS if p in EXPECTED])
def test_a_pair_in_the_table_moves_and_is_recorded(state, event):
    m = _machine_in(state, with_trial=True)
    n_before = len(m.trial.transitions)
    assert m.fire(event, 12.5, t_robot_ms=777.0) is True
    assert m.state is EXPECTED[(state, event)]
    assert m.trial.transitions[n_before:] == [Transition(EXPECTED[(state, event)], 12.5, 777.0)]


@pytest.mark.parametrize(("state", "event"), [p for p in ALL_PAIRS if p not in EXPECTED])
def test_a_pair_not_in_the_table_is_ignored_and_changes_nothing(state, event):
    m = _machine_in(state, with_trial=True)
    before = list(m.trial.transitions)
    assert m.fire(event, 12.5) is False
    assert m.state is state
    assert m.trial.transitions == before


@pytest.mark.parametrize(("state", "event"), [p for p in ALL_PAIRS if p in EXPECTED])
def test_without_a_trial_the_state_still_moves(state, event):
    m = _machine_in(state, with_trial=False)
    assert m.fire(event, 1.0) is True
    assert m.state is EXPECTED[(state, event)]


def test_a_whole_trial_walks_the_table():
    m = TrialMachine()
    assert m.fire(E.SESSION_STARTED, 0.0)
    m.begin(_trial(1.0))
    for event, now in ((E.LAUNCH_SENT, 1.0), (E.STRIKE_SENT, 1.3), (E.DECIDED, 1.8)):
        assert m.fire(event, now)
    assert m.is_mid_trial and not m.is_in_flight
    assert m.fire(E.SAVED, 1.9) and m.fire(E.READY, 2.5)
    assert [tr.state for tr in m.trial.transitions] == [
        "armed",
        "launched",
        "striking",
        "outcome",
        "reset",
        "armed",
    ]


@pytest.mark.parametrize("state", [S.LAUNCHED, S.STRIKING])
def test_an_abort_in_flight_is_final_and_names_cause_and_decider(state):
    m = _machine_in(state, with_trial=True)
    assert m.is_in_flight
    assert m.abort(AbortCause.INPUT_LOST, AbortedBy.SYSTEM, "input lost", 3.0)
    t = m.trial
    assert (t.outcome, t.abort_cause, t.aborted_by) == ("aborted", "input_lost", "system")
    assert t.outcome_source == "none"  # a rule decided, not a person
    assert m.state is S.OUTCOME
    # A second abort changes nothing: the first cause stands.
    assert not m.abort(AbortCause.LINK_LOST, AbortedBy.SYSTEM, "link", 4.0)
    assert t.abort_cause is AbortCause.INPUT_LOST


def test_an_operator_abort_is_the_operators_outcome():
    m = _machine_in(S.LAUNCHED, with_trial=True)
    m.abort(AbortCause.STOP_PRESSED, AbortedBy.OPERATOR, "STOP pressed", 3.0)
    assert m.trial.outcome_source == "operator"


def test_an_abort_in_outcome_keeps_the_state_and_adds_no_transition():
    m = _machine_in(S.OUTCOME, with_trial=True)
    before = list(m.trial.transitions)
    assert m.abort(AbortCause.SESSION_ENDED, AbortedBy.OPERATOR, "ended", 3.0)
    assert m.state is S.OUTCOME and m.trial.transitions == before


def test_the_stick_trigger_waits_to_settle_or_for_the_rim():
    t = _trial()
    kw = dict(threshold=0.35, settle_ms=30.0)
    assert not is_deflection_strike_due(t, 0.2, now_s=0.000, **kw)  # below the threshold
    assert not is_deflection_strike_due(t, 0.5, now_s=0.005, **kw)  # crossing, still moving
    assert not is_deflection_strike_due(t, 0.7, now_s=0.010, **kw)
    assert is_deflection_strike_due(t, 0.705, now_s=0.015, **kw)  # settled
    t2 = _trial()
    assert is_deflection_strike_due(t2, 0.98, now_s=0.0, **kw)  # at the rim at once
    t3 = _trial()
    assert not is_deflection_strike_due(t3, 0.4, now_s=0.000, **kw)
    assert not is_deflection_strike_due(t3, 0.6, now_s=0.020, **kw)
    assert is_deflection_strike_due(t3, 0.8, now_s=0.031, **kw)  # settle_ms passed
