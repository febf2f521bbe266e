"""`TeleopLoop`: the control-loop thread of a human session (no Qt here).

A trial as "Learning from Failed Demonstrations in Unreliable Systems" (section I-A) describes
it: the volunteer picks a launch speed on the colour bar and presses the switch; the right arm
hits the catapult; the stick then starts the left arm's constant-speed swing towards the angles
it points at. ΔT (launch to strike onset) is measured on the robot clock. The states and their
transitions are data in `trial_machine`; the row a trial becomes is `trial_records`' job. This
module is the thread: it polls the input at `control_hz`, drains robot events and requests
(dispatched by `RequestKind`), feeds them to the machine, carries out what it decides (it owns
every robot motion command of a human session, holding the `ControlArbiter` lease), and
publishes an immutable `TeleopSnapshot` the GUI pulls on a timer. Nothing here blocks the
caller on robot I/O except `run_trials`.

Input loss (docs/data-format.md, "Input loss"): a gap in input (stale samples, an unplugged
pad, a busy window) holds the arm and play resumes when the input returns; a ball in flight
is given up only when the gap outlasts `input_loss_abort_ms` or the ball passed during it;
a swing in progress is stopped on the control tick the loss is seen. Every abort names its
cause (`AbortCause`) and who decided it (`AbortedBy`).

A volunteer who strikes too late made a failed demonstration with a long ΔT (section II-B,
Fig 4), not a fault: once the robot says the ball passed unstruck, the trial stays in "launched"
for a late strike until ΔT reaches the robot's `delay_max_ms`, and such a strike is a miss.
"""

from __future__ import annotations

import collections
import contextlib
import enum
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from datetime import UTC, datetime
from typing import Any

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
    InputVerdict,
    TimeAction,
    input_abort_reason,
    is_swinging,
    judge_input,
    judge_time,
    late_window_left_ms,
)
from robota_gui.teleop.stick_mapping import deflection, stick_to_angles
from robota_gui.teleop.teleop_types import (
    END_CAUSES,
    LINK_LOST_MESSAGE,
    NO_STRIKE_REASON,
    STATES,
    SYSTEM_END_CAUSES,
    TELEOP_OWNER,
    FixedRobot,
    RobotSlot,
    SessionEndCause,
    SwingStop,
    TeleopSettings,
    TeleopSnapshot,
)
from robota_gui.teleop.trial_commit import TrialStore, commit_payload
from robota_gui.teleop.trial_machine import Transition as Transition
from robota_gui.teleop.trial_machine import (
    TrialData,
    TrialEvent,
    TrialMachine,
    TrialState,
    is_deflection_strike_due,
)
from robota_gui.teleop.trial_records import robot_launch_ms

__all__ = [
    "LINK_LOST_MESSAGE",
    "NO_STRIKE_REASON",
    "STATES",
    "TELEOP_OWNER",
    "FixedRobot",
    "RequestKind",
    "RobotSlot",
    "SessionEndCause",
    "SwingStop",
    "TeleopLoop",
    "TeleopSettings",
    "TeleopSnapshot",
    "Transition",
]

log = logging.getLogger(__name__)


class RequestKind(enum.StrEnum):
    """What another thread asks of the loop (queued, carried out on the loop thread)."""

    START_SESSION = "start_session"
    END_SESSION = "end_session"
    LABEL = "label"
    HOLD_REVIEW = "hold_review"
    ACCEPT = "accept"
    DISCARD = "discard"
    ESTOP = "estop"
    RESET_STOP = "reset_stop"
    RESET_DONE = "reset_done"
    SET_INPUT = "set_input"
    SETTINGS = "settings"
    ERROR = "error"
    SHUTDOWN = "shutdown"


def _utc_now() -> datetime:
    return datetime.now(UTC)


def _p99(values: Sequence[float]) -> float | None:
    ordered = sorted(values)
    return ordered[min(int(0.99 * len(ordered)), len(ordered) - 1)] if ordered else None


class TeleopLoop:
    """The human-session controller. Thread-safe facade; the state lives on the loop thread.

    Headless use (a simulated volunteer)::

        loop = TeleopLoop(FixedRobot(robot), [ScriptedInput(policy)], arbiter=arbiter)
        loop.start()
        loop.start_session(writer, quota=20)
        records = loop.run_trials(20, timeout_s=60)
        loop.end_session(); loop.stop()

    `inputs`: the sources polled; the first is active (`set_active_input` changes it). Events
    (launch, stop, hit/miss labels) are taken from every source, so an operator can label on
    the keyboard while the volunteer holds the pad; motion comes from the active one only.
    `on_trial` is called on the storage thread with each committed `TrialRecord`.
    """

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
        self._handlers: dict[RequestKind, Callable[..., None]] = {
            RequestKind.START_SESSION: self._on_start_session,
            RequestKind.END_SESSION: self._on_end_session,
            RequestKind.LABEL: self._on_label_request,
            RequestKind.HOLD_REVIEW: self._on_hold_review,
            RequestKind.ACCEPT: self._on_accept,
            RequestKind.DISCARD: self._on_discard,
            RequestKind.ESTOP: self._on_estop_request,
            RequestKind.RESET_STOP: self._on_reset_stop,
            RequestKind.RESET_DONE: self._on_reset_done,
            RequestKind.SET_INPUT: self._on_set_input,
            RequestKind.SETTINGS: self._on_settings,
            RequestKind.ERROR: self._on_error,
            RequestKind.SHUTDOWN: self._on_shutdown,
        }
        self._robot_events: collections.deque[RobotEvent] = collections.deque(maxlen=10_000)
        self._unsubscribe = slot.subscribe(self._robot_events.append)
        self._thread: threading.Thread | None = None
        self._stop_flag = threading.Event()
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

    # ----- lifecycle ----------------------------------------------------------------------------

    def start(self) -> None:
        """Run the control loop on its own thread (idempotent)."""
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop_flag.clear()
        self._thread = threading.Thread(target=self._run, name="teleop-loop", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the loop thread (a trial in progress is aborted and saved first)."""
        thread = self._thread
        if thread is not None:
            self._requests.put((RequestKind.SHUTDOWN, ()))
            self._stop_flag.set()
            if thread is not threading.current_thread():
                thread.join(timeout=5.0)
        self._thread = None
        with contextlib.suppress(Exception):
            self._unsubscribe()
        self._store.shutdown()
        self._safety.shutdown(wait=True)

    @property
    def is_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def n_ticks(self) -> int:
        """Control ticks run so far (for rate measurements)."""
        return self._n_ticks

    # ----- requests (any thread) ------------------------------------------------------------------

    def snapshot(self) -> TeleopSnapshot:
        """The latest published state (never blocks)."""
        return self._snapshot

    def start_session(
        self,
        writer: SessionWriter | None,
        quota: int = 20,
        previous: Sequence[TrialRecord] = (),
    ) -> None:
        """Arm trials for `writer`'s session (None: practice, nothing saved). `previous` are the
        rows already in a resumed session. Raises RobotError("busy") when another controller
        holds the robot, ValueError for a bad quota."""
        if quota < 1:
            raise ValueError("the trial quota must be at least 1")
        if self._arbiter is not None:
            self._arbiter.acquire(TELEOP_OWNER)
        self._requests.put((RequestKind.START_SESSION, (writer, int(quota), tuple(previous))))

    def end_session(
        self,
        timeout_s: float = 5.0,
        *,
        wait: bool = True,
        cause: SessionEndCause = SessionEndCause.OPERATOR,
    ) -> threading.Event:
        """End the session: a trial in progress is aborted (with `cause` as its reason) and
        saved. Waits for the saving unless `wait` is False; the returned event is set once it
        is done."""
        done = threading.Event()
        self._requests.put((RequestKind.END_SESSION, (done, cause)))
        if not self.is_running:
            self.step()
        if wait:
            done.wait(timeout_s)
        return done

    def label(self, outcome: str, reason: str = "") -> None:
        """The operator's Hit/Miss for the trial under review (with a reason when it overrides
        the sensor)."""
        if outcome not in ("hit", "miss"):
            raise ValueError("label must be hit or miss")
        self._requests.put((RequestKind.LABEL, (outcome, reason, "operator")))

    def hold_review(self) -> None:
        """Pause the review countdown (the operator is typing an override reason)."""
        self._requests.put((RequestKind.HOLD_REVIEW, ()))

    def accept_outcome(self) -> None:
        """Save the sensor outcome under review now."""
        self._requests.put((RequestKind.ACCEPT, ()))

    def discard(self, trial_index: int, reason: str) -> Future[None]:
        """Flag a committed trial as discarded (appended, never rewritten)."""
        future: Future[None] = Future()
        self._requests.put((RequestKind.DISCARD, (trial_index, reason, future)))
        return future

    def emergency_stop(self, reason: str = "STOP pressed") -> None:
        """Latch the STOP: the robot's emergency stop is sent at once (own thread), a trial in
        progress ends aborted, nothing moves until `reset_stop`."""
        self._send_estop()
        self._requests.put((RequestKind.ESTOP, (reason,)))

    def reset_stop(self) -> Future[None]:
        """Release the latched STOP (sends RESET); the future fails with RobotError."""
        future: Future[None] = Future()
        self._requests.put((RequestKind.RESET_STOP, (future,)))
        return future

    def set_active_input(self, source: InputSource) -> None:
        """Take motion from `source` (added to the polled sources if new)."""
        self._requests.put((RequestKind.SET_INPUT, (source,)))

    @property
    def active_input(self) -> InputSource:
        """The source motion comes from now."""
        return self._active

    @property
    def inputs(self) -> tuple[InputSource, ...]:
        return tuple(self._inputs)

    def set_settings(self, settings: TeleopSettings) -> None:
        self._requests.put((RequestKind.SETTINGS, (settings,)))

    def run_trials(self, n: int, timeout_s: float = 60.0) -> list[TrialRecord]:
        """Block until `n` more trials are committed (or the session ends, or the timeout);
        returns those records. For headless runs; never call it from the GUI thread."""
        start = self._store.n_committed
        deadline = time.monotonic() + timeout_s
        while not self._store.wait_committed(start + n, 0.02):
            snap = self.snapshot()
            if time.monotonic() > deadline or (
                not snap.is_session_active and self._pending_commit is None
            ):
                break
            if not self.is_running:
                self.step()
        return self._store.committed_records(start, n)

    def swing_stops(self) -> list[SwingStop]:
        """Every swing stopped because the input was lost, oldest first (tests, benchmarks)."""
        return list(self._swing_stops)

    # ----- the loop thread ------------------------------------------------------------------------

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop_flag.is_set():
            # How late this tick starts against its schedule: the loop's jitter.
            self._lateness_ms.append(max(time.monotonic() - next_t, 0.0) * 1000.0)
            try:
                self.step()
            except Exception as exc:  # the loop must survive anything and say what happened
                log.exception("teleop control loop error")
                self._last_error = f"control loop error: {exc!r}"
                self._stop_motion_safe()
            next_t += 1.0 / self.settings.control_hz
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_t = time.monotonic()  # fell far behind (a blocked command): do not burst
        self._shutdown()

    def step(self) -> TeleopSnapshot:
        """One control tick: requests, robot events, input, state machine, snapshot."""
        now = self._clock()
        self._n_ticks += 1
        self._tick_times.append(time.monotonic())
        robot = self._slot.robot
        connected = robot is not None and robot.is_connected
        while True:
            try:
                kind, args = self._requests.get_nowait()
            except queue.Empty:
                break
            self._handle_request(kind, args, robot, now)
        while self._robot_events:
            self._on_robot_event(self._robot_events.popleft(), robot, now)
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
        sample = self._active.latest()
        self._last_sample = sample
        events: list[tuple[InputSource, InputEvent]] = []
        for source in self._inputs:
            events.extend((source, event) for event in source.drain_events())
        for source, event in events:
            self._on_input_event(event, source, sample, robot, now)
        self._on_input(sample, robot, now)
        self._advance(sample, robot, now)
        self._snapshot = self._build_snapshot(now, robot)
        return self._snapshot

    # ----- requests (dispatched by kind)

    def _handle_request(
        self, kind: RequestKind, args: tuple[Any, ...], robot: Robot | None, now: float
    ) -> None:
        self._handlers[kind](robot, now, *args)

    def _on_start_session(
        self, robot: Robot | None, now: float, writer, quota: int, previous
    ) -> None:
        if self._m.state != TrialState.IDLE or self._writer is not None or self._is_practice:
            self._finish_session(robot, now, "a new session was started", AbortCause.SESSION_ENDED)
        if self._arbiter is not None:
            # Again here: an end_session queued before this request released the lease.
            try:
                self._arbiter.acquire(TELEOP_OWNER)
            except RobotError as exc:
                self._message = exc.message
                self._last_error = exc.message
                return
        self._writer = writer
        self._is_practice = writer is None
        self._quota = quota
        self._store.begin_session(previous)
        self._last_error = ""
        self._m.fire(TrialEvent.SESSION_STARTED, now)
        self._message = self._armed_message()

    def _on_end_session(
        self, robot: Robot | None, now: float, done: threading.Event, cause: SessionEndCause
    ) -> None:
        self._finish_session(robot, now, str(cause), END_CAUSES[SessionEndCause(cause)])
        pending = self._pending_commit
        if pending is not None:
            pending.add_done_callback(lambda _f: done.set())
        else:
            done.set()

    def _on_label_request(
        self, robot: Robot | None, now: float, outcome: str, reason: str, source: str
    ) -> None:
        self._on_label(outcome, reason, source, now=now)

    def _on_hold_review(self, robot: Robot | None, now: float) -> None:
        t = self._m.trial
        if t is not None and t.pending is not None:
            t.is_review_held = True

    def _on_accept(self, robot: Robot | None, now: float) -> None:
        t = self._m.trial
        if self._m.state == TrialState.OUTCOME and t is not None and t.pending is not None:
            t.outcome, t.outcome_source = t.pending, "sensor"
            self._commit(robot, now)

    def _on_discard(
        self, robot: Robot | None, now: float, index: int, reason: str, future: Future[None]
    ) -> None:
        self._store.discard(self._writer, index, reason, future)

    def _on_estop_request(self, robot: Robot | None, now: float, reason: str) -> None:
        self._latch(reason, robot, now, AbortCause.STOP_PRESSED, AbortedBy.OPERATOR)

    def _on_reset_stop(self, robot: Robot | None, now: float, future: Future[None]) -> None:
        self._safety.submit(self._do_reset_stop, future)

    def _on_reset_done(self, robot: Robot | None, now: float) -> None:
        self._stop_latched = False
        self._stop_reason = ""
        if self._m.state == TrialState.ARMED:
            self._message = self._armed_message()

    def _on_set_input(self, robot: Robot | None, now: float, source: InputSource) -> None:
        if source not in self._inputs:
            self._inputs.append(source)
        if source is not self._active and self._m.is_in_flight:
            self._abort(
                "the input device was changed during the trial",
                AbortCause.INPUT_CHANGED,
                AbortedBy.OPERATOR,
                robot,
                now,
            )
        self._active = source

    def _on_settings(self, robot: Robot | None, now: float, settings: TeleopSettings) -> None:
        self.settings = settings

    def _on_error(self, robot: Robot | None, now: float, message: str) -> None:
        self._last_error = message

    def _on_shutdown(self, robot: Robot | None, now: float) -> None:
        self._finish_session(robot, now, "the application closed", AbortCause.APP_CLOSED)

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

    # ----- input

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
        if t is not None and m.is_mid_trial:
            t.input_gap_ms_max = max(t.input_gap_ms_max, gap_ms)
        verdict = judge_input(
            is_input_ok=allowed,
            gap_ms=gap_ms,
            abort_after_ms=self.settings.input_loss_abort_ms,
            is_swinging=self._is_swinging(robot),
            is_in_flight=m.is_in_flight,
            is_ball_passed=bool(t is not None and t.is_ball_passed),
        )
        if verdict is InputVerdict.STOP_SWING:
            self._stop_swing(AbortCause.INPUT_LOST_IN_SWING, f"input lost: {sample.reason}")
            self._abort(
                f"input lost: {sample.reason} (the swing was stopped)",
                AbortCause.INPUT_LOST_IN_SWING,
                AbortedBy.SYSTEM,
                robot,
                now,
            )
        elif verdict is InputVerdict.ABORT:
            self._abort(
                input_abort_reason(
                    sample.reason,
                    gap_ms=gap_ms,
                    abort_after_ms=self.settings.input_loss_abort_ms,
                    passed=t is not None and t.is_ball_passed,
                ),
                AbortCause.INPUT_LOST,
                AbortedBy.SYSTEM,
                robot,
                now,
            )
        elif verdict is InputVerdict.HOLD and self._was_motion_allowed:
            # The gap begins: hold the arm at once, whatever the state.
            if self._holds_lease():
                self._stop_motion_safe()
            if m.is_in_flight:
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

    def _shutdown(self) -> None:
        robot = self._slot.robot
        now = self._clock()
        while True:
            try:
                kind, args = self._requests.get_nowait()
            except queue.Empty:
                break
            if kind in (RequestKind.SHUTDOWN, RequestKind.ESTOP):
                self._handle_request(kind, args, robot, now)
        pending = self._pending_commit
        if pending is not None:
            with contextlib.suppress(Exception):
                pending.result(timeout=5.0)
        self._snapshot = self._build_snapshot(now, robot)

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
            command_latency_p99_ms=_p99(self._latencies_ms),
            last_error=self._last_error,
            owner=self._arbiter.owner if self._arbiter is not None else None,
            transitions=tuple(t.transitions) if t is not None else (),
            since_launch_s=(now - t.t_launch_host_s) if t is not None else None,
            is_ball_passed=bool(t is not None and t.is_ball_passed and t.outcome is None),
            loop_jitter_p99_ms=_p99(self._lateness_ms),
            input_gap_ms=gap_ms,
            is_arm_held=self._gap_since_s is not None,
            n_swing_stops=len(self._swing_stops),
        )

    def command_latencies_ms(self) -> list[float]:
        """Input-to-command latencies of launches and strikes (for benchmarks)."""
        return list(self._latencies_ms)
