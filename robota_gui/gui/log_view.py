"""The log in the window: a handler that brings records from any thread to the GUI thread, and
the "Show log" view (the log file's recent lines, then new records as they come).
"""

from __future__ import annotations

import logging
from collections import deque
from pathlib import Path

from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtGui import QFontDatabase
from PySide6.QtWidgets import QDialog, QLabel, QPlainTextEdit, QVBoxLayout, QWidget

from robota_gui.logging_setup import FILE_FORMAT

_N_TAIL_LINES = 2000  # what the view shows of the file when it opens
_N_KEPT_RECORDS = 2000


class _Relay(QObject):
    #: (levelno, the formatted line, the bare message); emitted from whichever thread logged.
    record_logged = Signal(int, str, str)


class QtLogHandler(logging.Handler):
    """Relays log records to Qt as a signal (queued to the GUI thread by Qt) and keeps the
    latest ones for a log view opened later. Install with `install()`, remove with `remove()`.
    """

    def __init__(self, level: int = logging.INFO) -> None:
        super().__init__(level)
        self.relay = _Relay()
        self.setFormatter(logging.Formatter(FILE_FORMAT))
        self.recent: deque[str] = deque(maxlen=_N_KEPT_RECORDS)

    def emit(self, record: logging.LogRecord) -> None:
        try:
            line = self.format(record)
            self.recent.append(line)
            self.relay.record_logged.emit(record.levelno, line, record.getMessage())
        except RuntimeError:  # the relay was deleted while the app shut down
            pass
        except Exception:  # logging must never raise into the code that logged
            self.handleError(record)

    def install(self) -> None:
        logging.getLogger().addHandler(self)

    def remove(self) -> None:
        logging.getLogger().removeHandler(self)


def _tail(path: Path, n_lines: int) -> list[str]:
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return list(deque(fh, maxlen=n_lines))
    except OSError as exc:
        return [f"(the log file cannot be read: {exc.strerror or exc})\n"]


class LogView(QDialog):
    """The log file's last lines, then every new record while the view is open."""

    def __init__(
        self, handler: QtLogHandler, log_path: Path | None, parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("Robota Workbench log")
        self.resize(900, 480)
        where = f"Log file: {log_path}" if log_path else "No log file (it could not be opened)."
        self.path_label = QLabel(where)
        self.path_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.text = QPlainTextEdit()
        self.text.setReadOnly(True)
        self.text.setMaximumBlockCount(10 * _N_TAIL_LINES)
        self.text.setFont(QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont))
        lines = _tail(log_path, _N_TAIL_LINES) if log_path else list(handler.recent)
        self.text.setPlainText("\n".join(line.rstrip("\n") for line in lines))
        layout = QVBoxLayout(self)
        layout.addWidget(self.path_label)
        layout.addWidget(self.text, 1)
        handler.relay.record_logged.connect(self._on_record_logged)
        self.text.verticalScrollBar().setValue(self.text.verticalScrollBar().maximum())

    def _on_record_logged(self, _level: int, line: str, _message: str) -> None:
        self.text.appendPlainText(line)
