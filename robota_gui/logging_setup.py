"""Logging for the whole app: a rotating log file in the user's log folder, and faults on stderr.

Modules log with `logging.getLogger(__name__)`; only `configure_logging` (called once per
command by `robota_gui.cli`) adds handlers. Qt-free: the window adds its own handler on top.
"""

from __future__ import annotations

import contextlib
import io
import logging
import logging.handlers
import os
import stat
import sys
import threading
from enum import StrEnum
from pathlib import Path
from types import TracebackType
from typing import TextIO

from robota_gui.user_dirs import user_log_dir

log = logging.getLogger(__name__)

#: Overrides the log file's default place (tests point it into a temporary folder).
#: `configure_logging` sets it, and LOG_LEVEL_ENV, for the processes this one starts (the
#: control core, a simulator, sweep workers): their records then reach the same file as the
#: command's, even with --log-file.
LOG_FILE_ENV = "ROBOTA_GUI_LOG_FILE"
LOG_LEVEL_ENV = "ROBOTA_LOG_LEVEL"
#: The log holds subject ids and what each session did: readable by its owner only.
LOG_FILE_MODE = 0o600
LOG_DIR_MODE = 0o700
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
    (platformdirs; Linux: $XDG_STATE_HOME/robota-gui/log, macOS: ~/Library/Logs/robota-gui,
    Windows: %LOCALAPPDATA%/robota-gui/Logs, where earlier versions put it by hand, so there is
    nothing to migrate). Nothing is created here."""
    override = os.environ.get(LOG_FILE_ENV)
    if override:
        return Path(override).expanduser()
    return user_log_dir() / LOG_FILE_NAME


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


class _QuietStderrHandler(_CurrentStderrHandler):
    def handleError(self, record: logging.LogRecord) -> None:
        # stderr itself failed (closed, or a full pipe): nowhere left to say it.
        pass


class _LogFileHandler(logging.handlers.RotatingFileHandler):
    """The rotating log file, which never prints logging's "--- Logging error ---" traceback
    when the disk is full or the file-size limit (`ulimit -f`) is reached: it says so once per
    process, in words, on stderr, and notes in the file how many records were lost each time
    it can write again."""

    def __init__(self, path: Path, report_to: logging.Handler) -> None:
        super().__init__(
            path,
            maxBytes=_rotation_bytes(),
            backupCount=_N_BACKUPS,
            encoding="utf-8",
            delay=False,
        )
        self._report_to = report_to
        self._n_lost = 0
        self._failed = False
        self._has_said = False

    def _open(self) -> io.TextIOWrapper:
        """Append to the file, created readable by this user only; a file an older version
        left readable by others is made private (when it is this user's)."""
        flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_CLOEXEC", 0)
        fd = os.open(self.baseFilename, flags, LOG_FILE_MODE)
        try:
            st = os.fstat(fd)
            is_ours = not hasattr(os, "getuid") or st.st_uid == os.getuid()
            if stat.S_ISREG(st.st_mode) and is_ours and st.st_mode & 0o077:
                os.fchmod(fd, stat.S_IMODE(st.st_mode) & ~0o077)
        except OSError:
            pass  # e.g. no fchmod on Windows: the folder's own permissions apply
        except BaseException:
            os.close(fd)
            raise
        return open(fd, "a", encoding=self.encoding, errors=self.errors)

    def _drop_stream(self) -> None:
        """Close the stream, whatever it still holds; the next record opens the file again."""
        stream, self.stream = self.stream, None
        if stream is not None:
            with contextlib.suppress(Exception):
                stream.close()

    def _is_moved(self) -> bool:
        """Another process (the control core, a worker) rotated the file: this one must write
        to the new file, not on into the old one."""
        if self.stream is None:
            return False
        try:
            now = os.stat(self.baseFilename)
            held = os.fstat(self.stream.fileno())
        except OSError:
            return True
        return (now.st_dev, now.st_ino) != (held.st_dev, held.st_ino)

    def emit(self, record: logging.LogRecord) -> None:
        self._failed = False
        if self._is_moved():
            self._drop_stream()
        super().emit(record)  # calls handleError on a failure
        if not self._failed and self._n_lost:
            n_lost, self._n_lost = self._n_lost, 0
            note = logging.LogRecord(
                "robota_gui.logging_setup", logging.WARNING, __file__, 0,
                "%d log record(s) were lost while the log file could not be written",
                (n_lost,), None,
            )  # fmt: skip
            super().emit(note)

    def handleError(self, record: logging.LogRecord) -> None:
        self._failed = True
        self._n_lost += 1
        exc = sys.exc_info()[1]
        # The stream keeps the bytes it could not write and would fail on them forever:
        # drop it, and the next record opens the file again (and rotates it when full).
        self._drop_stream()
        if self._has_said:
            return  # once per process: the file notes each later loss when it can
        self._has_said = True
        why = getattr(exc, "strerror", None) or exc or "unknown error"
        words = (
            f"cannot write the log file {self.baseFilename} ({why}); the app runs on, and "
            "the records meanwhile are lost"
        )
        self._report_to.handle(
            logging.LogRecord(
                "robota_gui.logging_setup", logging.WARNING, __file__, 0, words, None, None
            )
        )


def _rotation_bytes() -> int:
    """The log's rotation size: 1 MB, or less under a smaller file-size limit, so that the
    file is rotated before a write would fail."""
    try:
        import resource
    except ImportError:  # Windows
        return _MAX_BYTES
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft == resource.RLIM_INFINITY or soft >= 2 * _MAX_BYTES:
        return _MAX_BYTES
    return max(int(soft) // 2, 1)


def _nearest_existing(path: Path) -> Path:
    for folder in (path, *path.parents):
        if os.path.lexists(folder):
            return folder
    return Path(path.anchor or ".")


def log_file_problem(path: str | Path) -> str:
    """Why `path` cannot be the log file, in words, or "" when it can: a device such as
    /dev/full, a folder, a file or folder this user may not write, or a full disk. Checked
    before use, so that a bad --log-file is refused before the command starts."""
    path = Path(path).expanduser()
    if str(path) == os.devnull:
        return ""  # the usual way to say "no log file"
    why = _why_not_writable(path)
    return f"cannot write the log file {path}: {why}" if why else ""


def _why_not_writable(path: Path) -> str:
    existing = _nearest_existing(path)
    try:
        st = existing.stat()
    except OSError as exc:
        return str(exc.strerror or exc)
    if existing == path:
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a device, a pipe or a socket"
            return f"it is {kind}, not a file"
        if not os.access(path, os.W_OK):
            return "this user may not write it"
    elif not stat.S_ISDIR(st.st_mode):
        return f"{existing} is a file, not a folder"
    elif not os.access(existing, os.W_OK | os.X_OK):
        return f"this user may not write in {existing}"
    try:
        free = os.statvfs(existing if stat.S_ISDIR(st.st_mode) else existing.parent)
    except (AttributeError, OSError):  # no statvfs on Windows
        return ""
    return "the disk is full" if free.f_bavail == 0 else ""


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
    stderr = _QuietStderrHandler()
    stderr.setLevel(max(threshold, logging.WARNING))
    stderr.setFormatter(_StderrFormatter())
    _installed.append(stderr)
    path = Path(log_file).expanduser() if log_file else default_log_path()
    opened: Path | None = path
    problem = log_file_problem(path)
    try:
        if problem:
            raise OSError(problem)
        _make_private_folders(path.parent)
        to_file = _LogFileHandler(path, report_to=stderr)
    except OSError as exc:
        opened = None
        problem = problem or f"cannot write the log file {path}: {exc.strerror or exc}"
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
    else:
        os.environ[LOG_FILE_ENV] = str(opened)
    os.environ[LOG_LEVEL_ENV] = LogLevel(str(level).lower()).value
    return opened


def _make_private_folders(folder: Path) -> None:
    """Make `folder` and its missing parents, each readable by this user only (folders that
    exist keep their permissions)."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    for made in reversed(missing):
        with contextlib.suppress(FileExistsError):
            made.mkdir(mode=LOG_DIR_MODE)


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
