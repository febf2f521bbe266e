"""`ControlCore`: the objects that keep the robot safe and the data whole (the robot link, the
teleop control loop with its safety policy, the trial writers, the controller arbiter and the
input devices), built and closed together. No Qt here.

The window uses it either in its own process (`robota_gui.core.core_client`, the app's way:
a stalled window cannot starve it) or, for tests and tools, in the same process.
"""

from __future__ import annotations

import itertools
import logging
import math
import os
import threading
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from robota_gui.config import Config, RobotConfig
from robota_gui.inputs import KeyboardInput, ProfileStore, PygameJoystick
from robota_gui.inputs.interface import InputSource
from robota_gui.inputs.mapping import default_profile_dir
from robota_gui.robot.connection import RobotConnection
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.storage import (
    SessionMeta,
    SessionStore,
    SessionWriter,
    StorageError,
    TrialRecord,
)
from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop import TeleopLoop, TeleopSettings

log = logging.getLogger(__name__)


def teleop_settings(config: Config) -> TeleopSettings:
    """The teleop loop's settings from the [teleop] configuration section."""
    return TeleopSettings(
        control_hz=float(config.teleop.control_hz),
        input_loss_abort_ms=float(config.teleop.input_loss_abort_ms),
        stall_allowance_ms=float(config.teleop.stall_allowance_ms),
    )


def connection_options(robot: RobotConfig) -> dict[str, Any]:
    """RobotConnection's keyword arguments: the whole [robot] section, each field once (a
    field RobotConnection does not take fails loudly at start instead of being dropped)."""
    options = {f.name: getattr(robot, f.name) for f in fields(robot) if f.name != "port"}
    options["timeout_s"] = options.pop("command_timeout_s")
    return options


@dataclass(frozen=True)
class CoreOptions:
    """How a core is built (picklable: it is handed to the core process)."""

    config: Config
    profile_dir: Path | None = None
    use_joystick: bool = True
    start_teleop: bool = True
    #: RobotConnection options over the [robot] section's (headless runs: the simulator's
    #: wear model, a telemetry rate of their own).
    robot_options: tuple[tuple[str, Any], ...] = ()


class ControlCore:
    """Builds the devices, the store and the teleop loop (nothing connects yet: connecting
    blocks, so the window asks for it off its GUI thread). A joystick layer that cannot start
    is a problem in words, not a crash."""

    def __init__(self, options: CoreOptions) -> None:
        config = options.config
        self.config = config
        os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        self.problems: list[str] = []
        self.store = SessionStore(config.sessions.root_path)
        try:
            self.store.remove_leftovers()  # a crash while creating a session leaves a hidden folder
        except StorageError as exc:
            self.problems.append(f"Could not tidy the sessions folder: {exc}")
        self.connection = RobotConnection(
            config.robot.port, **{**connection_options(config.robot), **dict(options.robot_options)}
        )
        self.profiles = ProfileStore(options.profile_dir or default_profile_dir())
        self.keyboard = KeyboardInput(timeout_ms=config.teleop.input_timeout_ms)
        self.joystick: PygameJoystick | None = None
        if options.use_joystick:
            joystick = PygameJoystick(self.profiles, timeout_ms=config.teleop.input_timeout_ms)
            try:
                joystick.start()
                self.joystick = joystick
            except Exception as exc:  # SDL missing or refusing: play on with the keyboard
                self.problems.append(
                    f"Joysticks are unavailable ({exc}); the keyboard still works."
                )
        self.arbiter = ControlArbiter()
        self.keyboard.start()
        inputs: list[InputSource] = [self.keyboard]
        if self.joystick is not None:
            inputs.insert(0, self.joystick)
        self.teleop = TeleopLoop(
            self.connection, inputs, arbiter=self.arbiter, settings=teleop_settings(config)
        )
        if not (self.joystick is not None and self.joystick.devices()):
            self.teleop.set_active_input(self.keyboard)
        if options.start_teleop:
            self.teleop.start()
        self.writers = WriterTable(self.store)

    def close(self) -> None:
        """Stop the loop (a trial in flight is saved first), the pad and the link."""
        self.teleop.stop()
        if self.joystick is not None:
            self.joystick.stop()
        self.writers.release_all()
        self.connection.disconnect()


#: The words of a human trial in flight when its control core died (docs/data-format.md).
CORE_LOST_WORDS = (
    "the control core died during the trial; the ball was launched, its outcome is unknown"
)


@dataclass(frozen=True)
class LostTrial:
    """A human trial in flight when its control core died, as the window last saw it (the
    core's pushed state and robot events): recorded by the next core as aborted. Its
    teleoperated launch has no id, so the robot keeps no record to ask for (docs/protocol.md
    section 5): what the robot reported before the death is all there is."""

    started_at: str
    ended_at: str
    speed: float  # the LAUNCHED event's v; nan when the window saw none
    commanded_speed: float  # the speed on the colour bar
    delay_ms: float  # the STRIKE_STARTED event's dt; nan without a strike
    theta1_deg: float
    theta2_deg: float
    aim_theta1_deg: float
    aim_theta2_deg: float
    t_launch_ms: float | None
    t_strike_ms: float | None
    state: str  # the trial's state last pushed: launched, striking or outcome
    robot_outcome: str | None  # an outcome the dead core had but had not committed
    input_name: str
    strike_trigger: str
    n_trials_seen: int  # the session's trials the window had seen committed

    def fields(self) -> dict[str, Any]:
        """`SessionWriter.append_trial`'s keyword values for the aborted trial."""
        is_struck = math.isfinite(self.delay_ms)
        extra: dict[str, object] = {
            "t_launch_ms": self.t_launch_ms,
            "t_strike_ms": self.t_strike_ms if is_struck else None,
            "is_struck": is_struck,
            "robot_outcome": self.robot_outcome,
            "input": self.input_name,
            "strike_trigger": self.strike_trigger,
            "commanded_speed": self.commanded_speed,
            "aim_theta1_deg": self.aim_theta1_deg,
            "aim_theta2_deg": self.aim_theta2_deg,
            "state_at_death": self.state,
            "abort_cause": str(AbortCause.CORE_LOST),
            "aborted_by": str(AbortedBy.SYSTEM),
        }
        if not math.isfinite(self.speed):
            extra["is_launch_unconfirmed"] = True
        return dict(
            started_at=self.started_at,
            ended_at=self.ended_at,
            speed=self.speed,
            delay_ms=self.delay_ms if is_struck else math.nan,
            theta1_deg=self.theta1_deg if is_struck else math.nan,
            theta2_deg=self.theta2_deg if is_struck else math.nan,
            outcome="aborted",
            outcome_source="none",
            reason=CORE_LOST_WORDS,
            extra=extra,
        )


class WriterTable:
    """The session writers a core holds for its client, by handle (a client names a writer by
    its handle; the `SessionWriter` with its lock and open file never leaves the core)."""

    def __init__(self, store: SessionStore) -> None:
        self.store = store
        self._lock = threading.Lock()
        self._writers: dict[int, SessionWriter] = {}
        self._ids = itertools.count(1)

    def create(self, meta: SessionMeta) -> tuple[int, SessionMeta, Path]:
        return self._add(self.store.create(meta))

    def resume(self, session_id: str) -> tuple[int, SessionMeta, Path]:
        return self._add(self.store.resume(session_id))

    def get(self, handle: int) -> SessionWriter:
        with self._lock:
            writer = self._writers.get(handle)
        if writer is None:
            raise StorageError(f"no open session writer {handle} (the control core restarted?)")
        return writer

    def finish(self, handle: int, *, keep_open: bool) -> None:
        """Close the session (or let go of it, `keep_open`, to be resumed later)."""
        with self._lock:
            writer = self._writers.pop(handle, None)
        if writer is None:
            return
        if keep_open:
            writer.release()
        else:
            writer.close()

    def record_lost_trial(self, session_id: str, trial: LostTrial) -> TrialRecord | None:
        """Append the trial a dead core had in flight to its session (left open on disk by the
        dead core), and leave the session open again, for the window to resume. None when the
        dead core committed it after all (its last push came before its commit)."""
        writer = self.store.resume(session_id)
        try:
            if self._was_committed(session_id, trial):
                return None
            record = writer.append_trial(**trial.fields())
        finally:
            writer.release()
        log.warning(
            "session %s: trial %d recorded as aborted: the control core died during it",
            session_id,
            record.trial_index,
        )
        return record

    def _was_committed(self, session_id: str, trial: LostTrial) -> bool:
        trials = self.store.load(session_id).trials
        if trial.t_launch_ms is not None:
            return any(t.extra.get("t_launch_ms") == trial.t_launch_ms for t in trials)
        return len(trials) > trial.n_trials_seen

    def release_all(self) -> None:
        """Let go of every writer without closing its session (it stays open to resume)."""
        with self._lock:
            writers, self._writers = list(self._writers.values()), {}
        for writer in writers:
            try:
                writer.release()
            except StorageError as exc:
                log.error("releasing session %s failed: %s", writer.session_id, exc)

    def _add(self, writer: SessionWriter) -> tuple[int, SessionMeta, Path]:
        with self._lock:
            handle = next(self._ids)
            self._writers[handle] = writer
        return handle, writer.meta, writer.path
