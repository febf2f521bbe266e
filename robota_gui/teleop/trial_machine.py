"""The human trial state machine as data: `TrialState`, `TrialEvent`, the `TRANSITIONS` table,
the trial in progress (`TrialData`) and the stick's strike trigger. The rules that judge
input gaps and time are `safety_policy`'s.

No threads, no I/O and no clock of its own here: every time is an argument (host monotonic
seconds), so the machine can be tested pair by pair. `TeleopLoop` feeds it and carries out
what it decides (robot commands, saving).
"""

from __future__ import annotations

import collections
import enum
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from robota_gui.storage.records import AbortCause, AbortedBy


class TrialState(enum.StrEnum):
    """Where a human trial is, in the order a trial passes through the states."""

    IDLE = "idle"  # no session
    ARMED = "armed"  # waiting for the launch press
    LAUNCHED = "launched"  # the ball is in flight, no strike yet (or a late strike may come)
    STRIKING = "striking"  # the strike was sent; its result is not known yet
    OUTCOME = "outcome"  # the outcome is known or under review (sensor, operator) or aborted
    RESET = "reset"  # saved; the robot returns to rest before the next trial


class TrialEvent(enum.StrEnum):
    """What can happen to a trial; `TRANSITIONS` says where each leads from each state."""

    SESSION_STARTED = "session_started"
    LAUNCH_SENT = "launch_sent"  # the robot accepted the launch
    STRIKE_SENT = "strike_sent"  # the robot accepted the strike
    DECIDED = "decided"  # the robot's result is in: sensor outcome or the operator's call
    ABORTED = "aborted"  # a fault, the STOP, an input loss past its limit, no strike in time
    SAVED = "saved"  # the row went to the storage thread
    NOT_STARTED = "not_started"  # the robot reported it never ran the trial: no row, play on
    READY = "ready"  # the robot is at rest again and the quota is not met
    SESSION_ENDED = "session_ended"  # operator, quota, window closed, saving failed


_S, _E = TrialState, TrialEvent

#: (state, event) -> next state. A pair not listed is ignored: `TrialMachine.fire` returns
#: False and changes nothing (no state change, no transition recorded). Ending the session is
#: possible from every state; an abort only while the ball is in flight (in "outcome" the
#: trial is already decided, and a fault there is handled by the caller keeping the outcome).
TRANSITIONS: dict[tuple[TrialState, TrialEvent], TrialState] = {
    (_S.IDLE, _E.SESSION_STARTED): _S.ARMED,
    (_S.ARMED, _E.LAUNCH_SENT): _S.LAUNCHED,
    (_S.LAUNCHED, _E.STRIKE_SENT): _S.STRIKING,
    (_S.LAUNCHED, _E.ABORTED): _S.OUTCOME,
    (_S.STRIKING, _E.DECIDED): _S.OUTCOME,
    (_S.STRIKING, _E.ABORTED): _S.OUTCOME,
    (_S.OUTCOME, _E.SAVED): _S.RESET,
    # Nothing happened (the robot refused or never ran it): back to armed, nothing to save.
    **{(state, _E.NOT_STARTED): _S.ARMED for state in (_S.LAUNCHED, _S.STRIKING, _S.OUTCOME)},
    (_S.RESET, _E.READY): _S.ARMED,
    **{(state, _E.SESSION_ENDED): _S.IDLE for state in TrialState},
}

#: States in which a trial exists and is not saved yet.
TRIAL_STATES = frozenset({_S.LAUNCHED, _S.STRIKING, _S.OUTCOME})


@dataclass(frozen=True)
class Transition:
    """One state change: host monotonic time and, where the robot reported it, robot time."""

    state: str
    t_host_s: float
    t_robot_ms: float | None = None


@dataclass
class TrialData:
    """The trial in progress (owned by the loop thread; plain data)."""

    started_at: datetime
    t_launch_host_s: float
    speed_sent: float
    transitions: list[Transition]
    t_launch_ms: float | None = None
    t_strike_ms: float | None = None
    t_done_ms: float | None = None
    strike_angles: tuple[float, float] | None = None  # sent, as the robot acknowledged them
    # The robot's own reports: v of its LAUNCHED, t1/t2 of its STRIKE_STARTED.
    launch_speed: float | None = None
    strike_report_angles: tuple[float, float] | None = None
    t_strike_host_s: float | None = None
    robot_result: dict[str, Any] | None = None
    outcome: str | None = None  # final
    outcome_source: str = "operator"
    reason: str = ""
    abort_cause: AbortCause | None = None
    aborted_by: AbortedBy | None = None
    pending: str | None = None  # sensor outcome under review
    review_until_s: float | None = None
    is_label_needed: bool = False
    is_review_held: bool = False
    crossing_t_s: float | None = None
    last_deflection: float = 0.0
    samples: dict[str, list[float]] = field(default_factory=lambda: collections.defaultdict(list))
    last_tel_ms: float | None = None
    input_name: str = ""
    trigger: str = ""
    # The robot decided the ball passed with no strike of its own (TRIAL_DONE without dt): the
    # trial waits for a late strike, timed on the robot clock.
    is_ball_passed: bool = False
    t_passed_ms: float | None = None
    t_strike_event_host_s: float | None = None  # time.monotonic when STRIKE_STARTED came in
    # The swing was halted by our STOP (acknowledged by the robot): no more STOPs for it.
    is_swing_stopped: bool = False
    input_gap_ms_max: float = 0.0  # the longest input gap seen during the trial
    # The longest silence of the process feeding the input (the window, for the keyboard).
    window_stall_ms_max: float = 0.0
    # The LAUNCH went out but its answer never came: the ball may be in flight. Until the robot
    # reports the launch, the trial's speed is not known (`trial_records`).
    is_launch_unconfirmed: bool = False


class TrialMachine:
    """The state and the trial in progress; `fire` moves it through `TRANSITIONS`."""

    def __init__(self) -> None:
        self.state = TrialState.IDLE
        self.trial: TrialData | None = None

    def fire(self, event: TrialEvent, now_s: float, t_robot_ms: float | None = None) -> bool:
        """Take `event` at host time `now_s`: True and the new state recorded in the trial's
        transitions when the table has the pair, else False with nothing changed."""
        target = TRANSITIONS.get((self.state, event))
        if target is None:
            return False
        self.state = target
        if self.trial is not None:
            self.trial.transitions.append(Transition(target, now_s, t_robot_ms))
        return True

    def begin(self, trial: TrialData) -> None:
        """A launch is about to be sent for `trial` (still "armed" until LAUNCH_SENT)."""
        self.trial = trial

    @property
    def is_in_flight(self) -> bool:
        """A ball launched and its outcome not known yet: the only time faults abort."""
        t = self.trial
        return self.state in (_S.LAUNCHED, _S.STRIKING) and t is not None and t.outcome is None

    @property
    def is_mid_trial(self) -> bool:
        return self.state in TRIAL_STATES

    def abort(self, cause: AbortCause, by: AbortedBy, reason: str, now_s: float) -> bool:
        """Mark the trial aborted (the outcome is final); False when there is nothing to abort."""
        t = self.trial
        if t is None or t.outcome is not None:
            return False
        t.outcome, t.reason = "aborted", reason
        t.abort_cause, t.aborted_by = cause, by
        # Whoever decided it: the operator's own STOP or session end is the operator's call;
        # a rule of the host or the robot's word is nobody's outcome ("none").
        t.outcome_source = "operator" if by is AbortedBy.OPERATOR else "none"
        self.fire(TrialEvent.ABORTED, now_s)
        return True


def is_deflection_strike_due(
    trial: TrialData, deflection: float, *, threshold: float, settle_ms: float, now_s: float
) -> bool:
    """The stick trigger: past `threshold`, strike once the stick has settled, reached its
    rim, or `settle_ms` passed since it crossed (so the aim is where the volunteer meant)."""
    due = False
    if deflection >= threshold:
        if trial.crossing_t_s is None:
            trial.crossing_t_s = now_s
        settled = abs(deflection - trial.last_deflection) < 0.01
        waited = (now_s - trial.crossing_t_s) * 1000.0 >= settle_ms
        due = deflection >= 0.97 or settled or waited
    else:
        trial.crossing_t_s = None
    trial.last_deflection = deflection
    return due
