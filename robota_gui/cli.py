"""The `robota-gui` command: with no sub-command it opens the window; sub-commands run headless.

Each area registers its own sub-commands from a `commands.py` module, which must stay cheap to
import (heavy imports go inside the handlers).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from robota_gui import __version__

#: Modules exposing `register(subparsers)`; each adds its sub-commands with a `func` default.
COMMAND_MODULES = (
    "robota_gui.robot.commands",
    "robota_gui.robot.check_robot_cli",
    "robota_gui.inputs.commands",
    "robota_gui.storage.commands",
    # Top-level like this module: they glue learning, robot, storage and (for figures) gui.
    "robota_gui.learn_cli",
    "robota_gui.experiment_cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robota-gui",
        description="Robota Workbench. Without a sub-command, opens the window connected to "
        "the built-in simulated robot.",
    )
    parser.add_argument("--version", action="version", version=f"robota-gui {__version__}")
    parser.add_argument("--config", help="TOML file with settings (see resources/)")
    parser.add_argument(
        "--port",
        help="robot port: 'sim', 'firmware' (the reference firmware in C, built on first use), "
        "a device path or a pyserial URL",
    )
    parser.add_argument("--sessions", help="sessions folder (default ./sessions)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from robota_gui.config import ConfigError

    try:
        if args.command is None:
            from robota_gui.app import run_gui

            return run_gui(args)
        if args.command == "learn" and getattr(args, "robot", None) == "firmware":
            return _learn_on_firmware(args)
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"robota-gui: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("robota-gui: interrupted", file=sys.stderr)
        return 130


def _learn_on_firmware(args: argparse.Namespace) -> int:
    """`learn --robot firmware`: the reference firmware on a pty stands in for the robot."""
    from robota_gui.robot.firmware_process import FirmwareError, start_firmware

    try:
        firmware = start_firmware(
            seed=args.seed if args.sim_seed is None else args.sim_seed,
            wear_per_launch=args.sim_wear,
        )
    except FirmwareError as exc:
        print(f"robota-gui learn: {exc.message}", file=sys.stderr)
        return 3
    with firmware:
        args.robot = firmware.url
        return int(args.func(args) or 0)
