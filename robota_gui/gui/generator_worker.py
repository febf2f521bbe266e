"""`GeneratorWorker`: a QThread that runs a long generator (an experiment, demo data) off the
GUI thread. It keeps the latest item under a lock and a stop flag the generator checks; the tab
pulls `latest()` on its timer."""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable, Iterator
from typing import Any

from PySide6.QtCore import QThread


class GeneratorWorker(QThread):
    """Runs ``factory(stop)`` (``stop()`` is True once `request_stop` was called) to its end.

    Thread-safe reads: `latest()`, `items_since(n)`, `error`, `is_stop_requested`. Items should
    be immutable (frozen dataclasses): they are read by the GUI thread as they are.
    """

    def __init__(self, factory: Callable[[Callable[[], bool]], Iterator[Any]], parent=None) -> None:
        super().__init__(parent)
        self._factory = factory
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._items: list[Any] = []
        self._error = ""

    def run(self) -> None:  # Qt override: the worker thread
        try:
            for item in self._factory(self._stop.is_set):
                with self._lock:
                    self._items.append(item)
                if self._stop.is_set():
                    break
        except Exception as exc:  # shown to the operator in words; the GUI stays up
            detail = traceback.format_exc(limit=3)
            with self._lock:
                self._error = f"{exc}" if str(exc) else f"{type(exc).__name__}: {detail}"

    def request_stop(self) -> None:
        self._stop.set()

    @property
    def is_stop_requested(self) -> bool:
        return self._stop.is_set()

    def latest(self) -> Any:
        with self._lock:
            return self._items[-1] if self._items else None

    def items_since(self, n: int) -> list[Any]:
        with self._lock:
            return self._items[n:]

    @property
    def error(self) -> str:
        with self._lock:
            return self._error
