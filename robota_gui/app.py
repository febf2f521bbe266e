"""Composition root: config -> devices -> store -> window. Widgets never construct devices;
they receive `AppServices` (built in `robota_gui.services`, below the window, which is also how
tests hand in a simulator or a temporary folder).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from robota_gui.config import Config, load_config_reporting
from robota_gui.core.core_client import lower_gui_thread_priority
from robota_gui.core.core_wire import CoreGone

# Where callers (tests, benchmarks, tools) have always found them.
from robota_gui.services import SEPARATE_CORE_ENV, AppServices, build_services

__all__ = [
    "ICON_NAME",
    "SEPARATE_CORE_ENV",
    "AppServices",
    "build_services",
    "effective_config_reporting",
    "freeze_startup_objects",
    "run_gui",
    "services_for_window",
]

log = logging.getLogger(__name__)

#: The window's icon, shipped in the package (the .desktop file names it without extension).
ICON_NAME = "robota-workbench.svg"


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
        from robota_gui.gui.widget_map import install_from_environment

        widget_map = install_from_environment(app)  # the real-window test's eyes; off unless set
        freeze_startup_objects()
        if signalled:  # asked to stop while starting up
            QTimer.singleShot(0, window.close_without_asking)
        print("robota-gui: window open (closing it, or Ctrl-C here, ends the app)", file=sys.stderr)
        code = app.exec()
        del widget_map
        return code
    finally:
        services.close()
        collector.stop()
