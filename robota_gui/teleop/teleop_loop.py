"""`TeleopLoop`: the control-loop thread of a human session (no Qt here).

A trial as "Learning from Failed Demonstrations in Unreliable Systems" (section I-A) describes
it: the volunteer picks a launch speed on the colour bar and presses the switch; the right arm
hits the catapult; the stick then starts the left arm's constant-speed swing towards the angles
it points at. ΔT (launch to strike onset) is measured on the robot clock.

This module is the thread and the public requests: on every tick (`control_hz`) `step` feeds
the queued requests, the robot's events, the input and the time to the parts that each do one
job, and publishes an immutable `TeleopSnapshot` the GUI pulls on a timer. Nothing here blocks
the caller on robot I/O except `run_trials`. The parts:

- `trial_machine`: the states and transitions, as data;
- `safety_policy`: input gaps, swing stops, the ball passing and late strikes, pure;
- `robot_events`: the robot's reports folded into the trial, and what is left to do;
- `trial_commit`: the commit path (the storage thread, the session's rows);
- `request_table`: what each queued `RequestKind` does;
- `input_handling`: the input's samples and events;
- `trial_controller`: carrying out all of their decisions (every robot motion command of a
  human session, holding the `ControlArbiter` lease);
- `teleop_types`, `trial_records`: the data shared with callers, and a trial's row.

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
import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any

from robota_gui.inputs.interface import InputEvent, InputSource
from robota_gui.robot.interface import JointLimits, RobotEvent
from robota_gui.storage import SessionWriter, TrialRecord
from robota_gui.teleop.request_table import RequestHandlers
from robota_gui.teleop.teleop_types import (
    LINK_LOST_MESSAGE,
    NO_STRIKE_REASON,
    STATES,
    TELEOP_OWNER,
    FixedRobot,
    RequestKind,
    RobotSlot,
    SessionEndCause,
    SwingStop,
    TeleopSettings,
    TeleopSnapshot,
)
from robota_gui.teleop.trial_machine import Transition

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


class TeleopLoop(RequestHandlers):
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
        super().__init__(
            slot,
            inputs,
            arbiter=arbiter,
            settings=settings,
            limits=limits,
            clock=clock,
            on_trial=on_trial,
        )
        self._robot_events: collections.deque[RobotEvent] = collections.deque(maxlen=10_000)
        self._unsubscribe = slot.subscribe(self._robot_events.append)
        self._thread: threading.Thread | None = None
        self._stop_flag = threading.Event()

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
        self._on_connection(robot, connected, now)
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

    def command_latencies_ms(self) -> list[float]:
        """Input-to-command latencies of launches and strikes (for benchmarks)."""
        return list(self._latencies_ms)
