"""The input side of the human-session loop: the active source's sample and every source's
events (launch, STOP, labels, an unplugged pad), carried out on the loop thread.

`judge_input` (safety_policy) decides what a gap in the input means on each tick; this layer
feeds it the gap's age and the swing, carries out its verdict (hold the arm, stop the swing,
abort), and keeps the trial's input and telemetry samples. `TeleopLoop.step` calls
`_on_input_event` for each event, then `_on_input` with the tick's sample.
"""

from __future__ import annotations

import time

from robota_gui.inputs.interface import InputEvent, InputSample, InputSource, StrikeTrigger
from robota_gui.robot.interface import Robot
from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop.safety_policy import (
    InputVerdict,
    feeder_stall_ms,
    input_abort_reason,
    judge_input,
    stall_abort_reason,
)
from robota_gui.teleop.stick_mapping import stick_to_angles
from robota_gui.teleop.trial_controller import TrialController
from robota_gui.teleop.trial_machine import TrialState


class InputHandlers(TrialController):
    """What the input's samples and events do to the session."""

    def _on_input_event(
        self,
        ev: InputEvent,
        source: InputSource,
        sample: InputSample,
        robot: Robot | None,
        now: float,
    ) -> None:
        state = self._m.state
        if ev.kind == "stop":
            self._send_estop()
            self._latch(
                f"STOP pressed on the {ev.source or 'input'}",
                robot,
                now,
                AbortCause.STOP_PRESSED,
                AbortedBy.OPERATOR,
            )
        elif ev.kind == "launch":
            if not sample.is_motion_allowed:
                # The press itself is fresh input: a sample read just before it may be stale.
                sample = self._active.latest()
            if state == TrialState.ARMED:
                self._try_launch(ev, sample, robot, now)
            elif state == TrialState.LAUNCHED and self._trigger() == StrikeTrigger.BUTTON:
                if sample.is_motion_allowed:
                    self._strike(sample, robot, now)
                else:
                    self._message = f"Input not ready: {sample.reason}. Holding the arm."
        elif ev.kind in ("label_hit", "label_miss"):
            outcome = "hit" if ev.kind == "label_hit" else "miss"
            self._on_label(outcome, "", f"operator ({ev.source or 'input'})", now=now)
        elif (
            ev.kind == "device_removed"
            and ev.data.get("was_active")
            and source is self._active
            and self._is_swinging(robot)
        ):
            # The pad that steers is gone mid-swing: stop on this tick, without waiting for
            # the sample that says so.
            if self._gap_since_s is None:
                self._gap_since_s, self._gap_tick = now, self._n_ticks
                self._message_before_gap = self._message
            reason = f"the joystick was unplugged ({ev.data.get('name', '')}) during the swing"
            self._stop_swing(AbortCause.INPUT_UNPLUGGED, reason)
            self._abort(reason, AbortCause.INPUT_UNPLUGGED, AbortedBy.SYSTEM, robot, now)

    def _on_input(self, sample: InputSample, robot: Robot | None, now: float) -> None:
        allowed = sample.is_motion_allowed
        m = self._m
        t = m.trial
        if not allowed and self._gap_since_s is None:
            self._gap_since_s, self._gap_tick = now, self._n_ticks
            self._message_before_gap = self._message
        gap_ms = (now - self._gap_since_s) * 1000.0 if self._gap_since_s is not None else 0.0
        # A heartbeat source gone silent: the process feeding it (the window) stalled.
        stall_ms = feeder_stall_ms(
            has_heartbeat=callable(getattr(self._active, "heartbeat", None)),
            is_input_ok=allowed,
            input_age_ms=(time.monotonic() - sample.t_s) * 1000.0,
        )
        if t is not None and m.is_mid_trial:
            t.input_gap_ms_max = max(t.input_gap_ms_max, gap_ms)
            if stall_ms is not None:
                t.window_stall_ms_max = max(t.window_stall_ms_max, stall_ms)
        is_stall = stall_ms is not None and stall_ms <= self.settings.stall_allowance_ms
        is_swinging = self._is_swinging(robot)
        passed = t is not None and t.is_ball_passed
        verdict = judge_input(
            is_input_ok=allowed,
            gap_ms=gap_ms,
            abort_after_ms=self.settings.input_loss_abort_ms,
            is_swinging=is_swinging,
            is_in_flight=m.is_in_flight,
            is_ball_passed=passed,
            is_stall=is_stall,
        )
        allowance_ms = self.settings.stall_allowance_ms
        if verdict is InputVerdict.STOP_SWING:
            if stall_ms is not None:
                cause = AbortCause.WINDOW_STALLED
                reason = stall_abort_reason(
                    stall_ms, allowance_ms=allowance_ms, passed=passed, swing=True
                )
                self._stop_swing(cause, reason)
            else:
                cause = AbortCause.INPUT_LOST_IN_SWING
                self._stop_swing(cause, f"input lost: {sample.reason}")
                reason = f"input lost: {sample.reason} (the swing was stopped)"
            self._abort(reason, cause, AbortedBy.SYSTEM, robot, now)
        elif verdict is InputVerdict.ABORT:
            if stall_ms is not None:
                cause = AbortCause.WINDOW_STALLED
                reason = stall_abort_reason(
                    stall_ms, allowance_ms=allowance_ms, passed=passed, swing=False
                )
            else:
                cause = AbortCause.INPUT_LOST
                reason = input_abort_reason(
                    sample.reason,
                    gap_ms=gap_ms,
                    abort_after_ms=self.settings.input_loss_abort_ms,
                    passed=passed,
                )
            self._abort(reason, cause, AbortedBy.SYSTEM, robot, now)
        elif verdict is InputVerdict.HOLD and self._was_motion_allowed:
            # The gap begins: hold the arm at once, whatever the state; but a stall of the
            # window leaves a swing alone (the swing's aim was fixed when it was sent).
            if self._holds_lease() and not (is_stall and is_swinging):
                self._stop_motion_safe()
            if m.is_in_flight and is_stall:
                self._message = f"The window is busy ({sample.reason}). Play on when it returns."
            elif m.is_in_flight:
                self._message = f"Input lost: {sample.reason}. Holding; play on when it returns."
        elif verdict is InputVerdict.PLAY and self._gap_since_s is not None:
            self._gap_since_s = None
            if m.is_in_flight:
                self._message = self._message_before_gap or self._message
        self._was_motion_allowed = allowed
        if t is not None and m.state in (TrialState.LAUNCHED, TrialState.STRIKING):
            s = t.samples
            s["input_t_s"].append(sample.t_s)
            s["input_arm_x"].append(sample.arm_x)
            s["input_arm_y"].append(sample.arm_y)
            aim = stick_to_angles(sample.arm_x, sample.arm_y, self._limits(robot))
            s["aim_theta1_deg"].append(aim[0])
            s["aim_theta2_deg"].append(aim[1])
            st = robot.latest_state() if robot is not None else None
            if st is not None and st.t_robot_ms != t.last_tel_ms:
                t.last_tel_ms = st.t_robot_ms
                s["tel_t_robot_ms"].append(st.t_robot_ms)
                s["tel_t_host_s"].append(st.t_host_s)
                s["tel_theta1_deg"].append(st.theta1_deg)
                s["tel_theta2_deg"].append(st.theta2_deg)

    def _on_label(self, outcome: str, reason: str, source: str, *, now: float) -> None:
        t = self._m.trial
        if self._m.state != TrialState.OUTCOME or t is None or t.outcome is not None:
            return
        robot = self._slot.robot
        if t.is_label_needed:
            t.outcome, t.outcome_source, t.reason = outcome, "operator", reason
        elif t.pending is not None:
            if outcome == t.pending:
                t.outcome, t.outcome_source = outcome, "sensor"
            else:
                t.outcome, t.outcome_source = outcome, "operator"
                t.reason = reason.strip() or f"operator override of the sensor by {source}"
        else:
            return
        self._commit(robot, now)
