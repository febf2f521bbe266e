"""`AppServices`, everything the window works with, and `build_services`, which builds it from
the configuration. Qt-free and below `robota_gui.gui`: the widgets receive their services from
here, never from `robota_gui.app` (the composition root, which imports the window).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robota_gui.config import Config
from robota_gui.core.control_core import ControlCore, CoreOptions, teleop_settings
from robota_gui.core.core_client import CoreProcess
from robota_gui.inputs import KeyboardInput, ProfileStore
from robota_gui.inputs.mapping import default_profile_dir
from robota_gui.storage import SessionStore

#: Set to 1 to build the services with the control core in its own process by default.
SEPARATE_CORE_ENV = "ROBOTA_SEPARATE_CORE"


@dataclass
class AppServices:
    """Everything the window works with, built once and closed once. With a separate control
    core (`core` set) the devices are facades of the core's objects (robota_gui.core)."""

    config: Config
    store: SessionStore
    connection: Any  # RobotConnection, or RemoteConnection with a separate core
    arbiter: Any  # ControlArbiter or RemoteArbiter
    keyboard: KeyboardInput
    joystick: Any  # PygameJoystick, RemoteJoystick or None
    profiles: ProfileStore
    problems: list[str] = field(default_factory=list)  # start-up problems to show the operator
    teleop: Any = None  # TeleopLoop or RemoteTeleop: the human-session control loop
    #: Where the window keeps its remembered settings (INI file); None keeps them in memory only
    #: (tests), so a test never touches the operator's settings.
    settings_path: Path | None = None
    #: Opens human-session writers (`create(meta)`, `resume(id)`): the store itself, or the
    #: core, which then holds them.
    session_writers: Any = None
    core: CoreProcess | None = None  # the control core process, when it runs apart
    inline_core: ControlCore | None = None

    def __post_init__(self) -> None:
        if self.session_writers is None:
            self.session_writers = self.store

    def close(self) -> None:
        if self.core is not None:
            self.core.close()
            return
        if self.inline_core is not None:
            self.inline_core.close()
            return
        if self.teleop is not None:
            self.teleop.stop()
        if self.joystick is not None:
            self.joystick.stop()
        self.connection.disconnect()


def build_services(
    config: Config,
    *,
    profile_dir: Path | None = None,
    use_joystick: bool = True,
    settings_path: Path | None = None,
    start_teleop: bool = True,
    separate_core: bool | None = None,
) -> AppServices:
    """Build the devices and the store (nothing connects yet: the window does that off the GUI
    thread). `separate_core` runs the robot link, the control loop and the human-session
    writers in their own process (the app's way); otherwise in this one (tests, tools). None
    reads `ROBOTA_SEPARATE_CORE` (1: apart), so a test suite can run either way."""
    if separate_core is None:
        separate_core = os.environ.get(SEPARATE_CORE_ENV, "") == "1"
    options = CoreOptions(
        config=config,
        profile_dir=profile_dir,
        use_joystick=use_joystick,
        start_teleop=start_teleop,
    )
    if not separate_core:
        core = ControlCore(options)
        return AppServices(
            config=config,
            store=core.store,
            connection=core.connection,
            arbiter=core.arbiter,
            keyboard=core.keyboard,
            joystick=core.joystick,
            profiles=core.profiles,
            problems=list(core.problems),
            teleop=core.teleop,
            settings_path=settings_path,
            inline_core=core,
        )
    from robota_gui.core.remote_devices import (
        RemoteArbiter,
        RemoteConnection,
        RemoteJoystick,
        RemoteKeyboard,
        RemoteTeleop,
        RemoteWriters,
    )

    link = CoreProcess(options)
    keyboard = RemoteKeyboard(link, timeout_ms=config.teleop.input_timeout_ms)
    keyboard.start()
    joystick = RemoteJoystick(link) if link.status and link.status.joystick else None
    teleop = RemoteTeleop(link, teleop_settings(config), keyboard, joystick)
    return AppServices(
        config=config,
        store=SessionStore(config.sessions.root_path),
        connection=RemoteConnection(link, config.robot.port),
        arbiter=RemoteArbiter(link),
        keyboard=keyboard,
        joystick=joystick,
        profiles=ProfileStore(profile_dir or default_profile_dir()),
        problems=list(link.problems),
        teleop=teleop,
        settings_path=settings_path,
        session_writers=RemoteWriters(link),
        core=link,
    )
