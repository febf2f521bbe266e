"""Scripted trials on `SerialRobot`: TRIAL (or, without `trial` in the caps, LAUNCH and a
STRIKE timed by the host), waiting for the robot's record, and reconciliation: what became of
a trial whose command got no reply or whose link was cut, asked of the robot (RESULT) and
never guessed (docs/protocol.md sections 5-6). A trial's id is its idempotency key: nothing
here launches twice for one id."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

from robota_gui.robot.interface import RobotError, RobotState, TrialResult
from robota_gui.robot.link_requests import ESTOP_WORDS, StopResend
from robota_gui.robot.link_state import host_now
from robota_gui.robot.link_thread import LinkThread
from robota_gui.robot.trial_results import (
    REBOOTED_LAUNCHED,
    REBOOTED_MAYBE,
    TrialWait,
    aborted,
    not_started,
    result_from_record,
)
from robota_gui.robot.wire import Frame

_log = logging.getLogger(__name__)

#: How often a waiting run_trial asks for the result when telemetry gives no hint.
_RESULT_POLL_S = 0.5
#: A TRIAL proven never to have run (no reply, then UNKNOWN_TRIAL) is sent again this often.
_N_TRIAL_RESENDS = 2
#: How long a trial cut by a lost link waits for the reconnect to ask the robot what happened.
_RECONCILE_WAIT_S = 3.0
#: Refusals of a TRIAL (or LAUNCH) that prove it never ran (contract of issue 24): NO_SESSION
#: only while no ACK or LAUNCHED was seen and the robot did not reboot under it.
_NOT_STARTED_REFUSALS = ("BUSY", "RANGE", "ESTOP", "UNSUPPORTED", "NO_SESSION")


class TrialRunner(LinkThread):
    """Running and reconciling scripted trials (see the module docstring)."""

    #: `SerialRobot.latest_state` (serial_robot.py): the newest state the robot reported.
    latest_state: Callable[[], RobotState | None]

    def _run_trial(self, w: TrialWait, timeout_s: float) -> TrialResult:
        # _request adds the session id: a retry reaching a rebooted robot is refused.
        fields = {"id": w.trial_id, "v": w.v, "dt": w.dt, "t1": w.t1, "t2": w.t2}
        for attempt in range(1 + _N_TRIAL_RESENDS):
            try:
                ack = self._request("TRIAL", fields, trial=w)
            except StopResend:
                return self._reconcile_stopped(w, timeout_s, "TRIAL")
            except RobotError as exc:
                if exc.refusal:
                    return self._refused(w, exc)
                # No reply, or the link went: the robot may have launched. Ask it (section 6,
                # "Late results"), never guess.
                result = self._reconcile(w, timeout_s, exc.message)
                # Proven never to have run (UNKNOWN_TRIAL after every copy): send it again as
                # a new command, which cannot launch a second ball.
                if result.refusal == "UNKNOWN_TRIAL" and attempt < _N_TRIAL_RESENDS:
                    w.event.clear()
                    w.abort_reason = ""
                    continue
                return result
            if ack.get("state") == "done":  # protocol 1.2: a repeat, answered with its record
                return result_from_record(w, ack, self._identity)
            return self._await_trial(w, timeout_s)
        raise AssertionError("unreachable")

    def _run_launch_strike(self, w: TrialWait, timeout_s: float) -> TrialResult:
        """The host's fallback for a robot without `trial` (section 5): LAUNCH with the trial's
        id, then STRIKE when `dt` ms have passed since the LAUNCH went out. The link's latency
        is the same both ways, so the robot runs close to `dt`; its STRIKE_STARTED and
        TRIAL_DONE say the ΔT it ran, and that is what is recorded."""
        try:
            ack = self._request("LAUNCH", {"v": w.v, "id": w.trial_id}, trial=w)
        except StopResend:
            ack = None
        except RobotError as exc:
            if exc.refusal:
                return self._refused(w, exc)
            return self._reconcile(w, timeout_s, exc.message)
        if ack is None and not w.is_launched:
            return self._reconcile_stopped(w, timeout_s, "LAUNCH")
        if ack is not None and ack.get("state") == "done":
            return result_from_record(w, ack, self._identity)
        strike_s = w.t_sent_s + w.dt / 1000.0
        while host_now() < strike_s - 0.002 and not w.event.is_set():
            w.event.wait(min(strike_s - 0.002 - host_now(), 0.05))
        while host_now() < strike_s and not w.event.is_set():
            time.sleep(0)  # the last 2 ms: the OS timer is too coarse for ΔT
        if not w.event.is_set():  # not already over (the ball passed, an e-stop, a reboot)
            try:
                self._request("STRIKE", {"t1": w.t1, "t2": w.t2})
            except RobotError as exc:
                # The trial goes on without a strike; the robot's record says so (dt=-).
                _log.warning(
                    "%s: trial %d: strike not run: %s",
                    self.url,
                    w.trial_id,
                    exc.message,
                )
        return self._await_trial(w, timeout_s)

    def _reconcile_stopped(self, w: TrialWait, timeout_s: float, verb: str) -> TrialResult:
        """The launching command was not sent again (`StopResend`): what became of it."""
        result = self._reconcile(w, timeout_s, f"no reply to {verb}")
        if not result.is_started and self._is_estop_latched:
            return not_started(w, ESTOP_WORDS, "ESTOP")  # proven not run; the latch stops it
        return result

    def _refused(self, w: TrialWait, exc: RobotError) -> TrialResult:
        """The robot (or the host, for a latched e-stop) refused the launching command."""
        code = exc.refusal
        if w.is_launched:
            # A copy ran (its ACK or LAUNCHED was seen); this refusal is of a later copy.
            reason = REBOOTED_LAUNCHED if code == "NO_SESSION" or w.saw_boot else exc.message
            return aborted(w, reason)
        if code == "REPEATED":
            return aborted(
                w,
                f"the robot ran this trial already and no longer keeps its record ({exc.message})",
            )
        if code in _NOT_STARTED_REFUSALS and not (code == "NO_SESSION" and w.saw_boot):
            return not_started(w, exc.message, code)
        if w.saw_boot:
            return aborted(w, REBOOTED_MAYBE)
        return aborted(w, f"the robot refused the trial: {exc.message}")

    def _await_trial(self, w: TrialWait, timeout_s: float) -> TrialResult:
        deadline = host_now() + timeout_s
        # A noisy line may eat the replies to RESULT too: keep asking a while longer, as long
        # as the robot is there (only "no reply" extends it).
        noisy_deadline = deadline + 2 * timeout_s
        next_poll_s = host_now() + _RESULT_POLL_S
        t_hint_ms = w.t_ack_ms if w.t_ack_ms is not None else math.inf
        if w.t_launch_ms is not None:
            t_hint_ms = min(t_hint_ms, w.t_launch_ms)
        while True:
            slice_s = min(0.02, max(deadline - host_now(), 0.0))
            if w.event.wait(slice_s):
                if w.done is not None:
                    return result_from_record(w, w.done, self._identity)
                if w.is_final:
                    return aborted(w, w.abort_reason)
                return self._reconcile(w, timeout_s, w.abort_reason)
            now = host_now()
            state = self.latest_state()
            # Telemetry says the trial is over but TRIAL_DONE has not come (lost on a noisy
            # line), or it has been a while: ask the robot for its record.
            is_over = state is not None and not state.trial_active and state.t_robot_ms > t_hint_ms
            if not (is_over or now >= next_poll_s or now >= deadline):
                continue
            # RESULT's reply waits, as every reply, until what the OS holds is read: a
            # TRIAL_DONE already in the backlog wins over the deadline.
            next_poll_s = now + _RESULT_POLL_S
            t_hint_ms = state.t_robot_ms if is_over and state is not None else t_hint_ms
            try:
                frame = self._request("RESULT", {"id": w.trial_id})
            except RobotError as exc:
                if w.event.is_set():
                    continue
                if exc.code == "rejected":
                    if exc.refusal == "UNKNOWN_TRIAL" and w.saw_boot:
                        return aborted(w, w.abort_reason or REBOOTED_LAUNCHED)
                    return aborted(w, "the robot lost the trial")
                limit = noisy_deadline if exc.code == "no_reply" else deadline
                if host_now() >= limit:
                    return aborted(w, f"no result: {exc.message}")
                continue
            if frame.get("state") == "done":
                return result_from_record(w, frame, self._identity)
            if host_now() >= deadline:
                return aborted(w, f"no result within {timeout_s:.1f} s")

    def _result_through_noise(self, trial_id: int, timeout_s: float) -> Frame:
        """RESULT, asked again while the link is up but the replies do not get through (a
        noisy line), for up to `timeout_s`; a refusal or a lost link ends it at once."""
        end_s = host_now() + timeout_s
        while True:
            try:
                return self._request("RESULT", {"id": trial_id})
            except RobotError as exc:
                if exc.refusal or exc.code != "no_reply" or host_now() >= end_s:
                    raise

    def _reconcile(self, w: TrialWait, timeout_s: float, reason: str) -> TrialResult:
        """What became of a trial whose launching command got no reply or whose link was cut:
        its events, or the robot's record after a reconnect (records survive a new HELLO),
        decide. After a reboot under it the robot has no record: it stays "may have run"."""
        if w.done is not None:
            return result_from_record(w, w.done, self._identity)
        end_s = host_now() + _RECONCILE_WAIT_S
        while not self._session_ready.is_set() and self._running and host_now() < end_s:
            if w.is_final:
                return aborted(w, w.abort_reason)
            self._session_ready.wait(0.05)
        if w.done is not None:
            return result_from_record(w, w.done, self._identity)
        if w.is_final:
            return aborted(w, w.abort_reason)
        try:
            frame = self._result_through_noise(w.trial_id, timeout_s)
        except RobotError as exc:
            if w.done is not None:
                return result_from_record(w, w.done, self._identity)
            if w.is_final:
                return aborted(w, w.abort_reason)
            if exc.refusal == "UNKNOWN_TRIAL" and not w.is_launched and not w.saw_boot:
                return not_started(w, reason, "UNKNOWN_TRIAL")
            what = "launched" if w.is_launched else "may have launched"
            return aborted(w, f"{reason}; the robot {what} (no result: {exc.message})")
        if frame.get("state") == "done":
            return result_from_record(w, frame, self._identity)
        # It is running: wait for it as for any trial (a fresh wait, the link may be new).
        w.is_launched = True
        w.event.clear()
        w.abort_reason = ""
        return self._await_trial(w, timeout_s)
