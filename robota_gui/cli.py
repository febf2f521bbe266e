"""The `robota-gui` command: with no sub-command it opens the window; sub-commands run headless.

Each area registers its own sub-commands from a `commands.py` module, which must stay cheap to
import (heavy imports go inside the handlers).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NoReturn

from robota_gui import __version__
from robota_gui.config import RobotConfig
from robota_gui.logging_setup import (
    LOG_FILE_ENV,
    LogLevel,
    configure_logging,
    default_log_path,
    installed_log_path,
    log_file_problem,
)

log = logging.getLogger(__name__)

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


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (its usage block buried the reason), exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _config_range(section: type, name: str) -> tuple[float, float]:
    """The range `robota_gui.config` allows for a setting: an option and the setting it
    stands for refuse the same values."""
    from dataclasses import fields

    return next(f.metadata["range"] for f in fields(section) if f.name == name)


#: Allowed values of every numeric option, by destination name, for every sub-command that
#: has one (tests/test_cli_arguments.py fails on a numeric option missing here): a seed numpy
#: refuses, a TCP port past 65535, `--baud 0` or `--trials 1e20` is then a one-line error
#: before any work starts, not a traceback from deep inside or a run that never ends.
OPTION_RANGES: dict[str, tuple[float, float]] = {
    "seed": (0, 2**32 - 1),
    "sim_seed": (0, 2**32 - 1),
    "tcp": (0, 65535),
    "sim_wear": (0.0, 0.5),
    "wear_per_launch": (0.0, 0.5),
    # Past a thousand random initial points the run spends minutes before its first trial.
    "n_init": (1, 1000),
    "baud": _config_range(RobotConfig, "baudrate"),
    "timeout_s": _config_range(RobotConfig, "command_timeout_s"),
    "speed": (0.0, 1.0),  # the launch speed, as a fraction of the launcher's range
    # demo-data: its clock runs up to 20x real time (experiments/demo_data.py).
    "time_scale": (1.0, 20.0),
    "subjects": (1, 200),
    # Counts whose command says in its own words why 0 is refused (`--trials must be
    # between 1 and 500`, `--runs must be at least 1`) start at 0 here. A million trials is
    # days of a robot, and more than any learner here was ever run for.
    "trials": (0, 1_000_000),
    "successes": (0, 1_000_000),
    "runs": (0, 10_000),
    "max_trials": (20, 1_000_000),
    "workers": (0, 1024),
    "seconds": (0.0, 86_400.0),  # joystick: watch for up to a day
    "duration_s": (0.0, 86_400.0 * 365),  # sim (tests): stop after this long
    "parent_pid": (1, 2**31 - 1),
}


#: The global options (given before the sub-command) each sub-command uses; the window (no
#: sub-command) uses them all. Given to a command that does not use it, a global option is
#: refused in words, exit code 2: ignored, `robota-gui --port URL demo-data` once played on
#: the built-in simulator while the operator watched a robot that saw no connection.
GLOBAL_OPTION_USERS: dict[str, frozenset[str]] = {
    "port": frozenset({"learn", "demo-data"}),
    "sessions": frozenset({"learn", "demo-data", "experiment", "sessions", "export"}),
    "config": frozenset({"learn", "demo-data", "experiment", "sessions", "export"}),
}
#: Sub-commands that also take --port after their own name (`robota-gui demo-data --port X`).
PORT_SUB_COMMANDS = ("demo-data",)
#: What to do instead, where a command names its robot its own way.
_INSTEAD = {
    ("port", "check-robot"): "name the robot as its URL argument: robota-gui check-robot URL",
    ("port", "sim"): "it serves a simulated robot; connect to it with robota-gui --port URL",
}
PORT_HELP = (
    "robot port: 'sim', 'firmware' (the reference firmware in C, built on first use), "
    "a device path or a pyserial URL"
)
SESSIONS_HELP = "sessions folder (default: the config's [sessions] root, ./sessions)"
CONFIG_HELP = "TOML file with settings (see robota_gui/default_config.toml)"
#: Global options a command also takes after its own name (and its actions' names):
#: `robota-gui sessions list --sessions DIR` as well as `robota-gui --sessions DIR sessions
#: list`. Absent there, they leave the value given before the sub-command as it was.
AFTER_SUB_COMMAND = {"sessions": ("DIR", SESSIONS_HELP), "config": ("FILE", CONFIG_HELP)}


def refused_global_option(args: argparse.Namespace) -> str:
    """Words refusing the first global option given that ``args.command`` does not use, or
    "" when every one given is used."""
    command = getattr(args, "command", None)
    if command is None:
        return ""
    for dest, users in GLOBAL_OPTION_USERS.items():
        if getattr(args, dest, None) is None or command in users:
            continue
        instead = _INSTEAD.get((dest, command))
        users_words = ", ".join(sorted(users))
        tail = instead or f"only {users_words} and the window use it"
        return f"`{command}` does not use --{dest} (it would be ignored); {tail}"
    return ""


def _bounded(kind: type, low: float, high: float) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {kind.__name__}") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f"{text!r} is outside {low} to {high}")
        return value

    parse.__name__ = kind.__name__
    return parse


def _bound_numeric_options(parser: argparse.ArgumentParser) -> None:
    for action in parser._actions:
        limits = OPTION_RANGES.get(action.dest)
        if limits is not None and action.type in (int, float):
            action.type = _bounded(action.type, *limits)


def _add_log_options(parser: argparse.ArgumentParser, *, is_top: bool) -> None:
    # On the sub-commands too, so `robota-gui sessions list --log-level debug` works; there
    # the default is SUPPRESS, so an option given before the sub-command is not reset.
    suppress = argparse.SUPPRESS
    parser.add_argument(
        "--log-level",
        type=str.lower,
        choices=[level.value for level in LogLevel],
        default=LogLevel.WARNING.value if is_top else suppress,
        help="least severe messages to log (default: warning; the log file keeps info too)",
    )
    parser.add_argument(
        "--log-file",
        metavar="FILE",
        default=None if is_top else suppress,
        help=f"log file (default: {default_log_path()})",
    )


def _sub_parsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):
                yield child
                yield from _sub_parsers(child)


def _describe_sub_commands(parser: argparse.ArgumentParser) -> None:
    """A sub-command's --help opens with its one-line help when it has no description of
    its own (`robota-gui ports --help` said nothing of what ports does)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                child = action.choices[choice.dest]
                if not child.description and choice.help:
                    child.description = choice.help[0].upper() + choice.help[1:] + "."


def _readable_choices(parser: argparse.ArgumentParser) -> None:
    """Choices that hold commas (`--dims delay,speed`) as `delay|delay,speed|all`: argparse's
    own `{delay,delay,speed,all}` reads as four choices."""
    for action in parser._actions:
        choices = action.choices
        if (
            action.option_strings
            and action.metavar is None
            and isinstance(choices, (list, tuple))
            and any("," in str(c) for c in choices)
        ):
            action.metavar = "|".join(map(str, choices))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="robota-gui",
        description="Robota Workbench. Without a sub-command, opens the window connected to "
        "the built-in simulated robot.",
        epilog=f"Log file: {default_log_path()} (change it with --log-file, or with the "
        f"{LOG_FILE_ENV} environment variable).",
    )
    parser.add_argument("--version", action="version", version=f"robota-gui {__version__}")
    parser.add_argument("--config", metavar="FILE", help=CONFIG_HELP)
    parser.add_argument(
        "--port",
        help=PORT_HELP + " (the window, learn and demo-data; other commands refuse it)",
    )
    parser.add_argument(
        "--sessions", metavar="DIR", help=SESSIONS_HELP + "; also after the sub-command"
    )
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
    for name in PORT_SUB_COMMANDS:
        takes_port = sub.choices.get(name)
        if takes_port is not None:
            # SUPPRESS: absent, it leaves a --port given before the sub-command as it was.
            takes_port.add_argument("--port", default=argparse.SUPPRESS, help=PORT_HELP)
    for dest, (metavar, words) in AFTER_SUB_COMMAND.items():
        for name in sorted(GLOBAL_OPTION_USERS[dest]):
            command = sub.choices.get(name)
            for child in () if command is None else (command, *_sub_parsers(command)):
                option = f"--{dest}"
                child.add_argument(option, default=argparse.SUPPRESS, metavar=metavar, help=words)
    _describe_sub_commands(parser)
    for child in _sub_parsers(parser):
        _add_log_options(child, is_top=False)
        _bound_numeric_options(child)
        _describe_sub_commands(child)
        _readable_choices(child)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    for dest in OPTION_RANGES:
        # argparse drops a value of '--' ('--seed=--') and leaves an empty list behind.
        if isinstance(getattr(args, dest, None), list):
            parser.error(f"argument --{dest.replace('_', '-')}: expected a number")
    refusal = refused_global_option(args)
    if refusal:
        parser.error(refusal)
    # A log file named on the command line is checked before any work: given by hand, an
    # unusable one (/dev/full, a folder, a full disk) is a bad argument, not a run without a
    # log. The default place only gets a warning, and the command runs on.
    problem = log_file_problem(args.log_file) if args.log_file else ""
    if problem:
        parser.error(f"argument --log-file: {problem}")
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
    except Exception as exc:
        # A fault no command foresaw: the traceback goes to the log file, the terminal gets
        # one line saying where it is.
        logging.getLogger("robota_gui.errors").error(
            "unexpected error: %s: %s (the details are in %s)",
            type(exc).__name__,
            exc,
            installed_log_path() or "no log file",
            exc_info=True,
        )
        return 1
