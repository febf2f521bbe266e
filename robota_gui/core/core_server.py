"""The control core's side of the link to the window: answers the window's calls, pushes the
state it shows, and, when the window is gone (closed, crashed or killed), ends its session with
that reason, brings the robot to a stop and exits. `python -m robota_gui.core` runs it.

Every call is checked before anything runs: its target and name must be declared remote in
`core_surface`, and its arguments must fit the declared signature (`core_codec`); anything else
gets an error reply. A message that is not JSON (a pickle, say) is logged and dropped.

Threads: the reader (this module's `serve`) never blocks on the robot: keys, heartbeats and the
STOP are carried out at once; calls that may wait (a handshake, a scripted trial) run on a pool,
and teleop requests on one ordered worker so they keep their order (each call's `Lane`).
"""

from __future__ import annotations

import collections
import contextlib
import functools
import itertools
import logging
import os
import threading
import time
import types
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import Any, ClassVar

from robota_gui.core.control_core import ControlCore
from robota_gui.core.core_channel import ChannelEnd
from robota_gui.core.core_surface import CallSpec, Lane, spec_for
from robota_gui.core.core_wire import (
    PUSH_HZ,
    CoreStatus,
    JoystickStatus,
    Kind,
    MessageError,
    PushKind,
    Target,
    dumps,
    encode_error,
    encode_push,
    loads,
)
from robota_gui.core.launch_journal import LaunchJournal
from robota_gui.robot.interface import RobotError, RobotEvent, TrialResult
from robota_gui.teleop import SessionEndCause

log = logging.getLogger(__name__)

__all__ = ["CoreServer", "CoreStatus", "JoystickStatus"]


class CoreServer:
    """Serves one window over `channel` (either transport of `core_channel`)."""

    def __init__(
        self, core: ControlCore, channel: ChannelEnd, journal: LaunchJournal | None = None
    ) -> None:
        self.core = core
        self._journal = journal
        self._channel = channel
        self._send_lock = threading.Lock()
        self._events: collections.deque[RobotEvent] = collections.deque(maxlen=5000)
        self._unsubscribe = core.connection.subscribe(self._on_robot_event)
        self._pool = ThreadPoolExecutor(4, thread_name_prefix="core-call")
        self._ordered = ThreadPoolExecutor(1, thread_name_prefix="core-ordered")
        self._stop = threading.Event()
        self._wake = threading.Event()  # push now, before the next tick (a launch)
        self._is_shutdown_asked = False
        self._pads: dict[int, Any] = {}
        self._trial_lock = threading.Lock()
        self._pad_ids = itertools.count(1)
        self._publisher = threading.Thread(target=self._publish_loop, name="core-push", daemon=True)
        self.handlers: dict[tuple[Target, str], Callable[..., Any]] = {
            key: types.MethodType(fn, self) for key, fn in self.HANDLERS.items()
        }
        for method in ("set_axis", "set_button", "set_hat", "detach"):
            self.handlers[(Target.VIRTUAL_PAD, method)] = functools.partial(self._pad_call, method)
        self._objects: dict[Target, Callable[[], Any]] = {
            Target.CONNECTION: lambda: core.connection,
            Target.ROBOT: lambda: core.connection.robot,
            Target.SIMULATOR: lambda: core.connection.simulator,
            Target.TELEOP: lambda: core.teleop,
            Target.KEYBOARD: lambda: core.keyboard,
            Target.JOYSTICK: lambda: core.joystick,
            Target.ARBITER: lambda: core.arbiter,
            Target.WRITERS: lambda: core.writers,
        }

    # ----- the reader --------------------------------------------------------------------------
    def serve(self) -> None:
        """Answer the window until it says goodbye or goes away; then stop safely."""
        self._publisher.start()
        try:
            while not self._stop.is_set():
                try:
                    data = self._channel.recv()
                except (EOFError, OSError):
                    break
                self._on_message(data)
        finally:
            self._stop.set()
            self._publisher.join(timeout=2.0)
            if not self._is_shutdown_asked:
                self._on_window_lost()
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._ordered.shutdown(wait=True, cancel_futures=False)
            self._unsubscribe()
            self.core.close()
            self._channel.close()

    def _on_message(self, data: bytes) -> None:
        try:
            message = loads(data)
        except MessageError as exc:
            log.error("a message from the window that is not data was dropped: %s", exc)
            return
        kind = message[0]
        if kind not in (Kind.CALL, Kind.CAST) or len(message) != 6:
            log.error("a message from the window was dropped: %s", str(message)[:120])
            return
        _, call_id, target_name, method, args, kwargs = message
        wants_reply = kind == Kind.CALL
        if wants_reply and (type(call_id) is not int):
            log.error("a call from the window without a number was dropped: %r", call_id)
            return
        try:
            spec = spec_for(target_name, method)
            call_args, call_kwargs = spec.decode_args(args, kwargs)
        except (PermissionError, TypeError) as exc:  # not offered, or arguments that do not fit
            if wants_reply:
                self._send_quietly(dumps([Kind.REPLY, call_id, False, encode_error(exc)]))
            else:
                log.warning("a message from the window was refused: %s", exc)
            return

        def run() -> None:
            try:
                value = self._dispatch(spec, call_args, call_kwargs)
                reply = [Kind.REPLY, call_id, True, spec.returns.encode(value)]
            except BaseException as exc:  # every fault goes back to the caller, in words
                if wants_reply:
                    self._send_quietly(dumps([Kind.REPLY, call_id, False, encode_error(exc)]))
                else:
                    log.warning("%s failed: %s", spec, exc)
                return
            if wants_reply:
                self._send_quietly(dumps(reply))

        if spec.lane is Lane.IMMEDIATE:
            run()
        elif spec.lane is Lane.ORDERED:
            self._ordered.submit(run)
        else:
            self._pool.submit(run)

    def _dispatch(self, spec: CallSpec, args: list, kwargs: dict[str, Any]) -> Any:
        handler = self.handlers.get((spec.target, spec.name))
        if handler is not None:
            return handler(*args, **kwargs)
        obj = self._objects[spec.target]()
        if obj is None:
            raise RobotError("link_lost", f"No {spec.target} in the control core now.")
        try:
            return getattr(obj, spec.name)(*args, **kwargs)
        finally:
            if spec.target is Target.CONNECTION:
                self._note_launches()

    def _note_launches(self) -> None:
        """Have the robot note each teleoperated launch in the journal before it goes out."""
        robot = self.core.connection.robot
        if self._journal is not None and robot is not None:
            robot.before_launch = self._journal.note_launch

    # ----- the calls the core answers itself ---------------------------------------------------
    def _ping(self) -> str:
        return "pong"

    def _problems(self) -> list[str]:
        return list(self.core.problems)

    def _shutdown(self) -> None:
        self._is_shutdown_asked = True
        self._stop.set()

    def _start_session(self, handle: int | None, quota: int = 20, previous: tuple = ()) -> None:
        writer = None if handle is None else self.core.writers.get(handle)
        self.core.teleop.start_session(writer, quota, previous)

    def _end_session(
        self, timeout_s: float = 5.0, cause: SessionEndCause = SessionEndCause.OPERATOR
    ) -> bool:
        done = self.core.teleop.end_session(timeout_s, wait=True, cause=cause)
        return done.is_set()

    def _set_active_input(self, kind: str) -> None:
        source = self.core.joystick if kind == "joystick" else self.core.keyboard
        if source is None:
            raise ValueError("no joystick layer in the control core")
        self.core.teleop.set_active_input(source)

    # discard and reset_stop give a Future in the core: its outcome (or error) is the reply.
    def _discard(self, trial_index: int, reason: str) -> None:
        self.core.teleop.discard(trial_index, reason).result(timeout=10.0)

    def _reset_stop(self) -> None:
        self.core.teleop.reset_stop().result(timeout=10.0)

    def _set_bindings(self, bindings: Any) -> None:
        self.core.keyboard.bindings = bindings

    def _run_trial(self, *trial: Any) -> TrialResult:
        """`robot.run_trial(*trial)` (speed, delay, θ1, θ2, timeout: bound to the declaration)."""
        robot = self.core.connection.robot
        if robot is None:
            raise RobotError("link_lost", "No robot in the control core now.")
        # One scripted trial at a time, so the id announced is the one sent. The announcement
        # is written before the trial goes out: a core killed after the TRIAL left still
        # leaves its id in the window's end of the channel (data written stays readable).
        with self._trial_lock:
            announced = (robot.next_trial_id, *(float(x) for x in trial[:4]))
            self._send(encode_push(PushKind.IN_FLIGHT, announced))
            return robot.run_trial(*trial)

    def _replay_launches(self, trials: tuple) -> None:
        simulator = self.core.connection.simulator
        if simulator is None:
            raise RobotError("link_lost", "No simulator in the control core now.")
        simulator.replay_launches(trials)

    def _attach_pad(self, *args: Any, **kwargs: Any) -> tuple[int, int]:
        from robota_gui.inputs.virtual_joystick import VirtualJoystick

        pad_layer = self.core.joystick
        if pad_layer is None:
            raise ValueError("no joystick layer in the control core to plug a pad into")
        pad = VirtualJoystick.attach(*args, run_in_sdl=pad_layer.call_in_sdl_thread, **kwargs)
        handle = next(self._pad_ids)
        self._pads[handle] = pad
        return handle, pad.instance_id

    def _pad_call(self, method: str, handle: int, *args: Any) -> Any:
        pad = self._pads.get(handle)
        if pad is None:
            raise ValueError(f"no virtual pad {handle} in the control core")
        if method == "detach":
            del self._pads[handle]
        return getattr(pad, method)(*args)

    # ----- the publisher -----------------------------------------------------------------------
    #: The calls the core answers with a method of its own; every other call runs the method of
    #: the same name on its target's object (`_objects`).
    HANDLERS: ClassVar[dict[tuple[Target, str], Callable[..., Any]]] = {
        (Target.CORE, "ping"): _ping,
        (Target.CORE, "problems"): _problems,
        (Target.CORE, "shutdown"): _shutdown,
        (Target.TELEOP, "start_session"): _start_session,
        (Target.TELEOP, "end_session"): _end_session,
        (Target.TELEOP, "set_active_input"): _set_active_input,
        (Target.TELEOP, "discard"): _discard,
        (Target.TELEOP, "reset_stop"): _reset_stop,
        (Target.KEYBOARD, "set_bindings"): _set_bindings,
        (Target.ROBOT, "run_trial"): _run_trial,
        (Target.SIMULATOR, "replay_launches"): _replay_launches,
        (Target.VIRTUAL_PAD, "attach"): _attach_pad,
        # the method's name comes first (__init__ binds it)
        (Target.VIRTUAL_PAD, "set_axis"): _pad_call,
        (Target.VIRTUAL_PAD, "set_button"): _pad_call,
        (Target.VIRTUAL_PAD, "set_hat"): _pad_call,
        (Target.VIRTUAL_PAD, "detach"): _pad_call,
    }

    def _publish_loop(self) -> None:
        period_s = 1.0 / PUSH_HZ
        last_snapshot = None
        last_trials: tuple = ()
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                snap = self.core.teleop.snapshot()
                if snap.trials is not last_trials:
                    last_trials = snap.trials
                    self._send(encode_push(PushKind.TRIALS, last_trials))
                if snap is not last_snapshot:
                    last_snapshot = snap
                    self._send(encode_push(PushKind.TELEOP, replace(snap, trials=())))
                events = []
                while self._events:
                    events.append(self._events.popleft())
                if events:
                    self._send(encode_push(PushKind.EVENTS, tuple(events)))
                self._send(encode_push(PushKind.STATUS, self._status()))
            except (OSError, EOFError, ValueError):
                return  # the window is gone: the reader sees it too
            except Exception as exc:  # a display fault must not stop the pushes for good
                log.exception("building the window's state failed")
                self._send_quietly(encode_push(PushKind.PROBLEM, f"control core: {exc}"))
            next_t += period_s
            delay = next_t - time.monotonic()
            if delay > 0:
                self._wake.wait(delay)
                self._wake.clear()
            else:
                next_t = time.monotonic()

    def _on_robot_event(self, event: RobotEvent) -> None:
        self._events.append(event)
        if event.kind == "launched":
            # A teleoperated launch has no id for the robot to be asked about later: the window
            # hears of it at once, so a core killed now still leaves the launch behind.
            self._wake.set()

    def _status(self) -> CoreStatus:
        core = self.core
        conn = core.connection
        robot = conn.robot
        stats = None
        if robot is not None:
            try:
                stats = robot.stats()
            except Exception:  # stats must never break the display
                stats = None
        pad = core.joystick
        pad_status = None
        if pad is not None:
            pad_status = JoystickStatus(
                pad.name, pad.state, pad.devices(), pad.latest(), pad.profile, pad.pump_hz
            )
        active = "joystick" if pad is not None and core.teleop.active_input is pad else "keyboard"
        return CoreStatus(
            t_s=time.monotonic(),
            port=conn.port,
            is_connected=conn.is_connected,
            identity=robot.identity if robot is not None else None,
            latest_state=robot.latest_state() if robot is not None else None,
            stats=stats,
            has_robot=robot is not None,
            has_simulator=conn.simulator is not None,
            owner=core.arbiter.owner,
            active_input=active,
            joystick=pad_status,
            pid=os.getpid(),
        )

    def _send(self, data: bytes) -> None:
        with self._send_lock:
            self._channel.send(data)

    def _send_quietly(self, data: bytes) -> None:
        with contextlib.suppress(OSError, EOFError, ValueError):
            self._send(data)

    # ----- the window is gone --------------------------------------------------------------------
    def _on_window_lost(self) -> None:
        """The window went away without saying goodbye: the trial in flight is saved as aborted
        with that reason, the session stays open to be resumed, and the robot stops."""
        core = self.core
        snap = core.teleop.snapshot()
        log.warning("the window is gone; ending its session and stopping the robot")
        if snap.is_session_active:
            done = core.teleop.end_session(10.0, wait=True, cause=SessionEndCause.WINDOW_LOST)
            if not done.is_set():
                log.error("the session did not end within 10 s of the window going away")
        core.writers.release_all()
        robot = core.connection.robot
        if robot is not None and robot.is_connected:
            try:
                robot.stop_motion()
            except Exception as exc:  # the link may be gone too: the robot's watchdog stops it
                log.warning("could not stop the robot after the window went away: %s", exc)
