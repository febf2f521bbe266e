"""Composition root: config -> devices -> store -> window. Widgets never construct devices."""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace

from robota_gui.config import Config, load_config


def effective_config(args: argparse.Namespace) -> Config:
    config = load_config(getattr(args, "config", None))
    if getattr(args, "port", None):
        config = replace(config, robot=replace(config.robot, port=args.port))
    if getattr(args, "sessions", None):
        config = replace(config, sessions=replace(config.sessions, root=args.sessions))
    return config


def run_gui(args: argparse.Namespace) -> int:
    """Open the main window; returns the Qt exit code."""
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    config = effective_config(args)

    from PySide6.QtWidgets import QApplication

    from robota_gui.gui.main_window import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("Robota Workbench")
    app.setOrganizationName("RobotaLab")
    window = MainWindow(config=config)
    window.show()
    return app.exec()
