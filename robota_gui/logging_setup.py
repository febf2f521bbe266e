"""Logging for the whole app: a rotating log file in the user's log folder, and faults on stderr.

Modules log with `logging.getLogger(__name__)`; only `configure_logging` (called once per
command by `robota_gui.cli`) adds handlers. Qt-free: the window adds its own handler on top.
"""

from __future__ import annotations

import logging
import logging.handlers
import os
import sys
import threading
from enum import StrEnum
from pathlib import Path
from types import TracebackType
from typing import TextIO

log = logging.getLogger(__name__)

#: Overrides the log file's default place (tests point it into a temporary folder).
LOG_FILE_ENV = "ROBOTA_GUI_LOG_FILE"
LOG_FILE_NAME = "robota-gui.log"
_MAX_BYTES = 1_000_000  # about a week of a busy lab's warnings; three old files are kept
_N_BACKUPS = 3
FILE_FORMAT = "%(asctime)s %(levelname)-7s [%(threadName)s] %(name)s: %(message)s"


class LogLevel(StrEnum):
    DEBUG = "debug"
    INFO = "info"
    WARNING = "warning"
    ERROR = "error"


def default_log_path() -> Path:
    """Where the log file goes: $ROBOTA_GUI_LOG_FILE, else the platform's user log folder
    (Linux: $XDG_STATE_HOME/robota-gui/log, macOS: ~/Library/Logs/robota-gui, Windows:
    %LOCALAPPDATA%/robota-gui/Logs). Nothing is created here."""
    override = os.environ.get(LOG_FILE_ENV)
    if override:
        return Path(override).expanduser()
    home = Path.home()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or home / "AppData" / "Local")
        folder = base / "robota-gui" / "Logs"
    elif sys.platform == "darwin":
        folder = home / "Library" / "Logs" / "robota-gui"
    else:
        state = os.environ.get("XDG_STATE_HOME") or str(home / ".local" / "state")
        folder = Path(state) / "robota-gui" / "log"
    return folder / LOG_FILE_NAME


class _StderrFormatter(logging.Formatter):
    """'robota-gui: message' as the commands always printed, with 'warning:' for warnings.
    Tracebacks go to the log file only: the terminal gets the sentence."""

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.levelno == logging.WARNING:
            text = f"warning: {text}"
        return f"robota-gui: {text}"


class _CurrentStderrHandler(logging.StreamHandler[TextIO]):
    """Writes to whatever sys.stderr is at the time of the message (pytest's capture, or a
    stream replaced after start-up), as logging's own last-resort handler does."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self) -> TextIO:
        return sys.stderr

    @stream.setter
    def stream(self, _value: object) -> None:
        pass


_installed: list[logging.Handler] = []


def configure_logging(
    level: LogLevel | str = LogLevel.WARNING, log_file: str | Path | None = None
) -> Path | None:
    """Send every logger's records to the log file (at `level` and above, INFO at least for
    the file) and faults to stderr. Returns the log file's path, or None if it could not be
    opened (then said once on stderr; the app runs on). Safe to call again: it replaces what
    an earlier call installed."""
    root = logging.getLogger()
    for handler in _installed:
        root.removeHandler(handler)
        handler.close()
    _installed.clear()
    threshold = getattr(logging, LogLevel(str(level).lower()).name)
    stderr = _CurrentStderrHandler()
    stderr.setLevel(max(threshold, logging.WARNING))
    stderr.setFormatter(_StderrFormatter())
    _installed.append(stderr)
    path = Path(log_file).expanduser() if log_file else default_log_path()
    opened: Path | None = path
    problem = ""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        to_file = logging.handlers.RotatingFileHandler(
            path, maxBytes=_MAX_BYTES, backupCount=_N_BACKUPS, encoding="utf-8", delay=False
        )
    except OSError as exc:
        opened = None
        problem = f"cannot write the log file {path}: {exc.strerror or exc}"
    else:
        to_file.setLevel(min(threshold, logging.INFO))
        to_file.setFormatter(logging.Formatter(FILE_FORMAT))
        _installed.append(to_file)
    for handler in _installed:
        root.addHandler(handler)
    root.setLevel(min(h.level for h in _installed))
    _install_thread_hook()
    if opened is None:
        log.warning(problem)
    return opened


def installed_log_path() -> Path | None:
    """The log file `configure_logging` opened, or None (not configured, or it failed)."""
    for handler in _installed:
        if isinstance(handler, logging.handlers.RotatingFileHandler):
            return Path(handler.baseFilename)
    return None


def _log_thread_exception(args: threading.ExceptHookArgs) -> None:
    # An exception that ends a thread (the link reader, a worker) would otherwise be printed
    # to a stderr nobody reads when the app is started from a desktop menu.
    if args.exc_type is SystemExit:
        return
    name = args.thread.name if args.thread is not None else "?"
    exc_info: tuple[type[BaseException], BaseException, TracebackType | None] | None = None
    if args.exc_value is not None:
        exc_info = (args.exc_type, args.exc_value, args.exc_traceback)
    logging.getLogger("robota_gui.threads").error(
        "thread %s stopped on an error: %s", name, args.exc_value, exc_info=exc_info
    )


def _install_thread_hook() -> None:
    threading.excepthook = _log_thread_exception
