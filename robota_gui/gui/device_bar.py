"""The device bar across the top of the window: the robot (port picker, connect, state light,
round-trip time, telemetry rate, errors in words) and the joystick (device picker, state, input
age, mapping editor). It pulls state on the window's timer; connecting runs off the GUI thread.
"""

from __future__ import annotations

import contextlib

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QComboBox,
    QFrame,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from robota_gui.gui.elided_label import ElidedLabel
from robota_gui.gui.guarded_fields import GuardedComboBox
from robota_gui.gui.modal_heartbeat import ask_yes_no
from robota_gui.gui.robot_watcher import LinkSnapshot, RobotWatcher
from robota_gui.gui.settings_store import SettingsStore
from robota_gui.robot.ports import SIMULATOR_PORT, PortInfo
from robota_gui.services import AppServices
from robota_gui.teleop import TeleopSnapshot

_LIGHT_COLOURS = {"green": "#2e7d32", "amber": "#f9a825", "red": "#c62828", "grey": "#9e9e9e"}
_KEYBOARD = "__keyboard__"
_OTHER = "__other__"


def port_label(p: PortInfo) -> str:
    """One line for the port picker: device, description and VID:PID (short: at 1024 pixels
    the picker is about 170 wide; the item's tooltip says the rest)."""
    if p.is_simulator:
        return "Built-in simulator"
    parts = [p.device]
    if p.description:
        parts.append(f"– {p.description}")
    if p.vid_pid:
        parts.append(f"[{p.vid_pid}]")
    return " ".join(parts)


def link_words(link: LinkSnapshot) -> str:
    """The robot's state in few words: the port is in the picker beside it, so "Connected to
    SIM-0001 on built-in simulator" is "Connected: SIM-0001" here (the tooltip has it all)."""
    if link.phase == "connected" and link.identity is not None:
        return f"Connected: {link.identity.serial_number}"
    return link.words


def _text_width(button: QPushButton, text: str) -> int:
    """The width `button` asks for with `text` on it."""
    shown = button.text()
    button.setText(text)
    width = button.sizeHint().width()
    button.setText(shown)
    return width


#: A picker is at least this wide, and wide enough for its choice up to `_COMBO_MAX_PX`.
_COMBO_MIN_PX, _COMBO_MAX_PX = 170, 290


def fit_combo(combo: QComboBox) -> None:
    """Widen `combo` to show its current choice whole (within the bounds): a long status
    beside it is elided instead, and says all in its tooltip; the choice has no tooltip."""
    arrow_and_frame = 44
    text = combo.currentText()
    width = combo.fontMetrics().horizontalAdvance(text) + arrow_and_frame
    combo.setMinimumWidth(min(max(_COMBO_MIN_PX, width), _COMBO_MAX_PX))


def _light(colour: str) -> str:
    return (
        f"background: {_LIGHT_COLOURS[colour]}; border-radius: 8px; min-width: 16px;"
        " max-width: 16px; min-height: 16px; max-height: 16px;"
    )


class DeviceBar(QFrame):
    def __init__(
        self,
        services: AppServices,
        watcher: RobotWatcher,
        settings: SettingsStore,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.services = services
        self.watcher = watcher
        self.settings = settings
        self.is_keyboard_chosen = False  # the operator picked the keyboard over a pad
        #: Set in a read-only window: the recording window drives the robot, this one never
        #: opens it.
        self.read_only_reason = ""
        #: The window's `ModalHeartbeat`, kept while the disconnect question is up.
        self.modal_heartbeat = None
        self.setFrameShape(QFrame.Shape.StyledPanel)
        self.setObjectName("deviceBar")
        self.setStyleSheet("QFrame#deviceBar { background: #eef1f6; }")

        # --- robot
        self.port_combo = GuardedComboBox()
        self.port_combo.setEditable(True)  # a pyserial URL (socket://host:port) can be typed
        # Narrow enough for a 1280-pixel screen; the combo shows the port's start and the
        # rest scrolls, as a line edit does.
        self.port_combo.setMinimumWidth(170)
        self.port_combo.setSizeAdjustPolicy(
            QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon
        )
        self.port_combo.setMinimumContentsLength(18)
        self.port_combo.setToolTip("Robot port: the built-in simulator, a serial port, or a URL")
        self.port_combo.currentIndexChanged.connect(lambda _i: fit_combo(self.port_combo))
        self.refresh_button = QToolButton()
        self.refresh_button.setText("⟳")
        self.refresh_button.setToolTip("Look for serial ports again")
        self.refresh_button.clicked.connect(self._on_refresh_ports)
        self.connect_button = QPushButton("Connect")
        self.connect_button.clicked.connect(self._on_connect_clicked)
        # As wide as its longest text: "Connect" <-> "Disconnect" must not move the bar.
        self.connect_button.setFixedWidth(
            max(_text_width(self.connect_button, t) for t in ("Connect", "Disconnect"))
        )
        self.robot_light = QLabel()
        self.robot_light.setStyleSheet(_light("grey"))
        self.robot_words = ElidedLabel("Disconnected", min_width=120)
        self.robot_words.setMaximumWidth(300)
        self.rtt_label = QLabel("RTT –")
        self.rtt_label.setFixedWidth(92)
        self.hz_label = QLabel("TEL – Hz")
        self.hz_label.setFixedWidth(80)
        self.robot_error = QLabel("")
        self.robot_error.setStyleSheet("color: #b71c1c;")
        self.robot_error.setWordWrap(True)
        self.robot_error.setVisible(False)

        # --- joystick
        self.input_combo = GuardedComboBox()
        self.input_combo.setMinimumWidth(170)
        self.input_combo.setSizeAdjustPolicy(
            QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon
        )
        self.input_combo.setMinimumContentsLength(18)
        self.input_combo.setToolTip("Which device steers the arm")
        self.input_combo.activated.connect(self._on_input_chosen)
        self.input_combo.currentIndexChanged.connect(lambda _i: fit_combo(self.input_combo))
        self.input_light = QLabel()
        self.input_light.setStyleSheet(_light("grey"))
        self.input_words = ElidedLabel("", min_width=120)
        self.input_words.setMaximumWidth(300)
        self.age_label = QLabel("age –")
        self.age_label.setFixedWidth(86)
        self.mapping_button = QPushButton("Mapping…")
        self.mapping_button.setToolTip("Bind axes and buttons, see them live")
        self.mapping_button.clicked.connect(self._on_mapping)
        self.mapping_button.setEnabled(services.joystick is not None)
        self.keys_button = QPushButton("Keys…")
        self.keys_button.setToolTip("Choose which keyboard keys aim, set the speed and launch")
        self.keys_button.clicked.connect(self.open_key_editor)
        #: The window's keyboard filter, paused while the keys are edited (set by the window).
        self.keyboard_filter = None
        self._keys_dialog = None

        robot_row = QHBoxLayout()
        robot_row.addWidget(QLabel("<b>Robot</b>"))
        robot_row.addWidget(self.port_combo, 1)
        robot_row.addWidget(self.refresh_button)
        robot_row.addWidget(self.connect_button)
        robot_row.addWidget(self.robot_light)
        robot_row.addWidget(self.robot_words)
        robot_row.addWidget(self.rtt_label)
        robot_row.addWidget(self.hz_label)
        input_row = QHBoxLayout()
        input_row.addWidget(QLabel("<b>Input</b>"))
        input_row.addWidget(self.input_combo, 1)
        input_row.addWidget(self.mapping_button)
        input_row.addWidget(self.keys_button)
        input_row.addWidget(self.input_light)
        input_row.addWidget(self.input_words)
        input_row.addWidget(self.age_label)
        rows = QVBoxLayout()
        rows.setContentsMargins(0, 0, 0, 0)
        rows.addLayout(robot_row)
        rows.addLayout(input_row)
        rows.addWidget(self.robot_error)
        self.setLayout(rows)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Maximum)
        self._ports: tuple[PortInfo, ...] = ()
        self._device_key: tuple = ()
        self._last_phase = ""
        self._set_ports((PortInfo(SIMULATOR_PORT, "Built-in simulated Robota", is_simulator=True),))
        self._select_port(services.connection.port)
        self._on_refresh_ports()
        self._mapping_dialog = None
        self._is_remembered_pad_applied = False

    # ----- robot

    def chosen_port(self) -> str:
        data = self.port_combo.currentData()
        text = self.port_combo.currentText().strip()
        index = self.port_combo.currentIndex()
        if data and index >= 0 and self.port_combo.itemText(index) == text:
            return str(data)
        return text or SIMULATOR_PORT

    def connect_robot(self, port: str | None = None) -> None:
        if self.read_only_reason:
            return
        port = port or self.chosen_port()
        self.watcher.connect(port)

    def set_read_only(self, reason: str) -> None:
        """This window only views sessions: it never connects the robot (another window
        drives it)."""
        self.read_only_reason = reason
        for widget in (self.connect_button, self.port_combo, self.refresh_button):
            widget.setEnabled(False)
            widget.setToolTip(reason)

    def _on_connect_clicked(self) -> None:
        if self.watcher.snapshot().phase in ("connected", "lost", "connecting"):
            teleop = self.services.teleop
            snap = teleop.snapshot() if teleop is not None else None
            if snap is not None and snap.is_mid_trial:
                text = "A trial is in progress; it will be saved as aborted. Disconnect?"
                if not ask_yes_no(self, "Disconnect the robot", text, self.modal_heartbeat):
                    return
            self.watcher.disconnect()
        else:
            self.connect_robot()

    def _on_refresh_ports(self) -> None:
        self.watcher.refresh_ports()

    def _set_ports(self, ports: tuple[PortInfo, ...]) -> None:
        current = self.chosen_port() if self.port_combo.count() else self.services.connection.port
        self._ports = ports
        self.port_combo.blockSignals(True)
        self.port_combo.clear()
        for p in ports:
            self.port_combo.addItem(port_label(p), p.device)
            words = "no hardware needed" if p.is_simulator else p.manufacturer
            tip = f"{p.device}\n{p.description}\n{words}".strip()
            if p.vid_pid:
                tip += f"\nVID:PID {p.vid_pid}"
            if p.serial_number:
                tip += f"\nserial {p.serial_number}"
            self.port_combo.setItemData(
                self.port_combo.count() - 1, tip, Qt.ItemDataRole.ToolTipRole
            )
        self.port_combo.blockSignals(False)
        self._select_port(current)
        fit_combo(self.port_combo)

    def _select_port(self, port: str) -> None:
        index = self.port_combo.findData(port)
        if index >= 0:
            self.port_combo.setCurrentIndex(index)
        else:
            self.port_combo.setEditText(port)
        # A narrow combo shows where the name begins ("Built-in simulator…"), not its end.
        edit = self.port_combo.lineEdit()
        if edit is not None:
            edit.setCursorPosition(0)

    # ----- inputs

    def _on_input_chosen(self, index: int) -> None:
        teleop = self.services.teleop
        if teleop is None:
            return
        key = self.input_combo.itemData(index)
        if key == _OTHER:
            return
        if key == _KEYBOARD:
            self.is_keyboard_chosen = True
            teleop.set_active_input(self.services.keyboard)
            return
        self.is_keyboard_chosen = False
        js = self.services.joystick
        if js is not None:
            try:
                js.select_device(str(key))
            except Exception as exc:  # SDL thread gone: say so, keep the keyboard
                self.robot_error.setText(f"Could not select the joystick: {exc}")
                return
            self.settings.joystick_guid = str(key)
            teleop.set_active_input(js)

    def _refresh_devices(self) -> None:
        js = self.services.joystick
        devices = js.devices() if js is not None else ()
        other = self._other_input()
        b = self.services.keyboard.bindings
        key = (
            tuple((d.guid, d.instance_id, d.is_active) for d in devices),
            id(other),
            (b.arm_left, b.speed_up, b.speed_down, b.launch),
        )
        if key == self._device_key and self.input_combo.count():
            return
        self._device_key = key
        self.input_combo.blockSignals(True)
        self.input_combo.clear()
        for d in devices:
            self.input_combo.addItem(f"Joystick: {d.name}", d.guid)
        speed = f"{b.speed_up[0] if b.speed_up else '–'}/{b.speed_down[0] if b.speed_down else '–'}"
        launch = b.launch[0] if b.launch else "–"
        self.input_combo.addItem(f"Keyboard ({launch} launch, {speed})", _KEYBOARD)
        self.input_combo.setItemData(
            self.input_combo.count() - 1,
            f"Keyboard: the arrows steer, {speed} set the speed, {launch} launches and "
            "strikes (Keys… changes them)",
            Qt.ItemDataRole.ToolTipRole,
        )
        other = self._other_input()
        if other is not None:
            self.input_combo.addItem(f"Other: {other.name}", _OTHER)
        self.input_combo.blockSignals(False)
        fit_combo(self.input_combo)

    def _other_input(self):
        """The active source when it is neither the pad nor the keyboard (a scripted player)."""
        teleop = self.services.teleop
        if teleop is None:
            return None
        active = teleop.active_input
        if active is self.services.keyboard or active is self.services.joystick:
            return None
        return active

    def _apply_remembered_pad(self) -> None:
        """Once the remembered pad shows up, make it the active one (other pads still work
        when it is absent)."""
        js, guid = self.services.joystick, self.settings.joystick_guid
        if self._is_remembered_pad_applied or js is None or not guid:
            return
        devices = js.devices()
        if any(d.guid == guid for d in devices):
            self._is_remembered_pad_applied = True
            if not any(d.guid == guid and d.is_active for d in devices):
                # SDL thread gone: the first pad simply stays active.
                with contextlib.suppress(Exception):
                    js.select_device(guid)

    def _auto_select_input(self, snap: TeleopSnapshot | None) -> None:
        """A pad wins over the keyboard unless the operator chose the keyboard; never switch
        during a trial."""
        teleop, js = self.services.teleop, self.services.joystick
        if teleop is None or (snap is not None and snap.is_mid_trial):
            return
        has_pad = js is not None and any(d.is_active for d in js.devices())
        active = teleop.active_input
        # Only between the pad and the keyboard: another source (a scripted volunteer) stays.
        if has_pad and not self.is_keyboard_chosen and active is self.services.keyboard:
            teleop.set_active_input(js)
        elif not has_pad and active is js:
            teleop.set_active_input(self.services.keyboard)

    def _current_input_key(self) -> str:
        teleop, js = self.services.teleop, self.services.joystick
        if self._other_input() is not None:
            return _OTHER
        if teleop is None or teleop.active_input is not js or js is None:
            return _KEYBOARD
        active = next((d for d in js.devices() if d.is_active), None)
        return active.guid if active is not None else _KEYBOARD

    def _on_mapping(self) -> None:
        js = self.services.joystick
        if js is None:
            return
        from robota_gui.gui.mapping_editor import MappingEditor

        if self._mapping_dialog is None:
            self._mapping_dialog = MappingEditor(js, self)
        self._mapping_dialog.show()
        self._mapping_dialog.raise_()

    def open_key_editor(self):
        """The keyboard bindings editor (non-modal); keys pressed while it is open edit the
        bindings instead of steering the robot."""
        from robota_gui.gui.key_bindings_editor import (
            SETTINGS_KEY,
            KeyBindingsEditor,
            bindings_to_text,
        )

        if self._keys_dialog is None:
            dialog = KeyBindingsEditor(self.services.keyboard, self)

            def on_finished(result: int) -> None:
                if self.keyboard_filter is not None:
                    self.keyboard_filter.set_paused(False)
                if result == dialog.DialogCode.Accepted:
                    self.settings.set(SETTINGS_KEY, bindings_to_text(dialog.bindings))
                    self.settings.sync()
                self._keys_dialog = None

            dialog.finished.connect(on_finished)
            self._keys_dialog = dialog
        if self.keyboard_filter is not None:
            self.keyboard_filter.set_paused(True)
        self._keys_dialog.show()
        self._keys_dialog.raise_()
        return self._keys_dialog

    # ----- the timer

    @staticmethod
    def _set_light(label: QLabel, colour: str) -> None:
        # setStyleSheet re-polishes the widget: only when the colour really changes.
        if label.property("light") != colour:
            label.setProperty("light", colour)
            label.setStyleSheet(_light(colour))

    def refresh(self, link: LinkSnapshot, snap: TeleopSnapshot | None) -> None:
        ports = self.watcher.ports
        if ports and ports != self._ports:
            self._set_ports(ports)
        self._set_light(self.robot_light, link.light)
        words = link_words(link)
        if self.robot_words.text() != words:
            self.robot_words.setText(words)
            self.robot_words.setToolTip(link.words)
        self.rtt_label.setText(
            f"RTT {link.round_trip_ms:.1f} ms" if link.round_trip_ms is not None else "RTT –"
        )
        self.hz_label.setText(f"TEL {link.telemetry_hz:.0f} Hz")
        if self.robot_error.text() != link.error:
            self.robot_error.setText(link.error)
            self.robot_error.setVisible(bool(link.error))
        busy = link.phase == "connecting"
        is_free = not self.read_only_reason
        self.connect_button.setEnabled(not busy and is_free)
        self.connect_button.setText(
            "Disconnect" if link.phase in ("connected", "lost") else "Connect"
        )
        self.port_combo.setEnabled(link.phase in ("disconnected", "failed") and is_free)
        self.refresh_button.setEnabled(link.phase in ("disconnected", "failed") and is_free)
        if link.phase != self._last_phase:
            self._last_phase = link.phase
            if link.phase == "connected":
                self._select_port(link.port)
                # Only a port that answered is opened at the next start: a remembered port that
                # failed would open the window disconnected on it.
                self.settings.last_port = link.port
                self.settings.sync()
        self._refresh_devices()
        self._apply_remembered_pad()
        self._auto_select_input(snap)
        index = self.input_combo.findData(self._current_input_key())
        if index >= 0 and index != self.input_combo.currentIndex():
            self.input_combo.setCurrentIndex(index)
        if snap is not None:
            ok = snap.is_input_ok
            self._set_light(self.input_light, "green" if ok else "red")
            words = snap.input_name + (": ready" if ok else f": {snap.input_reason}")
            self.input_words.setText(words)
            self.input_words.setToolTip(f"{words}\n{snap.input_state}")
            age = snap.input_age_ms
            self.age_label.setText(f"age {age:.0f} ms" if age < 1e5 else "age –")
