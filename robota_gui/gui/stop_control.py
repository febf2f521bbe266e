"""The latched STOP: a large red button that sends the robot's emergency stop through the teleop
loop (whatever tab or controller is active), and the explicit reset it then needs."""

from __future__ import annotations

import time

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QHBoxLayout, QPushButton, QSizePolicy, QWidget

from robota_gui.gui.modal_heartbeat import ask_yes_no
from robota_gui.teleop import TeleopLoop, TeleopSnapshot

_STOP_STYLE = """
QPushButton#stop {
    background: #d50000; color: white; font-size: 22px; font-weight: bold;
    border: 3px solid #7f0000; border-radius: 10px; padding: 6px 22px;
}
QPushButton#stop:hover { background: #ff1744; }
QPushButton#stop:pressed { background: #9b0000; }
QPushButton#stop[latched="true"] { background: #7f0000; border-color: #ffeb3b; color: #ffeb3b; }
QPushButton#reset { font-size: 13px; padding: 6px 10px; }
"""


class StopControl(QWidget):
    """STOP and Reset. `stop_pressed` is emitted after the stop is sent (for the status bar)."""

    stop_pressed = Signal(str)

    def __init__(self, teleop: TeleopLoop, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.teleop = teleop
        self.button = QPushButton("STOP")
        self.button.setObjectName("stop")
        self.button.setToolTip("Emergency stop (Esc, or the pad's stop button). Latches.")
        self.button.setMinimumSize(150, 64)
        self.button.setSizePolicy(QSizePolicy.Policy.Fixed, QSizePolicy.Policy.Expanding)
        self.button.setFocusPolicy(Qt.FocusPolicy.NoFocus)  # Space must never "click" it
        self.button.clicked.connect(lambda: self.press("STOP button"))
        self.reset_button = QPushButton("Reset STOP…")
        self.reset_button.setObjectName("reset")
        self.reset_button.setEnabled(False)
        self.reset_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.reset_button.clicked.connect(lambda: self.reset(confirm=True))
        self.setStyleSheet(_STOP_STYLE)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.button)
        layout.addWidget(self.reset_button)
        self._fix_widths()
        #: The window's `ModalHeartbeat`, kept while the reset question is up.
        self.modal_heartbeat = None
        self._is_latched = False
        self._pressed_at_s = -1.0
        self.last_reset_error = ""

    def _fix_widths(self) -> None:
        """Both buttons as wide as their widest look: "STOPPED" (latched) is wider than
        "STOP", and a button that grew when the STOP latched clipped its text in a narrow
        window and moved the device bar beside it."""
        self.button.ensurePolished()
        widths = []
        for text, latched in (("STOP", "false"), ("STOPPED", "true")):
            self.button.setText(text)
            self.button.setProperty("latched", latched)
            self.button.style().unpolish(self.button)
            self.button.style().polish(self.button)
            widths.append(self.button.sizeHint().width())
        self.button.setText("STOP")
        self.button.setProperty("latched", "false")
        self.button.style().unpolish(self.button)
        self.button.style().polish(self.button)
        self.button.setFixedWidth(max([150, *widths]))
        self.reset_button.ensurePolished()
        self.reset_button.setFixedWidth(self.reset_button.sizeHint().width())

    @property
    def is_latched(self) -> bool:
        return self._is_latched

    def press(self, why: str = "STOP button") -> None:
        self.teleop.emergency_stop(why)
        self._pressed_at_s = time.monotonic()
        self._show_latched(True)
        self.stop_pressed.emit(why)

    def reset(self, *, confirm: bool = True) -> None:
        if confirm:
            text = "Is the robot's area clear and safe to move again?"
            if not ask_yes_no(self, "Reset the STOP", text, self.modal_heartbeat):
                return
        future = self.teleop.reset_stop()

        def done(f) -> None:
            exc = f.exception()
            self.last_reset_error = "" if exc is None else str(getattr(exc, "message", exc))

        future.add_done_callback(done)

    def refresh(self, snap: TeleopSnapshot) -> None:
        # A snapshot published before the loop saw the press must not un-latch the button.
        if snap.is_stop_latched:
            self._pressed_at_s = -1.0
        elif time.monotonic() - self._pressed_at_s < 0.5:
            return
        self._show_latched(snap.is_stop_latched)

    def _show_latched(self, latched: bool) -> None:
        if latched == self._is_latched:
            return
        self._is_latched = latched
        self.button.setText("STOPPED" if latched else "STOP")
        self.button.setProperty("latched", "true" if latched else "false")
        self.button.style().unpolish(self.button)
        self.button.style().polish(self.button)
        self.reset_button.setEnabled(latched)
