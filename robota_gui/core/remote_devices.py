"""The window's facades of the control core's objects, with the surface of the in-process ones
(`RobotConnection`, `SerialRobot`, `TeleopLoop`, `KeyboardInput`, `PygameJoystick`,
`ControlArbiter`, `SessionWriter`), so a tab works the same with the core in this process or in
its own. Reads come from the state the core pushes (they never block); commands are calls.

Each facade derives from the proxy `core_surface` generates from its surface's declaration:
the remote calls are those methods; what a facade writes itself is what the declaration marks
local (`FACADES` maps each surface to its facade, for the surface test). A generated proxy is a
class made at import time, which mypy cannot follow as a base: hence each `ignore[misc]` on
those bases (the proxies' signatures are checked by the surface test instead).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import replace
from pathlib import Path
from typing import Any

from robota_gui.core import core_surface as surface
from robota_gui.core.core_client import CoreProcess
from robota_gui.core.core_wire import CoreGone, Target
from robota_gui.inputs import KeyboardInput
from robota_gui.inputs.interface import StrikeTrigger
from robota_gui.inputs.keyboard_input import KeyBindings
from robota_gui.robot.control_arbiter import ControlArbiter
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

#: How long a facade waits for the core's pushed state to show a change it just made.
_STATUS_WAIT_S = 2.0
#: How long after choosing an input the core's state may still show the old one.
_SETTLE_S = 0.1
#: How long a call that lost its core waits for the restarted one (start and reconnect).
_RESTART_WAIT_S = 60.0
#: How often a reconciliation is tried again when the restarted core dies as well.
_N_RECONCILE_TRIES = 3
#: The cause recorded for a trial in flight when its control core died (docs/data-format.md);
#: the driver's reconciliation starts its words with it too (`SerialRobot.reconcile_trial`).
CORE_DIED = "the control core died during the trial"
#: A trial whose command never reached the robot: not started (no row, run it again).
CORE_DIED_UNSENT = "not started: the control core died before the trial reached the robot"
CORE_LOST_REFUSAL = "CORE_LOST"


class RemoteRobot(surface.proxy_class(surface.RobotCalls)):  # type: ignore[misc]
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
        return self._link.call(Target.CONNECTION, "connect", None)  # the declared wait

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

    def run_trial(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        timeout_s: float = 5.0,
    ) -> TrialResult:
        """As `Robot.run_trial`, riding out a core that dies mid-trial (as the driver rides
        out a link cut): the restarted core, connected back to the robot, asks the robot about
        the trial the dead one announced (by its id). It returns the robot's record (its true
        outcome, or aborted with the cause), or a not-started result when the trial never
        reached the robot. One caller at a time (the arbiter's owner)."""
        link = self._link
        generation = link.n_restarts
        link.clear_in_flight()
        try:
            return super().run_trial(speed, delay_ms, theta1_deg, theta2_deg, timeout_s)
        except CoreGone:
            if link.is_closing:
                raise
            is_back = link.wait_restarted(generation, _RESTART_WAIT_S)
            if not is_back and link.n_restarts == generation and link.is_alive:
                raise  # the core is there but did not answer in time: it did not die
        commanded = (speed, delay_ms, theta1_deg, theta2_deg)
        announced = link.in_flight(generation)
        if not is_back:  # no new core reached the robot: what it did cannot be read
            return self._unreadable(announced, commanded, "no new control core reached it")
        seen_ms = link.robot_ms_at_death(generation)
        return self._reconciled(announced, commanded, timeout_s, seen_ms)

    @staticmethod
    def _unreadable(
        announced: tuple[int, float, float, float, float] | None,
        commanded: tuple[float, float, float, float],
        why: str,
    ) -> TrialResult:
        """The dead core's trial when the robot cannot be asked: not started if it was never
        sent, else aborted, the robot having maybe launched it (never guessed either way)."""
        nan = math.nan
        v, dt, t1, t2 = commanded
        if announced is None:
            return TrialResult(
                0, nan, nan, nan, nan, "aborted", "none", CORE_DIED_UNSENT,
                commanded_speed=v, commanded_delay_ms=dt,
                commanded_theta1_deg=t1, commanded_theta2_deg=t2,
                is_started=False, refusal=CORE_LOST_REFUSAL,
            )  # fmt: skip
        return TrialResult(
            announced[0], nan, nan, nan, nan, "aborted", "none",
            f"{CORE_DIED}; the robot may have launched ({why})",
            commanded_speed=v, commanded_delay_ms=dt,
            commanded_theta1_deg=t1, commanded_theta2_deg=t2,
        )  # fmt: skip

    def _reconciled(
        self,
        announced: tuple[int, float, float, float, float] | None,
        commanded: tuple[float, float, float, float],
        timeout_s: float,
        seen_robot_ms: float | None,
    ) -> TrialResult:
        if announced is None:  # the dead core never sent it: nothing launched
            return self._unreadable(None, commanded, "")
        for _ in range(_N_RECONCILE_TRIES):
            generation = self._link.n_restarts
            try:
                result = super().reconcile_trial(*announced, timeout_s, seen_robot_ms=seen_robot_ms)
            except CoreGone:  # the new core died too: ride that out as well
                if not self._link.wait_restarted(generation, _RESTART_WAIT_S):
                    break
                continue
            except RobotError as exc:  # no robot in the new core: its fate cannot be read
                return self._unreadable(announced, commanded, exc.message)
            if not result.is_started:
                return replace(result, reason=CORE_DIED_UNSENT, refusal=CORE_LOST_REFUSAL)
            if result.outcome == "aborted" and not result.reason.startswith(CORE_DIED):
                why = f" ({result.reason})" if result.reason else ""  # the robot's: watchdog
                return replace(result, reason=f"{CORE_DIED}{why}")
            return result
        return self._unreadable(announced, commanded, "the control core kept dying")


class RemoteSimulator(surface.proxy_class(surface.SimulatorCalls)):  # type: ignore[misc]
    """The built-in simulator in the core: its fault-injection buttons."""

    def __init__(self, link: CoreProcess) -> None:
        self._link = link


class RemoteConnection(surface.proxy_class(surface.ConnectionCalls)):  # type: ignore[misc]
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

    @property
    def is_reconnecting(self) -> bool:
        """The core died and its successor is being connected back to the robot."""
        return self._link.is_reconnecting

    @property
    def reconnect_error(self) -> str:
        return self._link.restore_error

    def connect(self, port: str | None = None) -> RobotIdentity:
        identity = super().connect(port)
        wanted = port or self.port
        # The next pushed state shows the robot, so `robot` is set once this returns.
        self._link.wait_status(lambda s: s.has_robot and s.port == wanted, 5.0)
        return identity

    def disconnect(self) -> None:
        super().disconnect()
        self._link.wait_status(lambda s: not s.has_robot, 5.0)

    def close(self) -> None:
        self.disconnect()

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        return self._link.subscribe_events(callback)


class RemoteKeyboard(KeyboardInput):
    """The keyboard as the window sees it: the key state is kept here too (for the window's
    own drawing and bindings), and every key, release and heartbeat goes to the core's
    keyboard, which the control loop reads (its freshness is judged there)."""

    def __init__(self, link: CoreProcess, **kwargs: Any) -> None:
        self._core: Any = None
        super().__init__(**kwargs)
        self._core = surface.proxy_class(surface.KeyboardCalls)()
        self._core._link = link

    @property
    def bindings(self) -> KeyBindings:
        return self._bindings

    @bindings.setter
    def bindings(self, value: KeyBindings) -> None:
        if self._core is not None:
            self._core.set_bindings(value)  # checked here first: a wrong value raises here
        self._bindings = value

    def set_bindings(self, bindings: KeyBindings) -> None:
        self.bindings = bindings

    def press(self, key: str) -> bool:
        if self._core is not None:
            self._core.press(key)
        return super().press(key)

    def release(self, key: str) -> bool:
        if self._core is not None:
            self._core.release(key)
        return super().release(key)

    def release_all(self) -> None:
        if self._core is not None:
            self._core.release_all()
        super().release_all()

    def heartbeat(self) -> None:
        if self._core is not None:
            self._core.heartbeat()
        super().heartbeat()


class RemoteJoystick(surface.proxy_class(surface.JoystickCalls)):  # type: ignore[misc]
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
        return RemoteVirtualPad.attach(self._link, n_axes, n_buttons, **kwargs)

    @property
    def preferred_trigger(self) -> StrikeTrigger:
        return StrikeTrigger.DEFLECTION  # as PygameJoystick's: a pad strikes by deflection

    def set_profile(self, profile: Any, *, save: bool = True) -> Any:
        return self._shown(super().set_profile(profile, save=save))

    def calibrate_neutral(self, *, save: bool = True) -> Any:
        return self._shown(super().calibrate_neutral(save=save))

    def _shown(self, profile: Any) -> Any:
        """Wait until the pushed state shows `profile`, so `profile` reads it back."""
        self._link.wait_status(
            lambda s: s.joystick is not None and s.joystick.profile == profile, _STATUS_WAIT_S
        )
        return profile


class RemoteVirtualPad:
    """An SDL virtual pad plugged into the core's joystick layer (tests, demos, benchmarks):
    the surface of `VirtualJoystick`, each call naming the pad by its handle."""

    def __init__(self, core: Any, handle: int, instance_id: int, n_axes: int, n_buttons: int):
        self._core = core
        self._handle: int | None = handle
        self.instance_id = instance_id
        self.n_axes, self.n_buttons = n_axes, n_buttons

    @classmethod
    def attach(
        cls, link: CoreProcess, n_axes: int = 6, n_buttons: int = 12, **kwargs: Any
    ) -> RemoteVirtualPad:
        """Plug a new pad into the core's joystick layer (`VirtualJoystick.attach` there)."""
        core = surface.proxy_class(surface.VirtualPadCalls)()
        core._link = link
        handle, instance_id = core.attach(n_axes, n_buttons, **kwargs)
        return cls(core, handle, instance_id, n_axes, n_buttons)

    @property
    def is_attached(self) -> bool:
        return self._handle is not None

    def set_axis(self, axis: int, value: float) -> None:
        self._core.set_axis(self._handle, axis, value)

    def set_button(self, button: int, is_pressed: bool) -> None:
        self._core.set_button(self._handle, button, is_pressed)

    def set_hat(self, hat: int, x: int, y: int) -> None:
        self._core.set_hat(self._handle, hat, x, y)

    def detach(self) -> None:
        handle, self._handle = self._handle, None
        if handle is not None:
            self._core.detach(handle)


class RemoteArbiter(surface.proxy_class(surface.ArbiterCalls)):  # type: ignore[misc]
    """The core's `ControlArbiter`: who drives the robot is decided in one place, there."""

    def __init__(self, link: CoreProcess) -> None:
        self._link = link

    @property
    def owner(self) -> str | None:
        status = self._link.status
        return status.owner if status is not None else None

    def acquire(self, who: str) -> None:
        super().acquire(who)
        self._link.note_owner(who, is_held=True)  # given back to a restarted core
        self._link.wait_status(lambda s: s.owner == who, _STATUS_WAIT_S)

    def release(self, who: str) -> None:
        super().release(who)
        self._link.note_owner(who, is_held=False)
        # Reads come from the pushed state: wait for one that shows the release.
        self._link.wait_status(lambda s: s.owner != who, _STATUS_WAIT_S)

    lease = ControlArbiter.lease  # acquire and release (these) around a block


class RemoteSessionWriter:
    """A session writer held by the core; the window names it by handle."""

    handle: int
    meta: SessionMeta
    path: Path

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


class RemoteWriters(surface.proxy_class(surface.WritersCalls)):  # type: ignore[misc]
    """Opens human-session writers in the core (`SessionStore.create`/`resume` there)."""

    def __init__(self, link: CoreProcess) -> None:
        self._link = link

    def create(self, meta: SessionMeta) -> RemoteSessionWriter:
        return RemoteSessionWriter(self._link, *super().create(meta))

    def resume(self, session_id: str) -> RemoteSessionWriter:
        return RemoteSessionWriter(self._link, *super().resume(session_id))


class RemoteTeleop(surface.proxy_class(surface.TeleopCalls)):  # type: ignore[misc]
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
        super().start_session(handle, int(quota), tuple(previous))

    def end_session(
        self,
        timeout_s: float = 5.0,
        *,
        wait: bool = True,
        cause: SessionEndCause = SessionEndCause.OPERATOR,
    ) -> threading.Event:
        done = threading.Event()
        future = super().end_session(timeout_s, cause)
        future.add_done_callback(lambda _f: done.set())
        if wait:
            done.wait(timeout_s + 5.0)
        return done

    def label(self, outcome: str, reason: str = "") -> None:
        if outcome not in ("hit", "miss"):
            raise ValueError("label must be hit or miss")
        super().label(outcome, reason)

    def set_active_input(self, source: Any) -> None:
        kind = "joystick" if source is self._joystick and source is not None else "keyboard"
        self._chosen = (source, time.monotonic())
        super().set_active_input(kind)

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

    def set_settings(self, settings: TeleopSettings) -> Future[Any]:
        self.settings = settings
        return super().set_settings(settings)


#: The window's facade of each surface (None: the core's own calls, made by `CoreProcess`).
FACADES: dict[type, type | None] = {
    surface.CoreCalls: None,
    surface.ConnectionCalls: RemoteConnection,
    surface.RobotCalls: RemoteRobot,
    surface.SimulatorCalls: RemoteSimulator,
    surface.TeleopCalls: RemoteTeleop,
    surface.KeyboardCalls: RemoteKeyboard,
    surface.JoystickCalls: RemoteJoystick,
    surface.VirtualPadCalls: RemoteVirtualPad,
    surface.ArbiterCalls: RemoteArbiter,
    surface.WritersCalls: RemoteWriters,
    surface.SessionWriterView: RemoteSessionWriter,
}
