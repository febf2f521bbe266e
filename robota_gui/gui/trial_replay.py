"""`TrialReplay`: a recorded trial's samples (`SessionStore.load_samples`) replayed with a
scrubber through the live view's `RobotView`: the striking arm from telemetry and the stick's
aim as a ghost arm. The teleop loop records no ball positions, so no ball is drawn."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QSlider, QVBoxLayout, QWidget

from robota_gui.gui.robot_view import RobotView
from robota_gui.robot import RobotState

PLAY_HZ = 30


class TrialReplay(QWidget):
    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.view = RobotView()
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setEnabled(False)
        self.play_button = QPushButton("Play")
        self.play_button.setEnabled(False)
        self.label = QLabel("Select a trial with recorded samples to replay it.")
        self.label.setWordWrap(True)
        row = QHBoxLayout()
        row.addWidget(self.play_button)
        row.addWidget(self.slider, 1)
        layout = QVBoxLayout(self)
        layout.addWidget(self.view, 1)
        layout.addLayout(row)
        layout.addWidget(self.label)
        self._t_ms = np.zeros(0)
        self._th1 = np.zeros(0)
        self._th2 = np.zeros(0)
        self._aim_t = np.zeros(0)
        self._aim1 = np.zeros(0)
        self._aim2 = np.zeros(0)
        self._title = ""
        self._timer = QTimer(self)
        self._timer.setInterval(int(1000 / PLAY_HZ))
        self._timer.timeout.connect(self._on_tick)
        self.slider.valueChanged.connect(self._on_scrub)
        self.play_button.clicked.connect(self._on_play)

    @property
    def n_frames(self) -> int:
        return int(self._t_ms.size)

    def clear(self, message: str = "Select a trial with recorded samples to replay it.") -> None:
        self._timer.stop()
        self._t_ms = np.zeros(0)
        self.slider.setEnabled(False)
        self.play_button.setEnabled(False)
        self.view.set_state(None)
        self.view.set_aim(None)
        self.label.setText(message)

    def set_samples(self, samples: dict, title: str = "") -> None:
        """Show a trial's samples; without telemetry there is nothing to replay."""
        t = np.asarray(samples.get("tel_t_robot_ms", ()), dtype=float)
        if t.size == 0:
            self.clear(f"{title}: no telemetry samples were recorded for this trial.")
            return
        self._timer.stop()
        self._t_ms = t
        self._th1 = np.asarray(samples.get("tel_theta1_deg", np.zeros_like(t)), dtype=float)
        self._th2 = np.asarray(samples.get("tel_theta2_deg", np.zeros_like(t)), dtype=float)
        self._host_s = np.asarray(samples.get("tel_t_host_s", np.zeros_like(t)), dtype=float)
        self._aim_t = np.asarray(samples.get("input_t_s", ()), dtype=float)
        self._aim1 = np.asarray(samples.get("aim_theta1_deg", ()), dtype=float)
        self._aim2 = np.asarray(samples.get("aim_theta2_deg", ()), dtype=float)
        self._title = title
        self.slider.blockSignals(True)
        self.slider.setRange(0, t.size - 1)
        self.slider.setValue(0)
        self.slider.blockSignals(False)
        self.slider.setEnabled(True)
        self.play_button.setEnabled(True)
        self.show_frame(0)

    def show_frame(self, i: int) -> None:
        if not self.n_frames:
            return
        i = int(min(max(i, 0), self.n_frames - 1))
        state = RobotState(
            t_robot_ms=float(self._t_ms[i]),
            t_host_s=float(self._host_s[i]) if self._host_s.size > i else 0.0,
            theta1_deg=float(self._th1[i]),
            theta2_deg=float(self._th2[i]),
            launch_arm="idle",
            strike_arm="striking" if i > 0 else "idle",
            is_estopped=False,
            trial_active=True,
        )
        self.view.set_state(state)
        if self._aim_t.size and self._host_s.size > i:
            j = int(np.searchsorted(self._aim_t, self._host_s[i], side="right")) - 1
            j = min(max(j, 0), self._aim_t.size - 1)
            self.view.set_aim((float(self._aim1[j]), float(self._aim2[j])))
        elapsed = self._t_ms[i] - self._t_ms[0]
        self.label.setText(
            f"{self._title}  frame {i + 1}/{self.n_frames}, {elapsed:.0f} ms after the first "
            f"sample; θ1 {self._th1[i]:.1f}°, θ2 {self._th2[i]:.1f}°"
        )

    def _on_scrub(self, value: int) -> None:
        self.show_frame(value)

    def _on_play(self) -> None:
        if self._timer.isActive():
            self._timer.stop()
            self.play_button.setText("Play")
            return
        if self.slider.value() >= self.n_frames - 1:
            self.slider.setValue(0)
        self.play_button.setText("Pause")
        self._timer.start()

    def _on_tick(self) -> None:
        # Real time: advance by the robot time one tick covers.
        i = self.slider.value()
        if i >= self.n_frames - 1:
            self._timer.stop()
            self.play_button.setText("Play")
            return
        target = self._t_ms[i] + 1000.0 / PLAY_HZ
        j = int(np.searchsorted(self._t_ms, target, side="left"))
        self.slider.setValue(max(j, i + 1))
