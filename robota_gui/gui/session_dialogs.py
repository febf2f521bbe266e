"""Dialogs of the Human session tab: a new session's details, a reason (discard, re-record,
override), and the values they return (`NewSessionRequest`)."""

from __future__ import annotations

import re
from dataclasses import dataclass

from PySide6.QtCore import QTimer
from PySide6.QtGui import QFocusEvent
from PySide6.QtWidgets import (
    QCheckBox,
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QLabel,
    QLineEdit,
    QPlainTextEdit,
    QVBoxLayout,
    QWidget,
)

from robota_gui.gui.guarded_fields import GuardedComboBox, GuardedDoubleSpinBox, GuardedSpinBox

_SUBJECT_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")


@dataclass(frozen=True)
class NewSessionRequest:
    """What the operator filled in for a new human session."""

    subject_id: str
    operator: str
    is_pilot: bool
    quota: int
    notes: str
    speed_mode: str  # "direct" | "sweep"
    strike_trigger: str  # "auto" | "deflection" | "button"
    review_s: float


def check_subject_id(text: str) -> str:
    """'' when `text` is a usable pseudonymous code, else the problem in words."""
    text = text.strip()
    if not text:
        return "Enter the volunteer's pseudonymous code (e.g. S07), never their name."
    if not _SUBJECT_RE.match(text):
        return (
            "Use up to 32 of A–Z, a–z, 0–9, '-' and '_' for the code (e.g. S07): no spaces, "
            "no accented letters."
        )
    return ""


class SelectAllLineEdit(QLineEdit):
    """A pre-filled field whose text is selected when it gains focus, so clicking and typing
    replaces it ("NC" typed over a remembered "NC" stayed "NCNC")."""

    def focusInEvent(self, event: QFocusEvent) -> None:  # Qt override
        super().focusInEvent(event)
        # After the click's own cursor placement, which would clear a selection made now.
        QTimer.singleShot(0, self, self.selectAll)


class NewSessionDialog(QDialog):
    """Subject code (pseudonymous), operator, pilot, trial quota, notes and play options."""

    def __init__(
        self, parent: QWidget | None = None, *, operator: str = "", quota: int = 20
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("New human session")
        self.subject = QLineEdit()
        self.subject.setPlaceholderText("pseudonymous code, e.g. S07 (never a name)")
        self.subject.setToolTip("A–Z, a–z, 0–9, '-' and '_', up to 32 characters")
        self.operator = SelectAllLineEdit(operator)
        self.operator.setPlaceholderText("your initials")
        self.pilot = QCheckBox("Pilot (a try-out; left out of exports unless asked)")
        self.quota = GuardedSpinBox()
        self.quota.setRange(1, 500)
        self.quota.setValue(quota)
        self.quota.setSuffix(" trials")
        self.speed_mode = GuardedComboBox()
        self.speed_mode.addItem("Volunteer sets it (stick axis / buttons / keys)", "direct")
        self.speed_mode.addItem("Arcade sweep: launch freezes the moving level", "sweep")
        self.trigger = GuardedComboBox()
        self.trigger.addItem("Automatic (keyboard: press launch again; pad: push stick)", "auto")
        self.trigger.addItem("Pushing the stick starts the strike", "deflection")
        self.trigger.addItem("A second launch press starts the strike", "button")
        self.review = GuardedDoubleSpinBox()
        self.review.setRange(0.0, 10.0)
        self.review.setSingleStep(0.5)
        self.review.setValue(1.5)
        self.review.setSuffix(" s")
        self.review.setToolTip("Time to override the hit sensor before a trial is saved")
        self.notes = QPlainTextEdit()
        self.notes.setPlaceholderText("anything worth knowing later")
        self.notes.setFixedHeight(70)
        self.problem = QLabel("")
        self.problem.setStyleSheet("color: #b71c1c;")
        self.problem.setWordWrap(True)
        form = QFormLayout()
        form.addRow("Volunteer code", self.subject)
        form.addRow("Operator", self.operator)
        form.addRow("", self.pilot)
        form.addRow("Trial quota", self.quota)
        form.addRow("Launch speed", self.speed_mode)
        form.addRow("Strike", self.trigger)
        form.addRow("Sensor review", self.review)
        form.addRow("Notes", self.notes)
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setText("Start session")
        self.buttons.accepted.connect(self._on_ok)
        self.buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.problem)
        layout.addWidget(self.buttons)

    def _on_ok(self) -> None:
        problem = check_subject_id(self.subject.text())
        if problem:
            self.problem.setText(problem)
            self.subject.setFocus()
            return
        self.accept()

    def request(self) -> NewSessionRequest:
        return NewSessionRequest(
            subject_id=self.subject.text().strip(),
            operator=self.operator.text().strip(),
            is_pilot=self.pilot.isChecked(),
            quota=self.quota.value(),
            notes=self.notes.toPlainText().strip(),
            speed_mode=str(self.speed_mode.currentData()),
            strike_trigger=str(self.trigger.currentData()),
            review_s=self.review.value(),
        )


class ReasonDialog(QDialog):
    """Asks why (required): discarding, re-recording or overriding a trial."""

    def __init__(self, title: str, question: str, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle(title)
        self.text = QLineEdit()
        self.text.setPlaceholderText("reason (required)")
        self.problem = QLabel("")
        self.problem.setStyleSheet("color: #b71c1c;")
        label = QLabel(question)
        label.setWordWrap(True)
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self._on_ok)
        buttons.rejected.connect(self.reject)
        self.buttons = buttons
        layout = QVBoxLayout(self)
        layout.addWidget(label)
        layout.addWidget(self.text)
        layout.addWidget(self.problem)
        layout.addWidget(buttons)

    def _on_ok(self) -> None:
        if not self.text.text().strip():
            self.problem.setText("A reason is needed; it is kept with the data.")
            return
        self.accept()

    @property
    def reason(self) -> str:
        return self.text.text().strip()
