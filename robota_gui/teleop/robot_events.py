"""Robot-event reconciliation for a human trial: what the robot reported, folded into the
trial in progress, and what is left for the loop to carry out.

The robot's reports are the record of what physically happened (docs/data-format.md): its
LAUNCHED, STRIKE_STARTED and TRIAL_DONE set the trial's robot-clock times, speed, angles and
result here (`reconcile`), whatever the host sent. What must be *done* about an event (latch
the STOP, abort, decide the outcome) comes back as a `Reconciled` action; `judge_result` says
what a TRIAL_DONE means for the trial. No threads, no robot commands here: `TeleopLoop` feeds
the events in the order they came and carries out the answers.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

from robota_gui.robot.interface import RobotEvent, RobotState
from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop.teleop_types import NO_STRIKE_REASON
from robota_gui.teleop.trial_machine import TrialData, TrialState
from robota_gui.teleop.trial_records import finite


class RobotAction(enum.StrEnum):
    """What an event leaves for the loop to do."""

    NONE = "none"  # recorded (or not ours): nothing to do
    LATCH = "latch"  # the robot's own emergency stop: latch the STOP
    ABORT = "abort"  # the robot ended the trial in flight (watchdog, reboot)
    LINK_LOST = "link_lost"
    NOT_STARTED = "not_started"  # the robot never ran the trial: no row
    RESULT = "result"  # the trial's TRIAL_DONE came in: see `judge_result`


@dataclass(frozen=True)
class Reconciled:
    action: RobotAction
    reason: str = ""  # the words of the latch or abort, or why the trial was not started
    cause: AbortCause | None = None


_NOTHING = Reconciled(RobotAction.NONE)


def reconcile(
    ev: RobotEvent, t: TrialData | None, *, is_in_flight: bool, is_stop_latched: bool
) -> Reconciled:
    """Fold `ev` into the trial in progress `t` (None: no trial) and say what is left to do.

    Only the first of each report counts (a repeated LAUNCHED or TRIAL_DONE changes nothing);
    events of scripted trials (they carry a trial id) are not a teleoperated trial's.
    """
    kind = ev.kind
    if kind == "estop":
        why = str(ev.data.get("reason", "robot"))
        # why=host is the echo of our own STOP, latched when it was sent. Its event can reach
        # the loop after the STOP was reset (the reset's request overtakes it), and must not
        # latch it again.
        if not is_stop_latched and why != "host":
            return Reconciled(RobotAction.LATCH, f"the robot's emergency stop ({why})")
        return _NOTHING
    if kind == "watchdog" and is_in_flight:
        return Reconciled(
            RobotAction.ABORT, "the robot's watchdog stopped the arms", AbortCause.ROBOT_WATCHDOG
        )
    if kind == "link_lost":
        return Reconciled(RobotAction.LINK_LOST)
    if kind == "error" and ev.data.get("wire") == "BOOT" and is_in_flight:
        return Reconciled(
            RobotAction.ABORT, "the robot rebooted during the trial", AbortCause.ROBOT_REBOOTED
        )
    if t is None or ev.trial_id is not None:
        return _NOTHING  # not a teleoperated trial (scripted trials carry an id)
    if kind == "launched" and t.t_launch_ms is None:
        t.t_launch_ms = ev.t_robot_ms
        speed = ev.data.get("speed")
        t.launch_speed = float(speed) if finite(speed) else None
        _stamp_robot(t, TrialState.LAUNCHED, ev.t_robot_ms)
    elif kind == "strike_started" and t.t_strike_ms is None and t.strike_angles is not None:
        t.t_strike_ms = ev.t_robot_ms
        t.t_strike_event_host_s = ev.t_host_s
        t1, t2 = ev.data.get("theta1_deg"), ev.data.get("theta2_deg")
        if finite(t1) and finite(t2):
            t.strike_report_angles = (float(t1), float(t2))
        _stamp_robot(t, TrialState.STRIKING, ev.t_robot_ms)
    elif kind == "trial_done" and ev.data.get("is_started") is False:
        refusal = str(ev.data.get("refusal") or "")
        reason = str(ev.data.get("reason") or "")
        why = ": ".join(filter(None, (refusal, reason))) or "no reason given"
        return Reconciled(RobotAction.NOT_STARTED, why)
    elif kind == "trial_done" and t.robot_result is None:
        t.robot_result = dict(ev.data)
        t.t_done_ms = ev.t_robot_ms
        if t.outcome is None:
            return Reconciled(RobotAction.RESULT)
    return _NOTHING


def _stamp_robot(t: TrialData, state: TrialState, t_robot_ms: float | None) -> None:
    """The robot-clock time of the host's transition into `state`, once the robot reports it."""
    for i, tr in enumerate(t.transitions):
        if tr.state == state and tr.t_robot_ms is None:
            t.transitions[i] = replace(tr, t_robot_ms=t_robot_ms)


class ResultAction(enum.StrEnum):
    ABORT = "abort"  # `cause`, `reason`, decided by `by`
    BALL_PASSED = "ball_passed"  # no strike of the robot's own: a late strike may still come
    DECIDE = "decide"  # the outcome `out` is known to the robot (sensor or operator next)


@dataclass(frozen=True)
class ResultVerdict:
    action: ResultAction
    out: str = ""
    reason: str = ""
    cause: AbortCause | None = None
    by: AbortedBy | None = None


def judge_result(t: TrialData) -> ResultVerdict:
    """What the robot's TRIAL_DONE (`t.robot_result`) means for the undecided trial `t`."""
    result = t.robot_result or {}
    out = str(result.get("outcome", result.get("out", "aborted")))
    if out == "aborted":
        return ResultVerdict(
            ResultAction.ABORT,
            reason=f"the robot aborted the trial ({result.get('reason') or 'no reason'})",
            cause=AbortCause.ROBOT_ABORTED,
            by=AbortedBy.ROBOT,
        )
    if not finite(result.get("delay_ms")):
        return ResultVerdict(ResultAction.BALL_PASSED)
    if t.strike_angles is None:
        # A strike the host never sent.
        return ResultVerdict(
            ResultAction.ABORT,
            reason=NO_STRIKE_REASON,
            cause=AbortCause.NO_STRIKE,
            by=AbortedBy.SYSTEM,
        )
    return ResultVerdict(ResultAction.DECIDE, out=out)


class RobotClock:
    """The robot clock as the host knows it: the freshest robot stamp (telemetry or an event)
    carried on by the host clock since that stamp arrived (fresh telemetry keeps the carry-on
    short)."""

    def __init__(self) -> None:
        # (t_robot_ms, time.monotonic on arrival) of the freshest event stamp.
        self._stamp: tuple[float, float] | None = None

    def note(self, ev: RobotEvent) -> None:
        if ev.t_robot_ms is not None and math.isfinite(ev.t_robot_ms):
            self._stamp = (ev.t_robot_ms, ev.t_host_s)

    def now_ms(self, st: RobotState | None, host_now_s: float) -> float | None:
        """The robot clock at host monotonic `host_now_s`, with `st` the latest telemetry."""
        best = self._stamp
        if st is not None and (best is None or st.t_host_s >= best[1]):
            best = (st.t_robot_ms, st.t_host_s)
        if best is None:
            return None
        return best[0] + max(host_now_s - best[1], 0.0) * 1000.0
