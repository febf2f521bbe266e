"""The `robota-gui` command: with no sub-command it opens the window; sub-commands run headless.

Each area registers its own sub-commands from a `commands.py` module, which must stay cheap to
import (heavy imports go inside the handlers).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Iterator, Sequence

from robota_gui import __version__
from robota_gui.logging_setup import LOG_FILE_ENV, LogLevel, configure_logging, default_log_path

log = logging.getLogger(__name__)

#: Modules exposing `register(subparsers)`; each adds its sub-commands with a `func` default.
COMMAND_MODULES = (
    "robota_gui.robot.commands",
    "robota_gui.inputs.commands",
    "robota_gui.storage.commands",
    # Top-level like this module: they glue learning, robot, storage and (for figures) gui.
    "robota_gui.learn_cli",
    "robota_gui.experiment_cli",
)


def _add_log_options(parser: argparse.ArgumentParser, *, is_top: bool) -> None:
    # On the sub-commands too, so `robota-gui sessions list --log-level debug` works; there
    # the default is SUPPRESS, so an option given before the sub-command is not reset.
    default = {} if is_top else {"default": argparse.SUPPRESS}
    parser.add_argument(
        "--log-level",
        type=str.lower,
        choices=[level.value for level in LogLevel],
        help="least severe messages to log (default: warning; the log file keeps info too)",
        **({"default": LogLevel.WARNING.value} if is_top else default),
    )
    parser.add_argument(
        "--log-file",
        metavar="FILE",
        help=f"log file (default: {default_log_path()})",
        **({"default": None} if is_top else default),
    )


def _sub_parsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):
                yield child
                yield from _sub_parsers(child)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robota-gui",
        description="Robota Workbench. Without a sub-command, opens the window connected to "
        "the built-in simulated robot.",
        epilog=f"Log file: {default_log_path()} (change it with --log-file, or with the "
        f"{LOG_FILE_ENV} environment variable).",
    )
    parser.add_argument("--version", action="version", version=f"robota-gui {__version__}")
    parser.add_argument(
        "--config", help="TOML file with settings (see robota_gui/default_config.toml)"
    )
    parser.add_argument("--port", help="robot port: 'sim', a device path or a pyserial URL")
    parser.add_argument("--sessions", help="sessions folder (default ./sessions)")
    _add_log_options(parser, is_top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        module.register(sub)
    for child in _sub_parsers(parser):
        _add_log_options(child, is_top=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.log_level, args.log_file)
    from robota_gui.config import ConfigError
    from robota_gui.storage.records import StorageError

    try:
        if args.command is None:
            from robota_gui.app import run_gui

            return run_gui(args)
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # inside the try: a closed pipe is met here for short outputs
        return code
    except ConfigError as exc:
        log.error("%s", exc)
        return 2
    except StorageError as exc:  # e.g. --sessions naming a file: a bad argument, in words
        log.error("%s", exc)
        return 2
    except KeyboardInterrupt:
        print("robota-gui: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`robota-gui sessions list | head`): stop quietly, as other
        # command-line tools do, and keep Python from complaining again at exit.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
