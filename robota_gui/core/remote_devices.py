"""The window's facades of the control core's objects, with the surface of the in-process ones
(`RobotConnection`, `SerialRobot`, `TeleopLoop`, `KeyboardInput`, `PygameJoystick`,
`ControlArbiter`, `SessionWriter`), so a tab works the same with the core in this process or in
its own. Reads come from the state the core pushes (they never block); commands are calls.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import replace
from pathlib import Path
from typing import Any

from robota_gui.core.core_client import CoreProcess
from robota_gui.core.core_wire import Target
from robota_gui.inputs import KeyboardInput
from robota_gui.inputs.keyboard_input import KeyBindings
from robota_gui.robot.interface import (
    LinkStats,
    RobotError,
    RobotEvent,
    RobotIdentity,
    RobotState,
    TrialResult,
)
from robota_gui.storage import SessionMeta, TrialRecord
from robota_gui.teleop import SessionEndCause, TeleopSettings, TeleopSnapshot

log = logging.getLogger(__name__)

#: A handshake may take several retries on a noisy link (docs/protocol.md section 4).
CONNECT_TIMEOUT_S = 60.0
#: The simulator's fault buttons the core offers (no arguments).
_SIMULATOR_BUTTONS = (
    "reboot",
    "trip_watchdog",
    "press_estop_button",
    "maintenance",
    "disconnect",
    "restore",
)
#: How long a facade waits for the core's pushed state to show a change it just made.
_STATUS_WAIT_S = 2.0
#: How long after choosing an input the core's state may still show the old one.
_SETTLE_S = 0.1


def _log_failure(what: str) -> Callable[[Future[Any]], None]:
    def done(future: Future[Any]) -> None:
        exc = future.exception()
        if exc is not None:
            log.warning("%s failed in the control core: %s", what, exc)

    return done


class RemoteRobot:
    """The core's robot. Commands block until the robot answered (through the core)."""

    def __init__(self, link: CoreProcess) -> None:
        self._link = link

    @property
    def identity(self) -> RobotIdentity | None:
        status = self._link.status
        return status.identity if status is not None else None

    @property
    def is_connected(self) -> bool:
        status = self._link.status
        return status is not None and status.is_connected

    def connect(self) -> RobotIdentity:
        return self._link.call(Target.CONNECTION, "connect", timeout_s=CONNECT_TIMEOUT_S)

    def disconnect(self) -> None:
        self._link.call(Target.CONNECTION, "disconnect")

    def latest_state(self) -> RobotState | None:
        status = self._link.status
        return status.latest_state if status is not None else None

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        return self._link.subscribe_events(callback)

    def stats(self) -> LinkStats:
        status = self._link.status
        if status is None or status.stats is None:
            return LinkStats(None, 0.0, 0, 0, "no robot")
        return status.stats

    def _call(self, method: str, *args: Any, timeout_s: float = 30.0) -> Any:
        return self._link.call(Target.ROBOT, method, *args, timeout_s=timeout_s)

    def home(self) -> None:
        self._call("home")

    def stream_setpoint(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        return self._call("stream_setpoint", theta1_deg, theta2_deg)

    def stop_motion(self) -> None:
        self._call("stop_motion")

    def launch(self, speed: float) -> float:
        return self._call("launch", speed)

    def start_strike(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        return self._call("start_strike", theta1_deg, theta2_deg)

    def run_trial(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        timeout_s: float = 5.0,
    ) -> TrialResult:
        # The core's driver has its own timeout and reconciliation; ours only guards against a
        # core that went away in the middle (then CoreGone, a RobotError, is raised).
        return self._call(
            "run_trial",
            speed,
            delay_ms,
            theta1_deg,
            theta2_deg,
            timeout_s,
            timeout_s=timeout_s + 30,
        )

    def emergency_stop(self) -> None:
        self._call("emergency_stop")

    def reset_stop(self) -> None:
        self._call("reset_stop")

    def query_state(self) -> RobotState:
        return self._call("query_state")

    def set_telemetry_rate(self, hz: int) -> int:
        return self._call("set_telemetry_rate", hz)

    def maintenance(self) -> None:
        self._call("maintenance")


class RemoteSimulator:
    """The built-in simulator in the core: its fault-injection buttons."""

    def __init__(self, link: CoreProcess) -> None:
        self._link = link

    def __getattr__(self, name: str) -> Callable[..., Any]:
        if name not in _SIMULATOR_BUTTONS:
            raise AttributeError(f"the simulator in the control core has no {name!r} here")
        return lambda: self._link.call(Target.SIMULATOR, name)

    def set_faults(self, faults: Any = None, **changes: Any) -> Any:
        return self._link.call(Target.SIMULATOR, "set_faults", faults, **changes)

    def replay_launches(self, trials: Any) -> None:
        self._link.call(Target.SIMULATOR, "replay_launches", list(trials), timeout_s=120.0)


class RemoteConnection:
    """The core's `RobotConnection`. `robot` is None while the core has none."""

    def __init__(self, link: CoreProcess, port: str) -> None:
        self._link = link
        self._port = port
        self._robot = RemoteRobot(link)
        self._simulator = RemoteSimulator(link)

    @property
    def port(self) -> str:
        status = self._link.status
        return status.port if status is not None else self._port

    @property
    def robot(self) -> RemoteRobot | None:
        status = self._link.status
        return self._robot if status is not None and status.has_robot else None

    @property
    def simulator(self) -> RemoteSimulator | None:
        status = self._link.status
        return self._simulator if status is not None and status.has_simulator else None

    @property
    def is_connected(self) -> bool:
        return self._robot.is_connected

    def connect(self, port: str | None = None) -> RobotIdentity:
        identity = self._link.call(Target.CONNECTION, "connect", port, timeout_s=CONNECT_TIMEOUT_S)
        wanted = port or self.port
        # The next pushed state shows the robot, so `robot` is set once this returns.
        self._link.wait_status(lambda s: s.has_robot and s.port == wanted, 5.0)
        return identity

    def disconnect(self) -> None:
        self._link.call(Target.CONNECTION, "disconnect")
        self._link.wait_status(lambda s: not s.has_robot, 5.0)

    close = disconnect

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        return self._link.subscribe_events(callback)


class RemoteKeyboard(KeyboardInput):
    """The keyboard as the window sees it: the key state is kept here too (for the window's
    own drawing and bindings), and every key, release and heartbeat goes to the core's
    keyboard, which the control loop reads (its freshness is judged there)."""

    def __init__(self, link: CoreProcess, **kwargs: Any) -> None:
        self._link: CoreProcess | None = None
        super().__init__(**kwargs)
        self._link = link

    @property
    def bindings(self) -> KeyBindings:
        return self._bindings

    @bindings.setter
    def bindings(self, value: KeyBindings) -> None:
        self._bindings = value
        if self._link is not None:
            self._link.cast(Target.KEYBOARD, "set_bindings", value)

    def press(self, key: str) -> bool:
        if self._link is not None:
            self._link.cast(Target.KEYBOARD, "press", key)
        return super().press(key)

    def release(self, key: str) -> bool:
        if self._link is not None:
            self._link.cast(Target.KEYBOARD, "release", key)
        return super().release(key)

    def release_all(self) -> None:
        if self._link is not None:
            self._link.cast(Target.KEYBOARD, "release_all")
        super().release_all()

    def heartbeat(self) -> None:
        if self._link is not None:
            self._link.cast(Target.KEYBOARD, "heartbeat")
        super().heartbeat()


class RemoteJoystick:
    """The core's joystick layer (pygame runs in the core, so a stalled window cannot hide an
    unplug from the control loop)."""

    def __init__(self, link: CoreProcess) -> None:
        self._link = link

    def _status(self) -> Any:
        status = self._link.status
        return status.joystick if status is not None else None

    @property
    def name(self) -> str:
        pad = self._status()
        return pad.name if pad is not None else "Joystick"

    @property
    def state(self) -> str:
        pad = self._status()
        return pad.state if pad is not None else "Joystick layer not running"

    @property
    def is_running(self) -> bool:
        return self._status() is not None

    @property
    def profile(self) -> Any:
        pad = self._status()
        return pad.profile if pad is not None else None

    @property
    def pump_hz(self) -> float:
        pad = self._status()
        return pad.pump_hz if pad is not None else 0.0

    def devices(self) -> tuple[Any, ...]:
        pad = self._status()
        return pad.devices if pad is not None else ()

    def latest(self) -> Any:
        pad = self._status()
        if pad is None:
            raise RobotError("link_lost", "The joystick layer is not running.")
        return pad.latest

    def drain_events(self) -> list[Any]:
        return []  # events are the control loop's, in the core

    def start(self) -> None:
        pass

    def stop(self) -> None:
        pass

    def attach_virtual_pad(
        self, n_axes: int = 6, n_buttons: int = 12, **kwargs: Any
    ) -> RemoteVirtualPad:
        """Plug an SDL virtual pad into the core's joystick layer (see `VirtualJoystick`)."""
        return RemoteVirtualPad(self._link, n_axes, n_buttons, **kwargs)

    def select_device(self, guid: str | None) -> None:
        self._link.call(Target.JOYSTICK, "select_device", guid)

    def set_profile(self, profile: Any, *, save: bool = True) -> Any:
        return self._shown(self._link.call(Target.JOYSTICK, "set_profile", profile, save=save))

    def calibrate_neutral(self, *, save: bool = True) -> Any:
        return self._shown(self._link.call(Target.JOYSTICK, "calibrate_neutral", save=save))

    def _shown(self, profile: Any) -> Any:
        """Wait until the pushed state shows `profile`, so `profile` reads it back."""
        self._link.wait_status(
            lambda s: s.joystick is not None and s.joystick.profile == profile, _STATUS_WAIT_S
        )
        return profile


class RemoteVirtualPad:
    """An SDL virtual pad plugged into the core's joystick layer (tests, demos, benchmarks):
    the surface of `VirtualJoystick`."""

    def __init__(self, link: CoreProcess, n_axes: int, n_buttons: int, **kwargs: Any) -> None:
        self._link = link
        self.n_axes, self.n_buttons = n_axes, n_buttons
        self._handle: int | None
        self._handle, self.instance_id = link.call(
            Target.VIRTUAL_PAD, "attach", n_axes, n_buttons, **kwargs
        )

    @property
    def is_attached(self) -> bool:
        return self._handle is not None

    def set_axis(self, axis: int, value: float) -> None:
        self._link.call(Target.VIRTUAL_PAD, "set_axis", self._handle, axis, value)

    def set_button(self, button: int, is_pressed: bool) -> None:
        self._link.call(Target.VIRTUAL_PAD, "set_button", self._handle, button, is_pressed)

    def set_hat(self, hat: int, x: int, y: int) -> None:
        self._link.call(Target.VIRTUAL_PAD, "set_hat", self._handle, hat, x, y)

    def detach(self) -> None:
        handle, self._handle = self._handle, None
        if handle is not None:
            self._link.call(Target.VIRTUAL_PAD, "detach", handle)


class RemoteArbiter:
    """The core's `ControlArbiter`: who drives the robot is decided in one place, there."""

    def __init__(self, link: CoreProcess) -> None:
        self._link = link

    @property
    def owner(self) -> str | None:
        status = self._link.status
        return status.owner if status is not None else None

    def acquire(self, who: str) -> None:
        self._link.call(Target.ARBITER, "acquire", who)
        self._link.wait_status(lambda s: s.owner == who, _STATUS_WAIT_S)

    def release(self, who: str) -> None:
        self._link.call(Target.ARBITER, "release", who)
        # Reads come from the pushed state: wait for one that shows the release.
        self._link.wait_status(lambda s: s.owner != who, _STATUS_WAIT_S)


class RemoteSessionWriter:
    """A session writer held by the core; the window names it by handle."""

    def __init__(self, link: CoreProcess, handle: int, meta: SessionMeta, path: Path) -> None:
        self._link = link
        self.handle = handle
        self.meta = meta
        self.path = path
        self._is_finished = False
        # The core that holds the writer: one started again after a crash does not know it.
        self._generation = link.n_restarts

    @property
    def session_id(self) -> str:
        return self.meta.session_id

    @property
    def is_orphaned(self) -> bool:
        """The core that held this writer is gone (it was started again): the session was
        left open on disk, to be resumed, and this handle names nothing any more."""
        return self._link.n_restarts != self._generation

    @property
    def is_closed(self) -> bool:
        return self._is_finished

    def close(self) -> None:
        self._finish(keep_open=False)

    def release(self) -> None:
        self._finish(keep_open=True)

    def _finish(self, *, keep_open: bool) -> None:
        if self._is_finished:
            return
        self._is_finished = True
        if self.is_orphaned:  # its core saved what it had and left the session open
            return
        self._link.call(Target.WRITERS, "finish", self.handle, keep_open=keep_open)


class RemoteWriters:
    """Opens human-session writers in the core (`SessionStore.create`/`resume` there)."""

    def __init__(self, link: CoreProcess) -> None:
        self._link = link

    def create(self, meta: SessionMeta) -> RemoteSessionWriter:
        return RemoteSessionWriter(self._link, *self._link.call(Target.WRITERS, "create", meta))

    def resume(self, session_id: str) -> RemoteSessionWriter:
        return RemoteSessionWriter(
            self._link, *self._link.call(Target.WRITERS, "resume", session_id)
        )


class RemoteTeleop:
    """The core's `TeleopLoop`: the same requests, and `snapshot()` from the pushed state."""

    def __init__(
        self,
        link: CoreProcess,
        settings: TeleopSettings,
        keyboard: RemoteKeyboard,
        joystick: RemoteJoystick | None,
    ) -> None:
        self._link = link
        self.settings = settings
        self._keyboard = keyboard
        self._joystick = joystick
        self._chosen: Any = None  # the input asked for, until the core's state shows it
        self._cache: tuple[Any, Any, TeleopSnapshot] | None = None
        self._lock = threading.Lock()

    # lifecycle: the loop runs in the core as long as the core runs
    def start(self) -> None:
        pass

    def stop(self) -> None:
        pass

    @property
    def is_running(self) -> bool:
        return self._link.is_alive

    def snapshot(self) -> TeleopSnapshot:
        snap, trials = self._link.teleop_snapshot, self._link.trials
        with self._lock:
            cache = self._cache
            if cache is not None and cache[0] is snap and cache[1] is trials:
                return cache[2]
            full = replace(snap, trials=trials)
            self._cache = (snap, trials, full)
            return full

    def start_session(
        self, writer: Any, quota: int = 20, previous: Sequence[TrialRecord] = ()
    ) -> None:
        if quota < 1:
            raise ValueError("the trial quota must be at least 1")
        handle = None if writer is None else writer.handle
        self._link.call(Target.TELEOP, "start_session", handle, int(quota), tuple(previous))

    def end_session(
        self,
        timeout_s: float = 5.0,
        *,
        wait: bool = True,
        cause: SessionEndCause = SessionEndCause.OPERATOR,
    ) -> threading.Event:
        done = threading.Event()
        future = self._link.call_async(
            Target.TELEOP, "end_session", timeout_s=timeout_s, cause=str(cause)
        )
        future.add_done_callback(lambda _f: done.set())
        future.add_done_callback(_log_failure("ending the session"))
        if wait:
            done.wait(timeout_s + 5.0)
        return done

    def _request(self, method: str, *args: Any) -> Future[Any]:
        future = self._link.call_async(Target.TELEOP, method, *args)
        future.add_done_callback(_log_failure(method))
        return future

    def label(self, outcome: str, reason: str = "") -> None:
        if outcome not in ("hit", "miss"):
            raise ValueError("label must be hit or miss")
        self._request("label", outcome, reason)

    def hold_review(self) -> None:
        self._request("hold_review")

    def accept_outcome(self) -> None:
        self._request("accept_outcome")

    def discard(self, trial_index: int, reason: str) -> Future[None]:
        return self._request("discard", trial_index, reason)

    def emergency_stop(self, reason: str = "STOP pressed") -> None:
        self._request("emergency_stop", reason)

    def reset_stop(self) -> Future[None]:
        return self._request("reset_stop")

    def set_active_input(self, source: Any) -> None:
        kind = "joystick" if source is self._joystick and source is not None else "keyboard"
        self._chosen = (source, time.monotonic())
        self._request("set_active_input", kind)

    @property
    def active_input(self) -> Any:
        status = self._link.status
        in_core: Any = self._keyboard
        if status is not None and status.active_input == "joystick" and self._joystick:
            in_core = self._joystick
        chosen = self._chosen
        # Until the core's pushed state is newer than the request, the choice just made is
        # the answer (both processes read the same monotonic clock).
        if chosen is not None and (status is None or status.t_s < chosen[1] + _SETTLE_S):
            return chosen[0]
        return in_core

    @property
    def inputs(self) -> tuple[Any, ...]:
        return (self._joystick, self._keyboard) if self._joystick else (self._keyboard,)

    def set_settings(self, settings: TeleopSettings) -> None:
        self.settings = settings
        self._request("set_settings", settings)
