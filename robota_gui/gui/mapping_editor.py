"""The joystick mapping editor: a live view of the active pad's axes and buttons, press-to-bind
for every function, inversion, deadzone and neutral calibration; saved per pad GUID."""

from __future__ import annotations

from dataclasses import replace

from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import (
    QCheckBox,
    QDialog,
    QDialogButtonBox,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from robota_gui.gui.guarded_fields import GuardedDoubleSpinBox
from robota_gui.inputs import InputError, MappingProfile, ProfileError, PygameJoystick

#: (profile field, label, kind) for press-to-bind.
BINDINGS = (
    ("arm_x_axis", "Arm left/right (θ1)", "axis"),
    ("arm_y_axis", "Arm down/up (θ2)", "axis"),
    ("speed_axis", "Speed level (optional)", "axis"),
    ("launch_button", "Launch / strike", "button"),
    ("stop_button", "STOP", "button"),
    ("label_hit_button", "Label hit", "button"),
    ("label_miss_button", "Label miss", "button"),
    ("speed_up_button", "Speed up", "button"),
    ("speed_down_button", "Speed down", "button"),
    ("deadman_button", "Deadman (hold to move)", "button"),
)
#: How far an axis must move from where it was when binding started to be the one meant.
BIND_AXIS_MOVE = 0.5


class MappingEditor(QDialog):
    """Works on the active pad of `joystick`; changes apply when saved."""

    def __init__(self, joystick: PygameJoystick, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Joystick mapping")
        self.joystick = joystick
        self.profile: MappingProfile | None = joystick.profile
        self.binding: str | None = None  # the field waiting for a press
        self._baseline_axes: tuple[float, ...] = ()
        self._baseline_buttons: tuple[bool, ...] = ()
        self.device_label = QLabel("")
        self.status = QLabel("")
        self.status.setWordWrap(True)

        self.axes_box = QGroupBox("Axes (live)")
        self.axes_layout = QGridLayout(self.axes_box)
        self.axis_bars: list[QProgressBar] = []
        self.buttons_box = QGroupBox("Buttons (live)")
        self.buttons_layout = QHBoxLayout(self.buttons_box)
        self.button_lamps: list[QLabel] = []

        self.bind_box = bind_box = QGroupBox(
            "Functions: click Bind, then move the axis or press the button"
        )
        grid = QGridLayout(bind_box)
        self.value_labels: dict[str, QLabel] = {}
        self.bind_buttons: dict[str, QPushButton] = {}
        for row, (name, label, _kind) in enumerate(BINDINGS):
            value = QLabel("–")
            bind = QPushButton("Bind")
            bind.clicked.connect(lambda _=False, n=name: self.start_binding(n))
            clear = QPushButton("Clear")
            clear.clicked.connect(lambda _=False, n=name: self._set_field(n, None))
            grid.addWidget(QLabel(label), row, 0)
            grid.addWidget(value, row, 1)
            grid.addWidget(bind, row, 2)
            grid.addWidget(clear, row, 3)
            self.value_labels[name] = value
            self.bind_buttons[name] = bind
        self.invert_x = QCheckBox("Invert left/right")
        self.invert_y = QCheckBox("Invert down/up")
        self.invert_speed = QCheckBox("Invert speed axis")
        for box, name in (
            (self.invert_x, "invert_arm_x"),
            (self.invert_y, "invert_arm_y"),
            (self.invert_speed, "invert_speed"),
        ):
            box.toggled.connect(lambda on, n=name: self._set_field(n, bool(on)))
        self.deadzone = GuardedDoubleSpinBox()
        self.deadzone.setRange(0.0, 0.5)
        self.deadzone.setSingleStep(0.02)
        self.deadzone.valueChanged.connect(lambda v: self._set_field("deadzone", float(v)))
        options = QHBoxLayout()
        for w in (self.invert_x, self.invert_y, self.invert_speed):
            options.addWidget(w)
        #: What edits a pad's mapping: only usable while a pad is connected (a Bind with no
        #: pad would wait for an axis that cannot move).
        self._pad_controls: list[QWidget] = [
            bind_box, self.invert_x, self.invert_y, self.invert_speed, self.deadzone,
        ]  # fmt: skip
        options.addWidget(QLabel("Deadzone"))
        options.addWidget(self.deadzone)
        self.calibrate_button = QPushButton("Stick at rest: calibrate neutral")
        self.calibrate_button.clicked.connect(self._on_calibrate)
        self._pad_controls.append(self.calibrate_button)
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Save | QDialogButtonBox.StandardButton.Close
        )
        buttons.accepted.connect(self.save)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addWidget(self.device_label)
        layout.addWidget(self.axes_box)
        layout.addWidget(self.buttons_box)
        layout.addWidget(bind_box)
        layout.addLayout(options)
        layout.addWidget(self.calibrate_button)
        layout.addWidget(self.status)
        layout.addWidget(buttons)
        self._show_profile()
        self.timer = QTimer(self)
        self.timer.setInterval(33)
        self.timer.timeout.connect(self.refresh)
        self.timer.start()
        self.refresh()

    # ----- profile fields

    def _show_profile(self) -> None:
        p = self.profile
        for name, _label, kind in BINDINGS:
            value = getattr(p, name) if p is not None else None
            self.value_labels[name].setText("–" if value is None else f"{kind} {value}")
        for box, name in (
            (self.invert_x, "invert_arm_x"),
            (self.invert_y, "invert_arm_y"),
            (self.invert_speed, "invert_speed"),
        ):
            box.blockSignals(True)
            box.setChecked(bool(p is not None and getattr(p, name)))
            box.blockSignals(False)
        self.deadzone.blockSignals(True)
        self.deadzone.setValue(p.deadzone if p is not None else 0.1)
        self.deadzone.blockSignals(False)

    def _set_field(self, name: str, value: object) -> None:
        if self.profile is None:
            return
        self.profile = replace(self.profile, **{name: value})
        self._show_profile()
        self.status.setText("Changed; Save to use it.")

    def start_binding(self, name: str) -> None:
        sample = self.joystick.latest()
        self.binding = name
        self._baseline_axes = sample.raw_axes
        self._baseline_buttons = sample.raw_buttons
        kind = dict((n, k) for n, _l, k in BINDINGS)[name]
        self.status.setText("Move the axis now…" if kind == "axis" else "Press the button now…")

    def save(self) -> bool:
        if self.profile is None:
            self.status.setText("No joystick is connected.")
            return False
        try:
            self.joystick.set_profile(self.profile)
        except (ProfileError, InputError) as exc:
            self.status.setText(f"Not saved: {exc}")
            return False
        self.status.setText("Saved. The pad uses this mapping now and when plugged in again.")
        return True

    def _on_calibrate(self) -> None:
        try:
            self.profile = self.joystick.calibrate_neutral()
        except (InputError, ProfileError) as exc:
            self.status.setText(f"Not calibrated: {exc}")
            return
        self._show_profile()
        self.status.setText("Neutral calibrated and saved.")

    # ----- live view

    def refresh(self) -> None:
        sample = self.joystick.latest()
        active = next((d for d in self.joystick.devices() if d.is_active), None)
        for w in self._pad_controls:
            w.setEnabled(active is not None)
        if active is None:
            self.device_label.setText(
                "<b>No joystick connected.</b> Plug one in to edit its mapping."
            )
            if self.binding is not None:
                self.binding = None
                self.status.setText("The joystick was unplugged: nothing was bound.")
        else:
            self.device_label.setText(f"<b>{active.name}</b>  GUID {active.guid}")
            if self.profile is None or self.profile.guid != active.guid:
                self.profile = self.joystick.profile
                self._show_profile()
        axes, buttons = sample.raw_axes, sample.raw_buttons
        while len(self.axis_bars) < len(axes):
            i = len(self.axis_bars)
            bar = QProgressBar()
            bar.setRange(-100, 100)
            bar.setFormat(f"axis {i}: %v")
            self.axes_layout.addWidget(bar, i // 2, i % 2)
            self.axis_bars.append(bar)
        for bar, value in zip(self.axis_bars, axes, strict=False):
            bar.setValue(round(value * 100))
        while len(self.button_lamps) < len(buttons):
            lamp = QLabel(str(len(self.button_lamps)))
            lamp.setAlignment(Qt.AlignmentFlag.AlignCenter)
            lamp.setFixedSize(26, 26)
            self.buttons_layout.addWidget(lamp)
            self.button_lamps.append(lamp)
        for lamp, down in zip(self.button_lamps, buttons, strict=False):
            lamp.setStyleSheet(
                "border-radius: 13px; background: %s; color: %s;"
                % (("#2e7d32", "white") if down else ("#cfd8dc", "#37474f"))
            )
        self._check_binding(axes, buttons)

    def _check_binding(self, axes: tuple[float, ...], buttons: tuple[bool, ...]) -> None:
        name = self.binding
        if name is None:
            return
        kind = dict((n, k) for n, _l, k in BINDINGS)[name]
        if kind == "axis":
            base = self._baseline_axes
            for i, value in enumerate(axes):
                start = base[i] if i < len(base) else 0.0
                if abs(value - start) >= BIND_AXIS_MOVE:
                    self.binding = None
                    self._set_field(name, i)
                    self.status.setText(f"Bound to axis {i}. Save to use it.")
                    return
        else:
            base = self._baseline_buttons
            for i, down in enumerate(buttons):
                if down and not (base[i] if i < len(base) else False):
                    self.binding = None
                    self._set_field(name, i)
                    self.status.setText(f"Bound to button {i}. Save to use it.")
                    return

    def closeEvent(self, event) -> None:  # Qt override
        self.binding = None
        super().closeEvent(event)
