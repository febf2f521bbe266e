"""The control core's side of the link to the window: answers the window's calls, pushes the
state it shows, and, when the window is gone (closed, crashed or killed), ends its session with
that reason, brings the robot to a stop and exits. `python -m robota_gui.core` runs it.

Threads: the reader (this module's `serve`) never blocks on the robot: keys, heartbeats and the
STOP are carried out at once; calls that may wait (a handshake, a scripted trial) run on a pool,
and teleop requests on one ordered worker so they keep their order.
"""

from __future__ import annotations

import collections
import contextlib
import itertools
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

from robota_gui.core.control_core import ControlCore
from robota_gui.core.core_wire import ALLOWED_CALLS, PUSH_HZ, PushKind, Target
from robota_gui.robot.interface import LinkStats, RobotEvent, RobotIdentity, RobotState
from robota_gui.teleop import SessionEndCause

log = logging.getLogger(__name__)

#: Calls carried out on the reader thread itself: they never block, and the STOP must not
#: wait behind a handshake or a trial.
_IMMEDIATE = {
    (Target.TELEOP, "emergency_stop"),
    (Target.CORE, "ping"),
    (Target.CORE, "shutdown"),
}
#: Calls kept in the order they were sent (one worker): what a tab asks of a session.
_ORDERED = {
    Target.TELEOP,
    Target.KEYBOARD,
    Target.ARBITER,
    Target.WRITERS,
    Target.JOYSTICK,
    Target.VIRTUAL_PAD,
}


@dataclass(frozen=True)
class JoystickStatus:
    name: str
    state: str
    devices: tuple[Any, ...]
    latest: Any
    profile: Any
    pump_hz: float


@dataclass(frozen=True)
class CoreStatus:
    """What the window shows of the core's devices, as of `t_s` (core's monotonic clock)."""

    t_s: float
    port: str
    is_connected: bool
    identity: RobotIdentity | None
    latest_state: RobotState | None
    stats: LinkStats | None
    has_robot: bool
    has_simulator: bool
    owner: str | None
    active_input: str  # "keyboard" or "joystick"
    joystick: JoystickStatus | None
    pid: int


class CoreServer:
    """Serves one window over `conn` (a `multiprocessing.connection.Connection`)."""

    def __init__(self, core: ControlCore, conn: Any) -> None:
        self.core = core
        self._conn = conn
        self._send_lock = threading.Lock()
        self._events: collections.deque[RobotEvent] = collections.deque(maxlen=5000)
        self._unsubscribe = core.connection.subscribe(self._events.append)
        self._pool = ThreadPoolExecutor(4, thread_name_prefix="core-call")
        self._ordered = ThreadPoolExecutor(1, thread_name_prefix="core-ordered")
        self._stop = threading.Event()
        self._is_shutdown_asked = False
        self._pads: dict[int, Any] = {}
        self._pad_ids = itertools.count(1)
        self._publisher = threading.Thread(target=self._publish_loop, name="core-push", daemon=True)

    # ----- the reader --------------------------------------------------------------------------
    def serve(self) -> None:
        """Answer the window until it says goodbye or goes away; then stop safely."""
        self._publisher.start()
        try:
            while not self._stop.is_set():
                try:
                    message = self._conn.recv()
                except (EOFError, OSError):
                    break
                self._on_message(message)
        finally:
            self._stop.set()
            self._publisher.join(timeout=2.0)
            if not self._is_shutdown_asked:
                self._on_window_lost()
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._ordered.shutdown(wait=True, cancel_futures=False)
            self._unsubscribe()
            self.core.close()
            self._conn.close()

    def _on_message(self, message: Any) -> None:
        try:
            kind, call_id, target_name, method, args, kwargs = message
            target = Target(target_name)
        except (TypeError, ValueError) as exc:
            log.error("a malformed message from the window was ignored: %r (%s)", message, exc)
            return
        wants_reply = kind == "call"

        def run() -> None:
            try:
                value = self._dispatch(target, method, args, kwargs)
            except BaseException as exc:  # every fault goes back to the caller, in words
                if wants_reply:
                    self._send(("reply", call_id, False, _picklable_error(exc)))
                else:
                    log.warning("%s.%s failed: %s", target, method, exc)
                return
            if wants_reply:
                self._send(("reply", call_id, True, value))

        if (target, method) in _IMMEDIATE or (target is Target.KEYBOARD and not wants_reply):
            run()
        elif target in _ORDERED:
            self._ordered.submit(run)
        else:
            self._pool.submit(run)

    def _dispatch(self, target: Target, method: str, args: tuple, kwargs: dict) -> Any:
        if method not in ALLOWED_CALLS[target]:
            raise PermissionError(f"the control core does not accept {target}.{method}")
        core = self.core
        if target is Target.CORE:
            if method == "shutdown":
                self._is_shutdown_asked = True
                self._stop.set()
                return None
            return core.problems if method == "problems" else "pong"
        if target is Target.TELEOP:
            return self._teleop_call(method, args, kwargs)
        if target is Target.KEYBOARD and method == "set_bindings":
            core.keyboard.bindings = args[0]
            return None
        if target is Target.WRITERS:
            return getattr(core.writers, method)(*args, **kwargs)
        if target is Target.VIRTUAL_PAD:
            return self._virtual_pad_call(method, args, kwargs)
        obj = {
            Target.CONNECTION: core.connection,
            Target.ROBOT: core.connection.robot,
            Target.SIMULATOR: core.connection.simulator,
            Target.KEYBOARD: core.keyboard,
            Target.JOYSTICK: core.joystick,
            Target.ARBITER: core.arbiter,
        }[target]
        if obj is None:
            from robota_gui.robot.interface import RobotError

            raise RobotError("link_lost", f"No {target} in the control core now.")
        value = getattr(obj, method)(*args, **kwargs)
        if target is Target.CONNECTION and method == "connect":
            return value  # RobotIdentity
        return value

    def _virtual_pad_call(self, method: str, args: tuple, kwargs: dict) -> Any:
        from robota_gui.inputs.virtual_joystick import VirtualJoystick

        pad_layer = self.core.joystick
        if pad_layer is None:
            raise ValueError("no joystick layer in the control core to plug a pad into")
        if method == "attach":
            pad = VirtualJoystick.attach(*args, run_in_sdl=pad_layer.call_in_sdl_thread, **kwargs)
            handle = next(self._pad_ids)
            self._pads[handle] = pad
            return handle, pad.instance_id
        handle, *rest = args
        pad = self._pads[handle]
        if method == "detach":
            del self._pads[handle]
        return getattr(pad, method)(*rest, **kwargs)

    def _teleop_call(self, method: str, args: tuple, kwargs: dict) -> Any:
        teleop = self.core.teleop
        if method == "start_session":
            handle, quota, previous = args
            writer = None if handle is None else self.core.writers.get(handle)
            return teleop.start_session(writer, quota, previous)
        if method == "set_active_input":
            source = self.core.joystick if args[0] == "joystick" else self.core.keyboard
            if source is None:
                raise ValueError("no joystick layer in the control core")
            return teleop.set_active_input(source)
        if method == "end_session":
            cause = SessionEndCause(kwargs.get("cause", SessionEndCause.OPERATOR))
            done = teleop.end_session(kwargs.get("timeout_s", 5.0), wait=True, cause=cause)
            return done.is_set()
        value = getattr(teleop, method)(*args, **kwargs)
        if method in ("discard", "reset_stop"):
            return value.result(timeout=10.0)  # a Future: its outcome (or error) is the reply
        return value

    # ----- the publisher -----------------------------------------------------------------------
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
                    self._send(("push", PushKind.TRIALS, last_trials))
                if snap is not last_snapshot:
                    last_snapshot = snap
                    self._send(("push", PushKind.TELEOP, replace(snap, trials=())))
                events = []
                while self._events:
                    events.append(self._events.popleft())
                if events:
                    self._send(("push", PushKind.EVENTS, events))
                self._send(("push", PushKind.STATUS, self._status()))
            except (OSError, EOFError, ValueError):
                return  # the window is gone: the reader sees it too
            except Exception as exc:  # a display fault must not stop the pushes for good
                log.exception("building the window's state failed")
                self._send_quietly(("push", PushKind.PROBLEM, f"control core: {exc}"))
            next_t += period_s
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = time.monotonic()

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
        import os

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

    def _send(self, message: tuple) -> None:
        with self._send_lock:
            self._conn.send(message)

    def _send_quietly(self, message: tuple) -> None:
        with contextlib.suppress(OSError, EOFError, ValueError):
            self._send(message)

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


def _picklable_error(exc: BaseException) -> BaseException:
    """`exc` if it survives pickling (RobotError, StorageError, ValueError...), else a
    RuntimeError with its words."""
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")
