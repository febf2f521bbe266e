"""Composition root: config -> devices -> store -> window. Widgets never construct devices;
they receive `AppServices`, which is also how tests hand in a simulator or a temporary folder.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from robota_gui.config import Config, RobotConfig, load_config_reporting
from robota_gui.inputs import KeyboardInput, ProfileStore, PygameJoystick
from robota_gui.inputs.mapping import default_profile_dir
from robota_gui.robot.connection import RobotConnection
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.storage import SessionStore, StorageError
from robota_gui.teleop import TeleopLoop, TeleopSettings

log = logging.getLogger(__name__)

#: The window's icon, shipped in the package (the .desktop file names it without extension).
ICON_NAME = "robota-workbench.svg"


@dataclass
class AppServices:
    """Everything the window works with, built once and closed once."""

    config: Config
    store: SessionStore
    connection: RobotConnection
    arbiter: ControlArbiter
    keyboard: KeyboardInput
    joystick: PygameJoystick | None
    profiles: ProfileStore
    problems: list[str] = field(default_factory=list)  # start-up problems to show the operator
    teleop: TeleopLoop | None = None  # the human-session control loop (runs while the app runs)
    #: Where the window keeps its remembered settings (INI file); None keeps them in memory only
    #: (tests), so a test never touches the operator's settings.
    settings_path: Path | None = None

    def close(self) -> None:
        if self.teleop is not None:
            self.teleop.stop()
        if self.joystick is not None:
            self.joystick.stop()
        self.connection.disconnect()


def teleop_settings(config: Config) -> TeleopSettings:
    """The teleop loop's settings from the [teleop] configuration section."""
    return TeleopSettings(
        control_hz=float(config.teleop.control_hz),
    )


def connection_options(robot: RobotConfig) -> dict[str, Any]:
    """RobotConnection's keyword arguments: the whole [robot] section, each field once (a
    field RobotConnection does not take fails loudly at start instead of being dropped)."""
    options = {f.name: getattr(robot, f.name) for f in fields(robot) if f.name != "port"}
    options["timeout_s"] = options.pop("command_timeout_s")
    return options


def build_services(
    config: Config,
    *,
    profile_dir: Path | None = None,
    use_joystick: bool = True,
    settings_path: Path | None = None,
    start_teleop: bool = True,
) -> AppServices:
    """Build the devices and the store (nothing connects yet: the window does that off the GUI
    thread). A joystick layer that cannot start is a problem in words, not a crash."""
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    problems: list[str] = []
    store = SessionStore(config.sessions.root_path)
    try:
        store.remove_leftovers()  # a crash while creating a session leaves a hidden folder
    except StorageError as exc:
        problems.append(f"Could not tidy the sessions folder: {exc}")
    connection = RobotConnection(config.robot.port, **connection_options(config.robot))
    profiles = ProfileStore(profile_dir or default_profile_dir())
    keyboard = KeyboardInput(timeout_ms=config.teleop.input_timeout_ms)
    joystick = None
    if use_joystick:
        joystick = PygameJoystick(profiles, timeout_ms=config.teleop.input_timeout_ms)
        try:
            joystick.start()
        except Exception as exc:  # SDL missing or refusing: play on with the keyboard
            problems.append(f"Joysticks are unavailable ({exc}); the keyboard still works.")
            joystick = None
    arbiter = ControlArbiter()
    keyboard.start()
    inputs = [joystick, keyboard] if joystick is not None else [keyboard]
    teleop = TeleopLoop(connection, inputs, arbiter=arbiter, settings=teleop_settings(config))
    if not (joystick is not None and joystick.devices()):
        teleop.set_active_input(keyboard)
    if start_teleop:
        teleop.start()
    return AppServices(
        config=config,
        store=store,
        connection=connection,
        arbiter=arbiter,
        keyboard=keyboard,
        joystick=joystick,
        profiles=profiles,
        problems=problems,
        teleop=teleop,
        settings_path=settings_path,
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


def run_gui(args: argparse.Namespace) -> int:
    """Open the main window, connecting to the configured robot (the built-in simulator unless
    told otherwise); returns the Qt exit code."""
    # An unknown setting (a typo, or a file from a newer version) must not keep the window
    # shut: it opens, and says so on its status bar and in the log.
    config, config_notes = effective_config_reporting(args)
    for note in config_notes:
        log.warning("%s", note)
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
    services = build_services(config, settings_path=settings_path)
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
