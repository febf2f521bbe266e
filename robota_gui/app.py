"""Composition root: config -> devices -> store -> window. Widgets never construct devices;
they receive `AppServices`, which is also how tests hand in a simulator or a temporary folder.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

from robota_gui.config import Config, load_config
from robota_gui.inputs import KeyboardInput, ProfileStore, PygameJoystick
from robota_gui.inputs.mapping import default_profile_dir
from robota_gui.robot.connection import RobotConnection
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.storage import SessionStore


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

    def close(self) -> None:
        if self.joystick is not None:
            self.joystick.stop()
        self.connection.disconnect()


def build_services(
    config: Config,
    *,
    profile_dir: Path | None = None,
    use_joystick: bool = True,
) -> AppServices:
    """Build the devices and the store (nothing connects yet: the window does that off the GUI
    thread). A joystick layer that cannot start is a problem in words, not a crash."""
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    problems: list[str] = []
    store = SessionStore(config.sessions.root_path)
    rc = config.robot
    connection = RobotConnection(
        rc.port,
        baudrate=rc.baudrate,
        timeout_s=rc.command_timeout_s,
        telemetry_hz=rc.telemetry_hz,
        sim_seed=rc.sim_seed,
        sim_wear_per_launch=rc.sim_wear_per_launch,
        sim_realtime=rc.sim_realtime,
    )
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
    return AppServices(
        config=config,
        store=store,
        connection=connection,
        arbiter=ControlArbiter(),
        keyboard=keyboard,
        joystick=joystick,
        profiles=profiles,
        problems=problems,
    )


def effective_config(args: argparse.Namespace) -> Config:
    config = load_config(getattr(args, "config", None))
    if getattr(args, "port", None):
        config = replace(config, robot=replace(config.robot, port=args.port))
    if getattr(args, "sessions", None):
        config = replace(config, sessions=replace(config.sessions, root=args.sessions))
    return config


def run_gui(args: argparse.Namespace) -> int:
    """Open the main window; returns the Qt exit code."""
    config = effective_config(args)

    from PySide6.QtWidgets import QApplication

    from robota_gui.gui.main_window import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("Robota Workbench")
    app.setOrganizationName("RobotaLab")
    services = build_services(config)
    try:
        window = MainWindow(services)
        window.show()
        return app.exec()
    finally:
        services.close()
