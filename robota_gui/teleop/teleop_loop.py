"""`TeleopLoop`: the human trial state machine and its control-loop thread (no Qt here).

A trial as "Learning from Failed Demonstrations in Unreliable Systems" (section I-A) describes
it: the volunteer picks a launch speed on the colour bar and presses the switch; the right arm
hits the catapult; the stick then starts the left arm's constant-speed swing towards the angles
it points at. ΔT (launch to strike onset) is measured on the robot clock. States:
idle -> armed -> launched -> striking -> outcome -> reset -> armed ... (or idle when the quota is
met). A volunteer who strikes too late made a failed demonstration with a long ΔT (section II-B,
Fig 4), not a fault: once the robot says the ball passed unstruck, the trial stays in "launched"
for a late strike until ΔT reaches the robot's `delay_max_ms`, and such a strike is a miss.
The loop polls the input at `control_hz`, owns every robot motion command of a human session
(holding the `ControlArbiter` lease), and publishes an immutable `TeleopSnapshot` the GUI
pulls on a timer. Requests from other threads are queued; nothing here blocks the caller
on robot I/O except `run_trials`.
"""

from __future__ import annotations

import collections
import contextlib
import enum
import math
import queue
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from typing import Any, Protocol

from robota_gui.inputs.interface import InputEvent, InputSample, InputSource
from robota_gui.inputs.keyboard_input import KeyboardInput
from robota_gui.robot.interface import JointLimits, Robot, RobotError, RobotEvent, RobotState
from robota_gui.storage import SessionWriter, StorageError, TrialRecord
from robota_gui.teleop.stick_mapping import deflection, stick_to_angles

#: The arbiter name of a human session (shown to another controller that is refused).
TELEOP_OWNER = "Human session"

#: The reason of a trial saved as aborted because no strike came before ΔT reached the limit.
NO_STRIKE_REASON = "no strike: the ball passed before the strike began"


class SessionEndCause(enum.StrEnum):
    """Why a session ended early; the words become an aborted trial's reason."""

    OPERATOR = "the operator ended the session"
    WINDOW_CLOSED = "the window was closed"
    WINDOW_LOST = "the window went away (crashed or killed) during the trial"


#: Trial states, in the order a trial passes through them.
STATES = ("idle", "armed", "launched", "striking", "outcome", "reset")
_TRIAL_STATES = ("launched", "striking", "outcome")


class RobotSlot(Protocol):
    """Where the loop finds the robot: `RobotConnection` (robot may change on reconnect)."""

    @property
    def robot(self) -> Robot | None: ...

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]: ...


class FixedRobot:
    """A `RobotSlot` for one already-connected robot (headless use, tests)."""

    def __init__(self, robot: Robot) -> None:
        self._robot = robot

    @property
    def robot(self) -> Robot:
        return self._robot

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        return self._robot.subscribe(callback)


@dataclass(frozen=True)
class TeleopSettings:
    """How a human trial plays. Times in ms unless named otherwise.

    `strike_trigger`: "deflection" starts the strike when the stick leaves its centre by
    `strike_threshold` (and has settled or reached its rim), towards the angles it then points
    at; "button" starts it on a second launch press towards the held aim (the keyboard way);
    "auto" picks "button" for the keyboard and "deflection" otherwise.
    `speed_mode`: "direct" (the input's speed level) or "sweep" (the arcade mode: the level
    sweeps 0 -> 1 -> 0 every `sweep_period_s` and the launch press freezes it).
    Input staleness (the 100 ms timeout) is judged by each `InputSource` itself.
    `review_ms`: after a sensor outcome, the time the operator has to override it before the
    trial is saved (0 saves at once). Without a hit sensor (or with `use_hit_sensor` off) the
    operator labels every trial.
    """

    control_hz: float = 200.0
    strike_trigger: str = "auto"
    strike_threshold: float = 0.35
    settle_ms: float = 30.0
    speed_mode: str = "direct"
    sweep_period_s: float = 2.0
    review_ms: float = 1500.0
    result_timeout_ms: float = 4000.0
    reset_timeout_ms: float = 3000.0
    home_after_trial: bool = True
    use_hit_sensor: bool = True  # False: the operator labels every trial (sensor not trusted)

    def __post_init__(self) -> None:
        if self.strike_trigger not in ("auto", "deflection", "button"):
            raise ValueError("strike_trigger must be auto, deflection or button")
        if self.speed_mode not in ("direct", "sweep"):
            raise ValueError("speed_mode must be direct or sweep")
        if not 20.0 <= self.control_hz <= 2000.0:
            raise ValueError("control_hz must be within 20..2000")
        if not 0.05 <= self.strike_threshold <= 0.95:
            raise ValueError("strike_threshold must be within 0.05..0.95")


@dataclass(frozen=True)
class Transition:
    """One state change: host monotonic time and, where the robot reported it, robot time."""

    state: str
    t_host_s: float
    t_robot_ms: float | None = None


@dataclass(frozen=True)
class TeleopSnapshot:
    """Everything the GUI shows, as of `t_s` (host monotonic). Immutable: safe across threads."""

    t_s: float
    state: str
    message: str
    speed: float
    arm_x: float
    arm_y: float
    aim_theta1_deg: float
    aim_theta2_deg: float
    input_name: str
    input_state: str
    is_input_ok: bool
    input_reason: str
    input_age_ms: float
    robot_state: RobotState | None
    is_robot_connected: bool
    has_hit_sensor: bool
    is_stop_latched: bool
    stop_reason: str
    strike_trigger: str
    countdown_s: float | None
    pending_outcome: str | None
    is_label_needed: bool
    session_id: str | None
    is_practice: bool
    quota: int
    n_valid: int
    trials: tuple[TrialRecord, ...]
    loop_hz: float
    command_latency_p99_ms: float | None
    last_error: str
    owner: str | None
    transitions: tuple[Transition, ...] = ()
    since_launch_s: float | None = None  # host time since the launch, during the trial
    is_ball_passed: bool = False  # the ball passed unstruck; a late strike still ends the trial

    @property
    def is_session_active(self) -> bool:
        return self.session_id is not None or self.is_practice

    @property
    def is_mid_trial(self) -> bool:
        return self.state in _TRIAL_STATES


@dataclass
class _Trial:
    """The trial in progress (loop thread only)."""

    started_at: datetime
    t_launch_host_s: float
    speed_sent: float
    transitions: list[Transition]
    t_launch_ms: float | None = None
    t_strike_ms: float | None = None
    t_done_ms: float | None = None
    strike_angles: tuple[float, float] | None = None
    t_strike_host_s: float | None = None
    robot_result: dict[str, Any] | None = None
    outcome: str | None = None  # final
    outcome_source: str = "operator"
    reason: str = ""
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


def _utc_now() -> datetime:
    return datetime.now(UTC)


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
        self._on_trial = on_trial
        self._requests: queue.SimpleQueue[tuple[str, tuple[Any, ...]]] = queue.SimpleQueue()
        self._robot_events: collections.deque[RobotEvent] = collections.deque(maxlen=10_000)
        self._unsubscribe = slot.subscribe(self._robot_events.append)
        self._thread: threading.Thread | None = None
        self._stop_flag = threading.Event()
        self._storage = ThreadPoolExecutor(1, thread_name_prefix="teleop-storage")
        self._safety = ThreadPoolExecutor(1, thread_name_prefix="teleop-estop")
        self._committed = threading.Condition()
        self._n_committed = 0
        self._committed_records: list[TrialRecord] = []
        self._trials_lock = threading.Lock()
        self._trials_cache: tuple[TrialRecord, ...] = ()
        self._trials_dirty = False
        # loop-thread state
        self._state = "idle"
        self._message = "Start a session to play."
        self._trial: _Trial | None = None
        self._writer: SessionWriter | None = None
        self._is_practice = False
        self._quota = 0
        self._trials: list[TrialRecord] = []
        self._n_practice = 0
        self._pending_commit: Future[TrialRecord | None] | None = None
        self._reset_until_s = 0.0
        self._is_home_sent = False
        self._stop_latched = False
        self._stop_reason = ""
        self._last_error = ""
        self._was_motion_allowed = False
        self._sweep_t0_s = clock()
        self._frozen_speed: float | None = None
        self._tick_times: collections.deque[float] = collections.deque(maxlen=400)
        self._n_ticks = 0
        self._latencies_ms: collections.deque[float] = collections.deque(maxlen=2000)
        self._last_sample: InputSample | None = None
        self._was_connected = False
        # The freshest robot-clock stamp from an event: (t_robot_ms, time.monotonic on arrival).
        self._robot_stamp: tuple[float, float] | None = None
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
            self._requests.put(("shutdown", ()))
            self._stop_flag.set()
            if thread is not threading.current_thread():
                thread.join(timeout=5.0)
        self._thread = None
        with contextlib.suppress(Exception):
            self._unsubscribe()
        self._storage.shutdown(wait=True)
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
        self._requests.put(("start_session", (writer, int(quota), tuple(previous))))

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
        self._requests.put(("end_session", (done, cause)))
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
        self._requests.put(("label", (outcome, reason, "operator")))

    def hold_review(self) -> None:
        """Pause the review countdown (the operator is typing an override reason)."""
        self._requests.put(("hold_review", ()))

    def accept_outcome(self) -> None:
        """Save the sensor outcome under review now."""
        self._requests.put(("accept", ()))

    def discard(self, trial_index: int, reason: str) -> Future[None]:
        """Flag a committed trial as discarded (appended, never rewritten)."""
        future: Future[None] = Future()
        self._requests.put(("discard", (trial_index, reason, future)))
        return future

    def emergency_stop(self, reason: str = "STOP pressed") -> None:
        """Latch the STOP: the robot's emergency stop is sent at once (own thread), a trial in
        progress ends aborted, nothing moves until `reset_stop`."""
        self._send_estop()
        self._requests.put(("estop", (reason,)))

    def reset_stop(self) -> Future[None]:
        """Release the latched STOP (sends RESET); the future fails with RobotError."""
        future: Future[None] = Future()
        self._requests.put(("reset_stop", (future,)))
        return future

    def set_active_input(self, source: InputSource) -> None:
        """Take motion from `source` (added to the polled sources if new)."""
        self._requests.put(("set_input", (source,)))

    @property
    def active_input(self) -> InputSource:
        """The source motion comes from now."""
        return self._active

    @property
    def inputs(self) -> tuple[InputSource, ...]:
        return tuple(self._inputs)

    def set_settings(self, settings: TeleopSettings) -> None:
        self._requests.put(("settings", (settings,)))

    def run_trials(self, n: int, timeout_s: float = 60.0) -> list[TrialRecord]:
        """Block until `n` more trials are committed (or the session ends, or the timeout);
        returns those records. For headless runs; never call it from the GUI thread."""
        with self._committed:
            start = self._n_committed
        deadline = time.monotonic() + timeout_s
        while True:
            with self._committed:
                if self._n_committed - start >= n:
                    break
                self._committed.wait(0.02)
            snap = self.snapshot()
            if time.monotonic() > deadline or (
                not snap.is_session_active and self._pending_commit is None
            ):
                break
            if not self.is_running:
                self.step()
        with self._committed:
            return self._committed_records[start : start + n]

    # ----- the loop thread ------------------------------------------------------------------------

    def _run(self) -> None:
        period = 1.0 / self.settings.control_hz
        next_t = time.monotonic()
        while not self._stop_flag.is_set():
            try:
                self.step()
            except Exception as exc:  # the loop must survive anything and say what happened
                self._last_error = f"control loop error: {exc!r}"
                self._stop_motion_safe()
            period = 1.0 / self.settings.control_hz
            next_t += period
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
        self._was_connected = connected
        sample = self._active.latest()
        self._last_sample = sample
        events: list[InputEvent] = []
        for source in self._inputs:
            events.extend(source.drain_events())
        for event in events:
            self._on_input_event(event, sample, robot, now)
        self._on_input(sample, robot, now)
        self._advance(sample, robot, now)
        self._snapshot = self._build_snapshot(now, robot)
        return self._snapshot

    # ----- requests

    def _handle_request(self, kind: str, args: tuple[Any, ...], robot: Robot | None, now: float):
        if kind == "start_session":
            writer, quota, previous = args
            if self._state != "idle" or self._writer is not None or self._is_practice:
                self._finish_session(robot, now, "a new session was started")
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
            with self._trials_lock:
                self._trials = list(previous)
                self._trials_dirty = True
            self._n_practice = 0
            self._last_error = ""
            self._enter("armed", now)
            self._message = self._armed_message()
        elif kind == "end_session":
            done, cause = args
            self._finish_session(robot, now, str(cause))
            pending = self._pending_commit
            if pending is not None:
                pending.add_done_callback(lambda _f: done.set())
            else:
                done.set()
        elif kind == "label":
            self._on_label(*args, now=now)
        elif kind == "hold_review":
            if self._trial is not None and self._trial.pending is not None:
                self._trial.is_review_held = True
        elif kind == "accept":
            t = self._trial
            if self._state == "outcome" and t is not None and t.pending is not None:
                t.outcome, t.outcome_source = t.pending, "sensor"
                self._commit(robot, now)
        elif kind == "discard":
            index, reason, future = args
            self._discard(index, reason, future)
        elif kind == "estop":
            (reason,) = args
            self._latch(reason, robot, now)
        elif kind == "reset_stop":
            (future,) = args
            self._safety.submit(self._do_reset_stop, future)
        elif kind == "reset_done":
            self._stop_latched = False
            self._stop_reason = ""
            if self._state == "armed":
                self._message = self._armed_message()
        elif kind == "set_input":
            (source,) = args
            if source not in self._inputs:
                self._inputs.append(source)
            if source is not self._active and self._is_in_flight():
                self._abort("the input device was changed during the trial", robot, now)
            self._active = source
        elif kind == "settings":
            (self.settings,) = args
        elif kind == "error":
            (self._last_error,) = args
        elif kind == "shutdown":
            self._finish_session(robot, now, "the application closed")

    def _is_in_flight(self) -> bool:
        """A ball launched and its outcome not known yet: the only time faults abort."""
        t = self._trial
        return self._state in ("launched", "striking") and t is not None and t.outcome is None

    def _keep_sensor_outcome(self) -> None:
        """A decided trial under review keeps the sensor's outcome whatever happens next."""
        t = self._trial
        if self._state == "outcome" and t is not None and t.outcome is None and t.pending:
            t.outcome, t.outcome_source = t.pending, "sensor"

    def _finish_session(self, robot: Robot | None, now: float, why: str) -> None:
        self._keep_sensor_outcome()
        if self._state in _TRIAL_STATES:
            self._abort(f"aborted: {why}", robot, now)
            if self._trial is not None and self._trial.outcome is not None:
                self._commit(robot, now)
        self._trial = None
        self._writer = None
        self._is_practice = False
        self._enter("idle", now)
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
                self._requests.put(("error", (f"STOP not confirmed by the robot: {exc}",)))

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
        self._requests.put(("reset_done", ()))
        future.set_result(None)

    def _latch(self, reason: str, robot: Robot | None, now: float) -> None:
        self._stop_latched = True
        self._stop_reason = reason
        if self._is_in_flight():
            self._abort(f"emergency stop: {reason}", robot, now)
        else:
            self._keep_sensor_outcome()  # the STOP does not change what already happened
        self._message = f"STOPPED ({reason}). Reset the STOP to continue."

    def _stop_motion_safe(self) -> None:
        robot = self._slot.robot
        if robot is None or not robot.is_connected:
            return
        with contextlib.suppress(RobotError):
            robot.stop_motion()

    # ----- robot events (reader thread -> queue -> here)

    def _on_robot_event(self, ev: RobotEvent, robot: Robot | None, now: float) -> None:
        t = self._trial
        kind = ev.kind
        if ev.t_robot_ms is not None and math.isfinite(ev.t_robot_ms):
            self._robot_stamp = (ev.t_robot_ms, ev.t_host_s)
        if kind == "estop":
            why = str(ev.data.get("reason", "robot"))
            # why=host is the echo of our own STOP, latched when it was sent. Its event can
            # reach this loop after the STOP was reset (the reset's request overtakes it), and
            # must not latch it again.
            if not self._stop_latched and why != "host":
                self._latch(f"the robot's emergency stop ({why})", robot, now)
            return
        if kind == "watchdog" and self._is_in_flight():
            self._abort("the robot's watchdog stopped the arms", robot, now)
            return
        if kind == "link_lost":
            self._on_link_lost(robot, now)
            return
        if kind == "error" and ev.data.get("wire") == "BOOT" and self._is_in_flight():
            self._abort("the robot rebooted during the trial", robot, now)
            return
        if t is None or ev.trial_id is not None:
            return  # not a teleoperated trial (scripted trials carry an id)
        if kind == "launched" and t.t_launch_ms is None:
            t.t_launch_ms = ev.t_robot_ms
            self._stamp_robot("launched", ev.t_robot_ms)
        elif kind == "strike_started" and t.t_strike_ms is None and t.strike_angles is not None:
            t.t_strike_ms = ev.t_robot_ms
            t.t_strike_event_host_s = ev.t_host_s
            self._stamp_robot("striking", ev.t_robot_ms)
        elif kind == "trial_done" and t.robot_result is None:
            t.robot_result = dict(ev.data)
            t.t_done_ms = ev.t_robot_ms
            if t.outcome is None:
                self._on_robot_result(t, robot, now)

    def _stamp_robot(self, state: str, t_robot_ms: float | None) -> None:
        t = self._trial
        if t is None:
            return
        for i, tr in enumerate(t.transitions):
            if tr.state == state and tr.t_robot_ms is None:
                t.transitions[i] = replace(tr, t_robot_ms=t_robot_ms)

    def _on_link_lost(self, robot: Robot | None, now: float) -> None:
        if self._is_in_flight():
            self._abort("the robot link was lost during the trial", robot, now)
        self._message = "The robot link is lost; reconnect it (device bar)."

    def _on_robot_result(self, t: _Trial, robot: Robot | None, now: float) -> None:
        result = t.robot_result or {}
        out = str(result.get("outcome", result.get("out", "aborted")))
        if out == "aborted":
            self._abort(
                f"the robot aborted the trial ({result.get('reason') or 'no reason'})", robot, now
            )
            return
        if not _finite(result.get("delay_ms")):
            self._on_ball_passed(t, robot, now)
            return
        if t.strike_angles is None:
            self._abort(NO_STRIKE_REASON, robot, now)  # a strike the host never sent
            return
        self._decide(t, out, robot, now, t.t_done_ms)

    def _decide(
        self, t: _Trial, out: str, robot: Robot | None, now: float, t_robot_ms: float | None
    ) -> None:
        """The outcome is known to the robot: the sensor's, under review, or the operator's."""
        identity = robot.identity if robot is not None else None
        self._enter("outcome", now, t_robot_ms)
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

    def _on_ball_passed(self, t: _Trial, robot: Robot | None, now: float) -> None:
        """The robot decided the ball passed with no strike of its own. Striking too late is a
        failed demonstration with a long ΔT (the paper, section II-B), not a fault: the trial
        stays open for a late strike until ΔT reaches the robot's `delay_max_ms`."""
        t.is_ball_passed = True
        t.t_passed_ms = t.t_done_ms
        if self._t_launch_ms(t) is None:
            # No robot-clock launch time: a late strike's ΔT could not be measured honestly.
            self._abort(NO_STRIKE_REASON, robot, now)
            return
        if self._state == "launched":
            self._message = "Ball passed – strike to finish the trial."
        else:
            # The STRIKE reached the robot just after it had decided: a late strike too.
            self._message = "Striking after the ball passed..."

    def _t_launch_ms(self, t: _Trial) -> float | None:
        """The launch on the robot clock: the LAUNCHED event's, else the robot's result's."""
        if t.t_launch_ms is not None:
            return t.t_launch_ms
        value = (t.robot_result or {}).get("t_launch_ms")
        return float(value) if _finite(value) else None

    def _robot_now_ms(self, robot: Robot | None) -> float | None:
        """The robot clock now: its freshest stamp (telemetry or an event) carried on by the
        host clock since that stamp arrived (fresh telemetry keeps the carry-on short)."""
        best = self._robot_stamp
        st = robot.latest_state() if robot is not None else None
        if st is not None and (best is None or st.t_host_s >= best[1]):
            best = (st.t_robot_ms, st.t_host_s)
        if best is None:
            return None
        return best[0] + max(time.monotonic() - best[1], 0.0) * 1000.0

    def _late_window_left_ms(self, t: _Trial, robot: Robot | None, now: float) -> float:
        """Robot ms left for a late strike (until ΔT reaches the robot's `delay_max_ms`)."""
        limit_ms = self._limits(robot).delay_max_ms
        t_launch = self._t_launch_ms(t)
        robot_now = self._robot_now_ms(robot)
        if t_launch is None or robot_now is None:
            return limit_ms - (now - t.t_launch_host_s) * 1000.0
        return limit_ms - (robot_now - t_launch)

    def _advance_late_strike(self, t: _Trial, robot: Robot | None, now: float) -> None:
        """A strike after the ball passed, its onset known on the robot clock: a miss (the
        robot saw no contact) once the swing has ended; past the ΔT limit, no strike in time."""
        t_launch = self._t_launch_ms(t)
        assert t_launch is not None and t.t_strike_ms is not None  # see _on_ball_passed
        limit_ms = self._limits(robot).delay_max_ms
        delay_ms = t.t_strike_ms - t_launch
        if delay_ms >= limit_ms:
            self._abort(
                f"no strike in time: the strike came {delay_ms:.0f} ms after the launch, "
                f"at or past the robot's ΔT limit of {limit_ms:.0f} ms",
                robot,
                now,
            )
            return
        st = robot.latest_state() if robot is not None else None
        has_swung = st is not None and st.t_robot_ms > t.t_strike_ms and st.strike_arm != "striking"
        # Without telemetry the end of the swing is never seen: decide after the result timeout.
        waited_ms = (time.monotonic() - (t.t_strike_event_host_s or time.monotonic())) * 1000.0
        if has_swung or waited_ms > self.settings.result_timeout_ms:
            # The robot's word on the ball stands: no contact ("miss"; "unknown" without a
            # hit sensor, so the operator labels).
            result = t.robot_result or {}
            out = str(result.get("outcome", result.get("out", "miss")))
            self._decide(t, out, robot, now, st.t_robot_ms if has_swung and st else None)

    # ----- input

    def _on_input_event(
        self, ev: InputEvent, sample: InputSample, robot: Robot | None, now: float
    ) -> None:
        if ev.kind == "stop":
            self._send_estop()
            self._latch(f"STOP pressed on the {ev.source or 'input'}", robot, now)
        elif ev.kind == "launch":
            if self._state == "armed":
                self._try_launch(ev, sample, robot, now)
            elif self._state == "launched" and self._trigger() == "button":
                self._strike(sample, robot, now)
        elif ev.kind in ("label_hit", "label_miss"):
            outcome = "hit" if ev.kind == "label_hit" else "miss"
            self._on_label(outcome, "", f"operator ({ev.source or 'input'})", now=now)
        elif (
            ev.kind == "device_removed"
            and ev.data.get("was_active")
            and hasattr(self._active, "devices")  # the pad is what steers (not the keyboard)
            and self._is_in_flight()
        ):
            self._stop_motion_safe()
            self._abort(f"the joystick was unplugged ({ev.data.get('name', '')})", robot, now)

    def _on_input(self, sample: InputSample, robot: Robot | None, now: float) -> None:
        allowed = sample.is_motion_allowed
        if self._was_motion_allowed and not allowed:
            # Input lost: hold the arm at once, whatever the state.
            if self._holds_lease():
                self._stop_motion_safe()
            t = self._trial
            if self._state in ("launched", "striking") and t is not None and t.outcome is None:
                self._abort(f"input lost: {sample.reason}", robot, now)
        self._was_motion_allowed = allowed
        t = self._trial
        if t is not None and self._state in ("launched", "striking"):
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
        t = self._trial
        if self._state != "outcome" or t is None or t.outcome is not None:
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

    # ----- the state machine

    def _trigger(self) -> str:
        mode = self.settings.strike_trigger
        if mode == "auto":
            return "button" if isinstance(self._active, KeyboardInput) else "deflection"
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

    def _enter(self, state: str, now: float, t_robot_ms: float | None = None) -> None:
        self._state = state
        if self._trial is not None:
            self._trial.transitions.append(Transition(state, now, t_robot_ms))

    def _armed_message(self) -> str:
        if self._stop_latched:
            return f"STOPPED ({self._stop_reason}). Reset the STOP to continue."
        how = (
            "press launch again to strike (the stick or arrows only aim)"
            if self._trigger() == "button"
            else "then push the stick to strike"
        )
        return f"Set the speed and press launch; {how}."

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
            self._trigger() == "deflection"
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
        trial = _Trial(
            started_at=_utc_now(),
            t_launch_host_s=now,
            speed_sent=speed,
            transitions=[Transition("armed", now)],
            input_name=sample.source,
            trigger=self._trigger(),
        )
        self._trial = trial
        # Input-to-command latency: until the command is issued (the link's own round trip is
        # shown separately as RTT).
        t_issued = time.monotonic()
        try:
            assert robot is not None
            trial.speed_sent = robot.launch(speed)
        except RobotError as exc:
            self._trial = None
            self._message = f"Launch refused: {exc.message}"
            return
        self._latencies_ms.append((t_issued - ev.t_s) * 1000.0)
        self._frozen_speed = speed if self.settings.speed_mode == "sweep" else None
        self._enter("launched", now)
        self._message = "Ball launched: strike!"

    def _strike(self, sample: InputSample, robot: Robot | None, now: float) -> None:
        t = self._trial
        if t is None or robot is None:
            return
        aim = stick_to_angles(sample.arm_x, sample.arm_y, self._limits(robot))
        t_issued = time.monotonic()
        try:
            sent = robot.start_strike(*aim)
        except RobotError as exc:
            self._abort(f"strike refused: {exc.message}", robot, now)
            return
        self._latencies_ms.append((t_issued - sample.t_s) * 1000.0)
        t.strike_angles = sent
        t.t_strike_host_s = now
        self._enter("striking", now)
        self._message = "Striking after the ball passed..." if t.is_ball_passed else "Striking..."

    def _advance(self, sample: InputSample, robot: Robot | None, now: float) -> None:
        state, t = self._state, self._trial
        if state == "launched" and t is not None and t.outcome is None:
            if self._trigger() == "deflection" and sample.is_motion_allowed:
                d = deflection(sample.arm_x, sample.arm_y)
                if d >= self.settings.strike_threshold:
                    if t.crossing_t_s is None:
                        t.crossing_t_s = now
                    settled = abs(d - t.last_deflection) < 0.01
                    waited = (now - t.crossing_t_s) * 1000.0 >= self.settings.settle_ms
                    if d >= 0.97 or settled or waited:
                        self._strike(sample, robot, now)
                else:
                    t.crossing_t_s = None
                t.last_deflection = d
            if self._state == "launched" and t.is_ball_passed:
                if self._late_window_left_ms(t, robot, now) <= 0.0:
                    self._abort(NO_STRIKE_REASON, robot, now)
            elif (
                self._state == "launched"
                and (now - t.t_launch_host_s) * 1000.0 > self.settings.result_timeout_ms
            ):
                self._abort("no result from the robot after the launch", robot, now)
        elif state == "striking" and t is not None and t.outcome is None:
            since = now - (t.t_strike_host_s or now)
            if t.is_ball_passed and t.t_strike_ms is not None:
                self._advance_late_strike(t, robot, now)
            elif since * 1000.0 > self.settings.result_timeout_ms:
                self._abort("no result from the robot after the strike", robot, now)
        elif state == "outcome" and t is not None and t.outcome is None:
            if (
                t.pending is not None
                and not t.is_review_held
                and t.review_until_s is not None
                and now >= t.review_until_s
            ):
                t.outcome, t.outcome_source = t.pending, "sensor"
                self._commit(robot, now)
        elif state == "reset":
            self._advance_reset(robot, now)
        if t is not None and t.outcome is not None and self._state in _TRIAL_STATES:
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
                self._finish_session(robot, now, "saving failed")
                self._message = f"Saving failed: {self._last_error}. Session paused."
                return
            self._pending_commit = None
            self._trial = None
            if self._n_valid() >= self._quota:
                done = self._n_valid()
                self._finish_session(robot, now, "quota reached")
                self._message = f"Session complete: {done} trials. Well played!"
            else:
                self._enter("armed", now)
                self._message = self._armed_message()

    def _abort(self, reason: str, robot: Robot | None, now: float) -> None:
        t = self._trial
        if t is None or t.outcome is not None:
            return
        if self._holds_lease():
            self._stop_motion_safe()
        t.outcome, t.outcome_source, t.reason = "aborted", "operator", reason
        if self._state != "outcome":
            self._enter("outcome", now)
        self._message = f"Trial aborted: {reason}"

    def _n_valid(self) -> int:
        with self._trials_lock:
            return sum(1 for r in self._trials if r.outcome != "aborted" and not r.discarded)

    # ----- saving

    def _commit(self, robot: Robot | None, now: float) -> None:
        t = self._trial
        if t is None or t.outcome is None or self._state == "reset":
            return
        result = t.robot_result or {}
        speed = result.get("speed")
        speed = float(speed) if _finite(speed) else t.speed_sent
        delay = result.get("delay_ms")
        t_launch_ms = self._t_launch_ms(t)
        if not _finite(delay):
            # Robot clock only (onset - launch), as the robot's own dt: never host time.
            if t.t_strike_ms is not None and t_launch_ms is not None:
                delay = t.t_strike_ms - t_launch_ms
            else:
                delay = 0.0  # no strike happened; only an aborted trial can lack one
        angles = t.strike_angles or (math.nan, math.nan)
        is_late_strike = t.is_ball_passed and t.t_strike_ms is not None
        if is_late_strike:
            # The robot's result holds the pose at the launch; the strike's end angles count.
            theta1, theta2 = angles
        else:
            theta1 = result.get("theta1_deg") if _finite(result.get("theta1_deg")) else angles[0]
            theta2 = result.get("theta2_deg") if _finite(result.get("theta2_deg")) else angles[1]
        if not (_finite(theta1) and _finite(theta2)):
            aim = stick_to_angles(*self._last_arm(), self._limits(robot))
            theta1, theta2 = aim
        extra = {
            "t_launch_ms": t_launch_ms,
            "t_strike_ms": t.t_strike_ms,
            "t_done_ms": t.t_done_ms,
            "is_struck": t.strike_angles is not None,
            "is_ball_passed": t.is_ball_passed,
            "is_late_strike": is_late_strike,
            "t_ball_passed_ms": t.t_passed_ms,
            "robot_outcome": result.get("outcome", result.get("out")),
            "input": t.input_name,
            "strike_trigger": t.trigger,
            "speed_mode": self.settings.speed_mode,
            "transitions": [[tr.state, tr.t_host_s, tr.t_robot_ms] for tr in t.transitions],
            "practice": self._is_practice,
        }
        if is_late_strike:
            extra["note"] = "struck after the ball passed: the robot saw no contact"
        values = dict(
            started_at=t.started_at,
            ended_at=_utc_now(),
            speed=float(speed),
            delay_ms=float(delay),
            theta1_deg=float(theta1),
            theta2_deg=float(theta2),
            outcome=t.outcome,
            outcome_source=t.outcome_source,
            reason=t.reason,
            extra=extra,
        )
        samples = {k: list(v) for k, v in t.samples.items() if v}
        writer = self._writer
        self._enter("reset", now)
        self._reset_until_s = now + self.settings.reset_timeout_ms / 1000.0
        self._is_home_sent = False
        self._frozen_speed = None
        if t.outcome != "aborted":
            self._message = f"{t.outcome.upper()}! Saving..."
        self._pending_commit = self._storage.submit(self._save, writer, values, samples)

    def _last_arm(self) -> tuple[float, float]:
        s = self._last_sample
        return (s.arm_x, s.arm_y) if s is not None else (0.0, 0.0)

    def _save(
        self, writer: SessionWriter | None, values: dict[str, Any], samples: dict[str, list]
    ) -> TrialRecord | None:
        """Storage thread: samples first, then the row (the commit point)."""
        if writer is None:
            self._n_practice += 1
            record = TrialRecord(trial_index=self._n_practice, trial_uid="", **values)
        else:
            if samples:
                import numpy as np

                writer.write_samples(
                    writer.next_trial_index,
                    **{k: np.asarray(v, dtype=float) for k, v in samples.items()},
                )
            record = writer.append_trial(**values)
        with self._trials_lock:
            self._trials.append(record)
        with self._committed:
            self._n_committed += 1
            self._committed_records.append(record)
            self._committed.notify_all()
        if self._on_trial is not None:
            self._on_trial(record)
        return record

    def _discard(self, index: int, reason: str, future: Future[None]) -> None:
        writer = self._writer

        def do() -> None:
            try:
                if not reason.strip():
                    raise StorageError("discarding a trial needs a reason")
                if writer is not None:
                    writer.discard(index, reason)
                with self._trials_lock:
                    for i, r in enumerate(self._trials):
                        if r.trial_index == index:
                            self._trials[i] = r._replace(discarded=True, discard_reason=reason)
                    self._trials_dirty = True
            except StorageError as exc:
                future.set_exception(exc)
                return
            future.set_result(None)

        self._storage.submit(do)

    def _shutdown(self) -> None:
        robot = self._slot.robot
        now = self._clock()
        while True:
            try:
                kind, args = self._requests.get_nowait()
            except queue.Empty:
                break
            if kind in ("shutdown", "estop"):
                self._handle_request(kind, args, robot, now)
        pending = self._pending_commit
        if pending is not None:
            with contextlib.suppress(Exception):
                pending.result(timeout=5.0)
        self._snapshot = self._build_snapshot(now, robot)

    # ----- the snapshot

    def _build_snapshot(self, now: float, robot: Robot | None) -> TeleopSnapshot:
        sample = self._last_sample
        t = self._trial
        limits = self._limits(robot)
        arm_x, arm_y = (sample.arm_x, sample.arm_y) if sample else (0.0, 0.0)
        aim = stick_to_angles(arm_x, arm_y, limits)
        countdown = None
        if t is not None and self._state == "outcome" and t.review_until_s is not None:
            countdown = None if t.is_review_held else max(t.review_until_s - now, 0.0)
        elif t is not None and self._state == "launched" and t.is_ball_passed:
            countdown = max(self._late_window_left_ms(t, robot, now) / 1000.0, 0.0)
        elif t is not None and self._state == "launched":
            countdown = max(self.settings.result_timeout_ms / 1000.0 - (now - t.t_launch_host_s), 0)
        identity = robot.identity if robot is not None else None
        ticks = self._tick_times
        hz = (
            (len(ticks) - 1) / (ticks[-1] - ticks[0])
            if len(ticks) > 2 and ticks[-1] > ticks[0]
            else 0.0
        )
        lat = sorted(self._latencies_ms)
        p99 = lat[min(int(0.99 * len(lat)), len(lat) - 1)] if lat else None
        writer = self._writer
        return TeleopSnapshot(
            t_s=now,
            state=self._state,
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
            n_valid=self._n_valid(),
            trials=self._trials_tuple(),
            loop_hz=hz,
            command_latency_p99_ms=p99,
            last_error=self._last_error,
            owner=self._arbiter.owner if self._arbiter is not None else None,
            transitions=tuple(t.transitions) if t is not None else (),
            since_launch_s=(now - t.t_launch_host_s) if t is not None else None,
            is_ball_passed=bool(t is not None and t.is_ball_passed and t.outcome is None),
        )

    def _trials_tuple(self) -> tuple[TrialRecord, ...]:
        with self._trials_lock:
            if len(self._trials) != len(self._trials_cache) or self._trials_dirty:
                self._trials_cache = tuple(self._trials)
                self._trials_dirty = False
            return self._trials_cache

    def command_latencies_ms(self) -> list[float]:
        """Input-to-command latencies of launches and strikes (for benchmarks)."""
        return list(self._latencies_ms)


def _finite(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
