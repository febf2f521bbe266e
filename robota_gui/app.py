"""Composition root: config -> devices -> store -> window. Widgets never construct devices;
they receive `AppServices`, which is also how tests hand in a simulator or a temporary folder.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from robota_gui.config import Config, load_config_reporting
from robota_gui.core.control_core import (
    ControlCore,
    CoreOptions,
    teleop_settings,
)
from robota_gui.core.core_client import CoreProcess, lower_gui_thread_priority
from robota_gui.core.core_wire import CoreGone
from robota_gui.inputs import KeyboardInput, ProfileStore
from robota_gui.inputs.mapping import default_profile_dir
from robota_gui.storage import SessionStore

log = logging.getLogger(__name__)

#: Set to 1 to build the services with the control core in its own process by default.
SEPARATE_CORE_ENV = "ROBOTA_SEPARATE_CORE"

#: The window's icon, shipped in the package (the .desktop file names it without extension).
ICON_NAME = "robota-workbench.svg"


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


def freeze_startup_objects() -> None:
    """Move everything built at start-up out of the garbage collector's view. A full collection
    over the Qt/pyqtgraph/numpy start-up objects takes tens of ms and, holding the GIL, stalls
    the GUI and the control loop; the objects live as long as the app anyway."""
    import gc

    gc.collect()
    gc.freeze()


def effective_config_reporting(args: argparse.Namespace) -> tuple[Config, list[str]]:
    """The configuration with the command line's --port and --sessions on top, and the
    unknown settings as notes for the window (bad values raise ConfigError)."""
    config, notes = load_config_reporting(getattr(args, "config", None))
    if getattr(args, "port", None):
        config = replace(config, robot=replace(config.robot, port=args.port))
    if getattr(args, "sessions", None):
        config = replace(config, sessions=replace(config.sessions, root=args.sessions))
    return config, notes


def services_for_window(
    config: Config,
    settings_path: Path | None,
    *,
    build: Callable[..., AppServices] = build_services,
) -> AppServices:
    """The window's services: the control core in its own process, or, when that process
    cannot start, in the window's (said on the status bar). ``build`` is `build_services`
    (a test passes one whose separate core fails)."""
    try:
        services = build(config, settings_path=settings_path, separate_core=True)
    except (CoreGone, OSError) as exc:
        # Still a working app: the core in this process (as before it had one of its own).
        log.error("the control core process did not start (%s); running it in the window", exc)
        services = build(config, settings_path=settings_path, separate_core=False)
        services.problems.append(
            f"The control core could not start in its own process ({exc}); it runs inside the "
            "window, so a busy window can now delay the robot."
        )
    else:
        # The core (started above, from a thread of normal priority) keeps the robot safe and
        # the trials whole; on a busy machine the window's painting is what should wait.
        lower_gui_thread_priority()
    return services


def run_gui(args: argparse.Namespace) -> int:
    """Open the main window, connecting to the configured robot (the built-in simulator unless
    told otherwise); returns the Qt exit code."""
    # An unknown setting (a typo, or a file from a newer version) must not keep the window
    # shut: it opens, and says so on its status bar and in the log.
    config, config_notes = effective_config_reporting(args)
    for note in config_notes:
        log.warning("%s", note)
    from robota_gui.learning.blas import one_blas_thread

    one_blas_thread()  # before any thread starts: the learner's and the grid's products are small
    import signal

    # Ctrl-C in the terminal (or a SIGTERM) closes the window as its close button does, so
    # every tab saves and stops; left to Python it raised KeyboardInterrupt inside whichever
    # Qt callback was running, printed a traceback and left the window open.
    window_box: list = []
    signalled: list[int] = []

    def close_on_signal(signum: int, _frame: object) -> None:
        signalled.append(signum)
        if window_box:
            QTimer.singleShot(0, window_box[0].close_without_asking)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, close_on_signal)

    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from robota_gui.gui.main_window import MainWindow
    from robota_gui.gui.platform_check import (
        desktop_libraries_message,
        missing_desktop_libraries,
    )
    from robota_gui.gui.settings_store import SettingsStore, default_settings_path

    missing = [] if QApplication.instance() is not None else missing_desktop_libraries()
    if missing:  # Qt would abort the process with a message that names no package
        print(desktop_libraries_message(missing), file=sys.stderr)
        return 2
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("Robota Workbench")
    app.setOrganizationName("RobotaLab")
    app.setDesktopFileName("robota-workbench")  # matches resources/linux/*.desktop
    from importlib import resources

    from PySide6.QtGui import QIcon

    with resources.as_file(resources.files("robota_gui") / "icons" / ICON_NAME) as icon_path:
        app.setWindowIcon(QIcon(str(icon_path)))
    from robota_gui.gui.gui_gc import GuiThreadCollector

    # Before any thread starts: cycles are then only ever collected on the GUI thread.
    collector = GuiThreadCollector(app)
    settings_path = default_settings_path()
    remembered = SettingsStore(settings_path)
    # Remembered choices apply unless the command line names them.
    if not getattr(args, "sessions", None) and remembered.sessions_folder:
        config = replace(config, sessions=replace(config.sessions, root=remembered.sessions_folder))
    if not getattr(args, "port", None) and remembered.last_port:
        config = replace(config, robot=replace(config.robot, port=remembered.last_port))
    services = services_for_window(config, settings_path)
    services.problems.extend(f"Settings: {note}." for note in config_notes)
    try:
        window = MainWindow(services)
        window_box.append(window)
        window.show()
        freeze_startup_objects()
        if signalled:  # asked to stop while starting up
            QTimer.singleShot(0, window.close_without_asking)
        print("robota-gui: window open (closing it, or Ctrl-C here, ends the app)", file=sys.stderr)
        return app.exec()
    finally:
        services.close()
        collector.stop()
