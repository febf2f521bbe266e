"""`TrialController`: the loop-thread side of a human session, carrying out what the trial
machine (`trial_machine`), the safety policy (`safety_policy`) and the robot's reports
(`robot_events`) decide: every robot motion command of a human session (holding the
`ControlArbiter` lease), the STOP and its reset, the launch and the strike, the end of a
session, and the snapshot the GUI pulls. Saving is `trial_commit`'s.

Every method runs on the loop thread, except `_send_estop` (any thread) and the executors'
jobs. `TeleopLoop` (teleop_loop.py) adds the thread, the public requests and the tick that
feeds time, input and robot events in; `RequestHandlers` (request_table.py) what each queued
request does. No public names here: the loop's public surface is `TeleopLoop`'s
(core/core_surface.py mirrors it).
"""

from __future__ import annotations

import collections
import contextlib
import logging
import math
import queue
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from datetime import UTC, datetime
from typing import Any

import numpy as np

from robota_gui.inputs.interface import InputEvent, InputSample, InputSource, StrikeTrigger
from robota_gui.robot.interface import JointLimits, Robot, RobotError, RobotEvent
from robota_gui.storage import SessionWriter, TrialRecord
from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop.robot_events import (
    ResultAction,
    RobotAction,
    RobotClock,
    judge_result,
    reconcile,
)
from robota_gui.teleop.safety_policy import (
    TimeAction,
    is_swinging,
    judge_time,
    late_window_left_ms,
)
from robota_gui.teleop.stick_mapping import deflection, stick_to_angles
from robota_gui.teleop.teleop_types import (
    LINK_LOST_MESSAGE,
    NO_STRIKE_REASON,
    SYSTEM_END_CAUSES,
    TELEOP_OWNER,
    RequestKind,
    RobotSlot,
    SwingStop,
    TeleopSettings,
    TeleopSnapshot,
)
from robota_gui.teleop.trial_commit import TrialStore, commit_payload
from robota_gui.teleop.trial_machine import (
    Transition,
    TrialData,
    TrialEvent,
    TrialMachine,
    TrialState,
    is_deflection_strike_due,
)
from robota_gui.teleop.trial_records import robot_launch_ms

log = logging.getLogger(__name__)


def _utc_now() -> datetime:
    return datetime.now(UTC)


def p99(values: Sequence[float]) -> float | None:
    """The 99th percentile as an observed value (the one at or above the 99 % point), None
    for no values: what the snapshot has always shown."""
    return float(np.percentile(values, 99, method="higher")) if len(values) else None


class TrialController:
    """The state of a human session on the loop thread, and what carries out its decisions."""

    def __init__(
        self,
        slot: RobotSlot,
        inputs: Sequence[InputSource],
        *,
        arbiter: Any = None,
        settings: TeleopSettings | None = None,
        limits: JointLimits | None = None,
        clock: Callable[[], float] = time.monotonic,
        on_trial: Callable[[TrialRecord], None] | None = None,
    ) -> None:
        if not inputs:
            raise ValueError("TeleopLoop needs at least one input source")
        self.settings = settings or TeleopSettings()
        self._slot = slot
        self._inputs = list(inputs)
        self._active = self._inputs[0]
        self._arbiter = arbiter
        self._limits_override = limits
        self._clock = clock
        self._requests: queue.SimpleQueue[tuple[RequestKind, tuple[Any, ...]]] = queue.SimpleQueue()
        self._store = TrialStore(on_trial)
        self._safety = ThreadPoolExecutor(1, thread_name_prefix="teleop-estop")
        # loop-thread state
        self._m = TrialMachine()
        self._message = "Start a session to play."
        self._writer: SessionWriter | None = None
        self._is_practice = False
        self._quota = 0
        self._pending_commit: Future[TrialRecord | None] | None = None
        self._reset_until_s = 0.0
        self._is_home_sent = False
        self._stop_latched = False
        self._stop_reason = ""
        self._last_error = ""
        self._was_motion_allowed = False
        self._gap_since_s: float | None = None  # loop clock when the input was lost
        self._gap_tick = 0  # the tick on which it was seen
        self._message_before_gap = ""
        self._swing_stops: list[SwingStop] = []
        self._sweep_t0_s = clock()
        self._frozen_speed: float | None = None
        self._tick_times: collections.deque[float] = collections.deque(maxlen=400)
        self._lateness_ms: collections.deque[float] = collections.deque(maxlen=2000)
        self._n_ticks = 0
        self._latencies_ms: collections.deque[float] = collections.deque(maxlen=2000)
        self._last_sample: InputSample | None = None
        self._was_connected = False
        self._robot_clock = RobotClock()
        self._snapshot = self._build_snapshot(clock(), None)

    def _on_connection(self, robot: Robot | None, connected: bool, now: float) -> None:
        """The link as seen on this tick: lost (abort a ball in flight), or back by itself."""
        if self._was_connected and not connected:
            self._on_link_lost(robot, now)
        elif connected and not self._was_connected and self._message == LINK_LOST_MESSAGE:
            # The driver reconnected by itself: the words must not keep saying it is lost.
            if self._m.state is TrialState.ARMED:
                self._message = self._armed_message()
            elif self._m.state is TrialState.IDLE:
                self._message = "Start a session to play."
            else:
                self._message = "Robot connected."
        self._was_connected = connected

    def _keep_sensor_outcome(self) -> None:
        """A decided trial under review keeps the sensor's outcome whatever happens next."""
        t = self._m.trial
        if (
            self._m.state == TrialState.OUTCOME
            and t is not None
            and t.outcome is None
            and t.pending
        ):
            t.outcome, t.outcome_source = t.pending, "sensor"

    def _finish_session(self, robot: Robot | None, now: float, why: str, cause: AbortCause) -> None:
        self._keep_sensor_outcome()
        if self._m.is_mid_trial:
            by = AbortedBy.SYSTEM if cause in SYSTEM_END_CAUSES else AbortedBy.OPERATOR
            self._abort(f"aborted: {why}", cause, by, robot, now)
            if self._m.trial is not None and self._m.trial.outcome is not None:
                self._commit(robot, now)
        self._m.trial = None
        self._writer = None
        self._is_practice = False
        self._m.fire(TrialEvent.SESSION_ENDED, now)
        self._message = "Start a session to play."
        if self._arbiter is not None:
            self._arbiter.release(TELEOP_OWNER)

    # ----- safety

    def _send_estop(self) -> None:
        def send() -> None:
            robot = self._slot.robot
            if robot is None:
                return
            try:
                robot.emergency_stop()
            except RobotError as exc:
                log.warning("STOP not confirmed by the robot: %s", exc)
                self._requests.put(
                    (RequestKind.ERROR, (f"STOP not confirmed by the robot: {exc}",))
                )

        with contextlib.suppress(RuntimeError):  # executor shut down: the app is closing
            self._safety.submit(send)

    def _do_reset_stop(self, future: Future[None]) -> None:
        robot = self._slot.robot
        try:
            if robot is not None and robot.is_connected:
                robot.reset_stop()
        except RobotError as exc:
            future.set_exception(exc)
            return
        self._requests.put((RequestKind.RESET_DONE, ()))
        future.set_result(None)

    def _latch(
        self, reason: str, robot: Robot | None, now: float, cause: AbortCause, by: AbortedBy
    ) -> None:
        self._stop_latched = True
        self._stop_reason = reason
        if self._m.is_in_flight:
            self._abort(f"emergency stop: {reason}", cause, by, robot, now)
        else:
            self._keep_sensor_outcome()  # the STOP does not change what already happened
        self._message = f"STOPPED ({reason}). Reset the STOP to continue."

    def _stop_motion_safe(self) -> bool:
        """Send STOP; True when the robot acknowledged it. Tried even when the link looks
        down (a link that reconnects must still hear it); a failure is only logged."""
        robot = self._slot.robot
        if robot is None:
            return False
        try:
            robot.stop_motion()
        except RobotError as exc:
            log.warning("STOP (hold the arm) not acknowledged: %s", exc)
            return False
        return True

    def _is_swinging(self, robot: Robot | None) -> bool:
        t = self._m.trial
        if t is None:
            return False
        st = robot.latest_state() if robot is not None else None
        return is_swinging(
            self._m.state,
            is_strike_sent=t.strike_angles is not None,
            is_swing_stopped=t.is_swing_stopped,
            is_home_sent=self._is_home_sent,
            t_strike_ms=t.t_strike_ms,
            tel_t_robot_ms=st.t_robot_ms if st is not None else None,
            tel_strike_arm=st.strike_arm if st is not None else "",
        )

    def _stop_swing(self, cause: AbortCause, reason: str) -> None:
        """STOP the swing now (retried on every tick until the robot acknowledges it)."""
        t = self._m.trial
        assert t is not None
        if not self._holds_lease():
            return
        first = not self._swing_stops or self._swing_stops[-1].tick_loss_seen != self._gap_tick
        is_stopped = self._stop_motion_safe()
        if first:
            self._swing_stops.append(SwingStop(self._gap_tick, self._n_ticks, cause, reason))
        else:
            last = self._swing_stops[-1]
            self._swing_stops[-1] = replace(last, n_attempts=last.n_attempts + 1)
        t.is_swing_stopped = is_stopped

    # ----- robot events (reader thread -> queue -> here)

    def _on_robot_event(self, ev: RobotEvent, robot: Robot | None, now: float) -> None:
        """Carry out what `robot_events.reconcile` leaves to do about `ev`."""
        self._robot_clock.note(ev)
        t = self._m.trial
        r = reconcile(ev, t, is_in_flight=self._m.is_in_flight, is_stop_latched=self._stop_latched)
        if r.action is RobotAction.LATCH:
            self._latch(r.reason, robot, now, AbortCause.ROBOT_ESTOP, AbortedBy.ROBOT)
        elif r.action is RobotAction.ABORT:
            assert r.cause is not None
            self._abort(r.reason, r.cause, AbortedBy.ROBOT, robot, now)
        elif r.action is RobotAction.LINK_LOST:
            self._on_link_lost(robot, now)
        elif r.action is RobotAction.NOT_STARTED:
            self._on_not_started(r.reason, now)
        elif r.action is RobotAction.RESULT and t is not None:
            self._on_robot_result(t, robot, now)

    def _on_not_started(self, why: str, now: float) -> None:
        """The robot reports that it never ran the trial (refused it): nothing happened, so
        nothing is recorded; the operator is told why and plays on (issue 24)."""
        if not self._m.fire(TrialEvent.NOT_STARTED, now):
            log.warning("the robot says a trial already saved never ran (%s)", why)
            return
        log.info("trial not started by the robot (%s): no row written", why)
        self._m.trial = None
        self._frozen_speed = None
        self._message = f"Not recorded: the robot did not run the trial ({why})."

    def _on_link_lost(self, robot: Robot | None, now: float) -> None:
        if self._m.is_in_flight:
            self._abort(
                "the robot link was lost during the trial",
                AbortCause.LINK_LOST,
                AbortedBy.SYSTEM,
                robot,
                now,
            )
        self._message = LINK_LOST_MESSAGE

    def _on_robot_result(self, t: TrialData, robot: Robot | None, now: float) -> None:
        verdict = judge_result(t)
        if verdict.action is ResultAction.ABORT:
            assert verdict.cause is not None and verdict.by is not None
            self._abort(verdict.reason, verdict.cause, verdict.by, robot, now)
        elif verdict.action is ResultAction.BALL_PASSED:
            self._on_ball_passed(t, robot, now)
        else:
            self._decide(t, verdict.out, robot, now, t.t_done_ms)

    def _decide(
        self, t: TrialData, out: str, robot: Robot | None, now: float, t_robot_ms: float | None
    ) -> None:
        """The outcome is known to the robot: the sensor's, under review, or the operator's."""
        identity = robot.identity if robot is not None else None
        self._m.fire(TrialEvent.DECIDED, now, t_robot_ms)
        late = "Struck after the ball passed. " if t.is_ball_passed else ""
        # A sensor that could not tell (`out=unknown`) leaves the call to the operator too.
        is_sensed = out in ("hit", "miss")
        if (
            identity is not None
            and identity.has_hit_sensor
            and self.settings.use_hit_sensor
            and is_sensed
        ):
            t.pending = out
            if self.settings.review_ms <= 0:
                t.outcome, t.outcome_source = out, "sensor"
                self._commit(robot, now)
            else:
                t.review_until_s = now + self.settings.review_ms / 1000.0
                self._message = (
                    f"{late}The sensor says {out.upper()}. Saving soon; override if wrong."
                )
        else:
            t.is_label_needed = True
            has_sensor = identity is not None and identity.has_hit_sensor
            why = "The sensor could not tell" if has_sensor and not is_sensed else "No hit sensor"
            self._message = f"{late}{why}: label the trial Hit (H) or Miss (M)."

    def _on_ball_passed(self, t: TrialData, robot: Robot | None, now: float) -> None:
        """The robot decided the ball passed with no strike of its own. Striking too late is a
        failed demonstration with a long ΔT (the paper, section II-B), not a fault: the trial
        stays open for a late strike until ΔT reaches the robot's `delay_max_ms`."""
        t.is_ball_passed = True
        t.t_passed_ms = t.t_done_ms
        if robot_launch_ms(t) is None:
            # No robot-clock launch time: a late strike's ΔT could not be measured honestly.
            self._abort(NO_STRIKE_REASON, AbortCause.NO_STRIKE, AbortedBy.SYSTEM, robot, now)
            return
        if self._m.state == TrialState.LAUNCHED:
            self._message = "Ball passed – strike to finish the trial."
        else:
            # The STRIKE reached the robot just after it had decided: a late strike too.
            self._message = "Striking after the ball passed..."

    def _late_window_left_ms(self, t: TrialData, robot: Robot | None, now: float) -> float:
        return late_window_left_ms(
            self._limits(robot).delay_max_ms,
            t_launch_robot_ms=robot_launch_ms(t),
            robot_now_ms=self._robot_clock.now_ms(
                robot.latest_state() if robot is not None else None, time.monotonic()
            ),
            since_launch_host_ms=(now - t.t_launch_host_s) * 1000.0,
        )

    def _judge_time(self, t: TrialData, robot: Robot | None, now: float) -> None:
        """Feed the clocks to the safety policy's `judge_time` and carry out its verdict."""
        st = robot.latest_state() if robot is not None else None
        has_swung = (
            st is not None
            and t.t_strike_ms is not None
            and st.t_robot_ms > t.t_strike_ms
            and st.strike_arm != "striking"
        )
        is_late = self._m.state == TrialState.LAUNCHED and t.is_ball_passed
        verdict = judge_time(
            self._m.state,
            is_ball_passed=t.is_ball_passed,
            is_launch_unknown=t.is_launch_unconfirmed and robot_launch_ms(t) is None,
            t_launch_robot_ms=robot_launch_ms(t),
            t_strike_robot_ms=t.t_strike_ms,
            late_left_ms=self._late_window_left_ms(t, robot, now) if is_late else 0.0,
            since_launch_ms=(now - t.t_launch_host_s) * 1000.0,
            since_strike_ms=(now - (t.t_strike_host_s or now)) * 1000.0,
            since_strike_report_ms=(
                time.monotonic() - (t.t_strike_event_host_s or time.monotonic())
            )
            * 1000.0,
            has_swung=has_swung,
            result_timeout_ms=self.settings.result_timeout_ms,
            delay_max_ms=self._limits(robot).delay_max_ms,
        )
        if verdict is None:
            return
        if verdict.action is TimeAction.ABORT:
            assert verdict.cause is not None
            self._abort(verdict.reason, verdict.cause, AbortedBy.SYSTEM, robot, now)
            return
        # A late strike's swing is over: the robot's word on the ball stands (no contact:
        # "miss"; "unknown" without a hit sensor, so the operator labels).
        result = t.robot_result or {}
        out = str(result.get("outcome", result.get("out", "miss")))
        self._decide(t, out, robot, now, st.t_robot_ms if has_swung and st else None)

    # ----- carrying out the machine's decisions

    def _trigger(self) -> str:
        mode = self.settings.strike_trigger
        if mode == "auto":
            return str(getattr(self._active, "preferred_trigger", StrikeTrigger.DEFLECTION))
        return mode

    def _speed_now(self, sample: InputSample, now: float) -> float:
        if self.settings.speed_mode == "sweep":
            if self._frozen_speed is not None:
                return self._frozen_speed
            phase = ((now - self._sweep_t0_s) / self.settings.sweep_period_s) % 1.0
            return 1.0 - abs(1.0 - 2.0 * phase)
        return sample.speed

    def _limits(self, robot: Robot | None) -> JointLimits:
        if self._limits_override is not None:
            return self._limits_override
        identity = robot.identity if robot is not None else None
        return identity.limits if identity is not None else JointLimits()

    def _holds_lease(self) -> bool:
        return self._arbiter is None or self._arbiter.owner == TELEOP_OWNER

    def _armed_message(self) -> str:
        if self._stop_latched:
            return f"STOPPED ({self._stop_reason}). Reset the STOP to continue."
        # How to strike is the window's to say, in the words of the device in hand (it names
        # the key); saying it here too made the panel repeat itself and overflow.
        return "Set the speed and press launch."

    def _try_launch(
        self, ev: InputEvent, sample: InputSample, robot: Robot | None, now: float
    ) -> None:
        why = ""
        if self._stop_latched:
            why = "The STOP is latched: reset it first."
        elif robot is None or not robot.is_connected:
            why = "The robot is not connected."
        elif not self._holds_lease():
            why = f"The robot is being driven by {self._arbiter.owner}."
        elif not sample.is_motion_allowed:
            why = f"Input not ready: {sample.reason}."
        elif (
            self._trigger() == StrikeTrigger.DEFLECTION
            and deflection(sample.arm_x, sample.arm_y) >= self.settings.strike_threshold
        ):
            why = "Centre the stick, then launch."
        else:
            st = robot.latest_state()
            if st is not None and (st.trial_active or st.launch_arm != "idle"):
                why = "The robot is still busy with the last ball."
        if why:
            self._message = why
            return
        if self.settings.speed_mode == "sweep":
            speed = self._speed_now(sample, now)
        else:
            value = ev.data.get("speed") if ev.source == sample.source else None
            speed = float(value) if isinstance(value, int | float) else sample.speed
        trial = TrialData(
            started_at=_utc_now(),
            t_launch_host_s=now,
            speed_sent=speed,
            transitions=[Transition(TrialState.ARMED, now)],
            input_name=sample.source,
            trigger=self._trigger(),
        )
        self._m.begin(trial)
        # Input-to-command latency: until the command is issued (the link's own round trip is
        # shown separately as RTT).
        t_issued = time.monotonic()
        try:
            assert robot is not None
            trial.speed_sent = robot.launch(speed)
        except RobotError as exc:
            if exc.refusal or exc.code != "no_reply":
                # Refused (by the robot, or here while its e-stop is latched) or never sent:
                # nothing was launched, so there is no trial to record.
                self._m.trial = None
                refused = f" ({exc.refusal})" if exc.refusal else ""
                self._message = f"Not launched{refused}, nothing recorded: {exc.message}"
                return
            # Sent but never answered: the ball may be in flight, so the trial goes on and is
            # recorded (with no speed unless the robot reports the launch after all).
            trial.is_launch_unconfirmed = True
            trial.speed_sent = round(speed, 3)
            self._m.fire(TrialEvent.LAUNCH_SENT, now)
            self._message = "The robot did not answer the launch: the ball may be in flight."
            return
        self._latencies_ms.append((t_issued - ev.t_s) * 1000.0)
        self._frozen_speed = speed if self.settings.speed_mode == "sweep" else None
        self._m.fire(TrialEvent.LAUNCH_SENT, now)
        self._message = "Ball launched: strike!"

    def _strike(self, sample: InputSample, robot: Robot | None, now: float) -> None:
        t = self._m.trial
        if t is None or robot is None:
            return
        aim = stick_to_angles(sample.arm_x, sample.arm_y, self._limits(robot))
        t_issued = time.monotonic()
        try:
            sent = robot.start_strike(*aim)
        except RobotError as exc:
            self._abort(
                f"strike refused: {exc.message}",
                AbortCause.STRIKE_REFUSED,
                AbortedBy.ROBOT,
                robot,
                now,
            )
            return
        self._latencies_ms.append((t_issued - sample.t_s) * 1000.0)
        t.strike_angles = sent
        t.t_strike_host_s = now
        self._m.fire(TrialEvent.STRIKE_SENT, now)
        self._message = "Striking after the ball passed..." if t.is_ball_passed else "Striking..."

    def _advance(self, sample: InputSample, robot: Robot | None, now: float) -> None:
        m = self._m
        state, t = m.state, m.trial
        if state == TrialState.LAUNCHED and t is not None and t.outcome is None:
            if (
                self._trigger() == StrikeTrigger.DEFLECTION
                and sample.is_motion_allowed
                and is_deflection_strike_due(
                    t,
                    deflection(sample.arm_x, sample.arm_y),
                    threshold=self.settings.strike_threshold,
                    settle_ms=self.settings.settle_ms,
                    now_s=now,
                )
            ):
                self._strike(sample, robot, now)
            if m.state == TrialState.LAUNCHED:
                self._judge_time(t, robot, now)
        elif state == TrialState.STRIKING and t is not None and t.outcome is None:
            self._judge_time(t, robot, now)
        elif state == TrialState.OUTCOME and t is not None and t.outcome is None:
            if (
                t.pending is not None
                and not t.is_review_held
                and t.review_until_s is not None
                and now >= t.review_until_s
            ):
                t.outcome, t.outcome_source = t.pending, "sensor"
                self._commit(robot, now)
        elif state == TrialState.RESET:
            self._advance_reset(robot, now)
        if t is not None and t.outcome is not None and m.is_mid_trial:
            self._commit(robot, now)

    def _advance_reset(self, robot: Robot | None, now: float) -> None:
        commit = self._pending_commit
        saved = commit is None or commit.done()
        st = robot.latest_state() if robot is not None else None
        robot_ready = (
            st is not None
            and not st.trial_active
            and st.launch_arm == "idle"
            and st.strike_arm != "striking"
        )
        if (
            not self._is_home_sent
            and self.settings.home_after_trial
            and st is not None
            and st.strike_arm != "striking"
            and self._holds_lease()
            and not self._stop_latched
            and robot is not None
            and robot.is_connected
        ):
            self._is_home_sent = True
            with contextlib.suppress(RobotError):
                robot.home()
        timed_out = now >= self._reset_until_s
        is_unreachable = robot is None or not robot.is_connected or st is None
        if saved and (robot_ready or timed_out or is_unreachable):
            if commit is not None and commit.exception() is not None:
                self._last_error = str(commit.exception())
                log.error("saving a trial failed: %s", self._last_error)
                self._finish_session(robot, now, "saving failed", AbortCause.APP_CLOSED)
                self._message = f"Saving failed: {self._last_error}. Session paused."
                return
            self._pending_commit = None
            self._m.trial = None
            if self._store.n_valid() >= self._quota:
                done = self._store.n_valid()
                self._finish_session(robot, now, "quota reached", AbortCause.SESSION_ENDED)
                self._message = f"Session complete: {done} trials. Well played!"
            else:
                self._m.fire(TrialEvent.READY, now)
                self._message = self._armed_message()

    def _abort(
        self,
        reason: str,
        cause: AbortCause,
        by: AbortedBy,
        robot: Robot | None,
        now: float,
    ) -> None:
        t = self._m.trial
        if t is None or t.outcome is not None:
            return
        if self._holds_lease() and not t.is_swing_stopped:
            self._stop_motion_safe()
        self._m.abort(cause, by, reason, now)
        self._message = f"Trial aborted: {reason}"

    # ----- saving

    def _commit(self, robot: Robot | None, now: float) -> None:
        t = self._m.trial
        if t is None or t.outcome is None or self._m.state != TrialState.OUTCOME:
            return
        values, samples = commit_payload(
            t,
            ended_at=_utc_now(),
            aim=stick_to_angles(*self._last_arm(), self._limits(robot)),
            speed_mode=self.settings.speed_mode,
            is_practice=self._is_practice,
        )
        writer = self._writer
        self._m.fire(TrialEvent.SAVED, now)
        self._reset_until_s = now + self.settings.reset_timeout_ms / 1000.0
        self._is_home_sent = False
        self._frozen_speed = None
        if t.outcome != "aborted":
            self._message = f"{t.outcome.upper()}! Saving..."
        self._pending_commit = self._store.submit(writer, values, samples)

    def _last_arm(self) -> tuple[float, float]:
        s = self._last_sample
        return (s.arm_x, s.arm_y) if s is not None else (0.0, 0.0)

    # ----- the snapshot

    def _build_snapshot(self, now: float, robot: Robot | None) -> TeleopSnapshot:
        sample = self._last_sample
        t = self._m.trial
        state = self._m.state
        limits = self._limits(robot)
        arm_x, arm_y = (sample.arm_x, sample.arm_y) if sample else (0.0, 0.0)
        aim = stick_to_angles(arm_x, arm_y, limits)
        countdown = None
        if t is not None and state == TrialState.OUTCOME and t.review_until_s is not None:
            countdown = None if t.is_review_held else max(t.review_until_s - now, 0.0)
        elif t is not None and state == TrialState.LAUNCHED and t.is_ball_passed:
            countdown = max(self._late_window_left_ms(t, robot, now) / 1000.0, 0.0)
        elif t is not None and state == TrialState.LAUNCHED:
            countdown = max(self.settings.result_timeout_ms / 1000.0 - (now - t.t_launch_host_s), 0)
        identity = robot.identity if robot is not None else None
        ticks = self._tick_times
        hz = (
            (len(ticks) - 1) / (ticks[-1] - ticks[0])
            if len(ticks) > 2 and ticks[-1] > ticks[0]
            else 0.0
        )
        writer = self._writer
        gap = self._gap_since_s
        gap_ms = (now - gap) * 1000.0 if gap is not None else 0.0
        return TeleopSnapshot(
            t_s=now,
            state=state,
            message=self._message,
            speed=self._speed_now(sample, now) if sample else 0.5,
            arm_x=arm_x,
            arm_y=arm_y,
            aim_theta1_deg=aim[0],
            aim_theta2_deg=aim[1],
            input_name=self._active.name,
            input_state=self._active.state,
            is_input_ok=bool(sample and sample.is_motion_allowed),
            input_reason=sample.reason if sample else "not polled yet",
            input_age_ms=(time.monotonic() - sample.t_s) * 1000.0 if sample else math.inf,
            robot_state=robot.latest_state() if robot is not None else None,
            is_robot_connected=bool(robot is not None and robot.is_connected),
            has_hit_sensor=bool(identity and identity.has_hit_sensor),
            is_stop_latched=self._stop_latched,
            stop_reason=self._stop_reason,
            strike_trigger=self._trigger(),
            countdown_s=countdown,
            pending_outcome=t.pending if t is not None and t.outcome is None else None,
            is_label_needed=bool(t is not None and t.is_label_needed and t.outcome is None),
            session_id=writer.session_id if writer is not None else None,
            is_practice=self._is_practice,
            quota=self._quota,
            n_valid=self._store.n_valid(),
            trials=self._store.trials(),
            loop_hz=hz,
            command_latency_p99_ms=p99(self._latencies_ms),
            last_error=self._last_error,
            owner=self._arbiter.owner if self._arbiter is not None else None,
            transitions=tuple(t.transitions) if t is not None else (),
            since_launch_s=(now - t.t_launch_host_s) if t is not None else None,
            is_ball_passed=bool(t is not None and t.is_ball_passed and t.outcome is None),
            loop_jitter_p99_ms=p99(self._lateness_ms),
            input_gap_ms=gap_ms,
            is_arm_held=self._gap_since_s is not None,
            n_swing_stops=len(self._swing_stops),
        )
