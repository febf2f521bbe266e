"""`ModalHeartbeat`: the keyboard's heartbeat kept from a thread while a modal dialog is open.

The keyboard is fresh while the GUI thread beats its heartbeat (`KeyboardFilter`, every 20 ms);
a gap over 100 ms holds the arm, and a gap during which the ball passes aborts the trial as
"input lost". Building and showing a dialog holds the GUI thread, on a loaded machine for more
than 100 ms: the quit confirmation itself then aborted the trial in flight as an input fault,
although it says the trial will be saved as aborted because the window closed (issue 25,
item 2). While a modal dialog is up the volunteer's keys still reach the keyboard (Esc stays
the STOP), so the key state is as current as the dialog lets it be; this thread says so to the
control loop. Only while `active()` (or `hold()`) is in force, and never for longer than
`MAX_HOLD_S` at a stretch: a GUI thread that hangs for good still loses the keyboard.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Iterator
from typing import Protocol

log = logging.getLogger(__name__)

#: As the Qt filter beats.
BEAT_S = 0.02
#: A dialog left open longer than this without the GUI thread renewing the hold (the window's
#: timer does, while the GUI thread runs) stops being covered: a hung window is a lost input.
MAX_HOLD_S = 2.0


class _Beating(Protocol):
    def heartbeat(self) -> None: ...


class ModalHeartbeat:
    """Beats `keyboard.heartbeat()` every `BEAT_S` from its own thread while held.

    `with guard.active(): dialog.exec()` covers the dialog from before it is built; the
    window's timer calls `renew(is_modal_open)` so that a dialog opened elsewhere (a file
    chooser) is covered too once the GUI thread runs, and a held guard keeps beating only while
    the GUI thread keeps renewing it (or the `active()` block lasts less than `MAX_HOLD_S`).
    """

    def __init__(self, keyboard: _Beating) -> None:
        self.keyboard = keyboard
        self._lock = threading.Lock()
        self._n_holds = 0  # active() blocks open
        self._until_s = 0.0  # the beats go on until then (renewed from the GUI thread)
        self._wake = threading.Event()
        self._closed = False
        self._thread: threading.Thread | None = None

    @property
    def is_beating(self) -> bool:
        with self._lock:
            return not self._closed and time.monotonic() < self._until_s

    @contextlib.contextmanager
    def active(self) -> Iterator[None]:
        """Keep the heartbeat for the block (a modal dialog's exec())."""
        with self._lock:
            self._n_holds += 1
        self.renew(True)
        try:
            yield
        finally:
            with self._lock:
                self._n_holds -= 1
            self.keyboard.heartbeat()  # the GUI thread is back: its own beats take over
            self.renew(False)

    def renew(self, is_modal_open: bool) -> None:
        """From the GUI thread: a modal dialog is (or is not) open now."""
        with self._lock:
            if self._closed:
                return
            if is_modal_open or self._n_holds:
                self._until_s = time.monotonic() + MAX_HOLD_S
            else:
                self._until_s = 0.0
            if self._until_s and (self._thread is None or not self._thread.is_alive()):
                self._thread = threading.Thread(
                    target=self._run, name="modal-heartbeat", daemon=True
                )
                self._thread.start()
        self._wake.set()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._until_s = 0.0
            thread = self._thread
        self._wake.set()
        if thread is not None and thread is not threading.current_thread():
            thread.join(1.0)

    def _run(self) -> None:
        while True:
            with self._lock:
                if self._closed:
                    return
                until = self._until_s
            now = time.monotonic()
            if now < until:
                try:
                    self.keyboard.heartbeat()
                except Exception:  # the control core went away: its restart says so
                    log.debug("modal heartbeat not delivered", exc_info=True)
                self._wake.wait(BEAT_S)
            else:
                self._wake.wait(1.0)  # idle until a dialog opens
            self._wake.clear()


def ask_yes_no(parent, title: str, text: str, guard: ModalHeartbeat | None) -> bool:
    """A Yes/No question (No by default), the keyboard's heartbeat kept while it is up."""
    from PySide6.QtWidgets import QMessageBox

    buttons = QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No
    with guard.active() if guard is not None else contextlib.nullcontext():
        answer = QMessageBox.question(parent, title, text, buttons, QMessageBox.StandardButton.No)
    return answer == QMessageBox.StandardButton.Yes
