"""The request table of the human-session loop: what each `RequestKind` another thread
queues does, carried out on the loop thread (`TeleopLoop.step` drains the queue first on
every tick). `REQUEST_TABLE` maps each kind to its handler; every kind has one
(tests/teleop/test_request_table.py checks it).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from robota_gui.inputs.interface import InputSource
from robota_gui.robot.interface import Robot, RobotError
from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop.input_handling import InputHandlers
from robota_gui.teleop.teleop_types import (
    END_CAUSES,
    TELEOP_OWNER,
    RequestKind,
    SessionEndCause,
    TeleopSettings,
)
from robota_gui.teleop.trial_machine import TrialEvent, TrialState


class RequestHandlers(InputHandlers):
    """The handlers of the queued requests, each `(robot, now, *args)`."""

    def _handle_request(
        self, kind: RequestKind, args: tuple[Any, ...], robot: Robot | None, now: float
    ) -> None:
        REQUEST_TABLE[kind](self, robot, now, *args)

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


#: Each request kind and its handler (called with the loop, the robot, the tick's time, args).
REQUEST_TABLE: dict[RequestKind, Callable[..., None]] = {
    RequestKind.START_SESSION: RequestHandlers._on_start_session,
    RequestKind.END_SESSION: RequestHandlers._on_end_session,
    RequestKind.LABEL: RequestHandlers._on_label_request,
    RequestKind.HOLD_REVIEW: RequestHandlers._on_hold_review,
    RequestKind.ACCEPT: RequestHandlers._on_accept,
    RequestKind.DISCARD: RequestHandlers._on_discard,
    RequestKind.ESTOP: RequestHandlers._on_estop_request,
    RequestKind.RESET_STOP: RequestHandlers._on_reset_stop,
    RequestKind.RESET_DONE: RequestHandlers._on_reset_done,
    RequestKind.SET_INPUT: RequestHandlers._on_set_input,
    RequestKind.SETTINGS: RequestHandlers._on_settings,
    RequestKind.ERROR: RequestHandlers._on_error,
    RequestKind.SHUTDOWN: RequestHandlers._on_shutdown,
}
