"""Helpers for the Human session GUI tests: the app built on a real-time simulator and a
temporary folder, a virtual SDL pad, and a player that drives trials through the pad the way a
volunteer does (speed axis, launch button, stick push)."""

from __future__ import annotations

import threading
from dataclasses import replace

import pytest

from robota_gui.app import build_services
from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.gui.main_window import MainWindow
from robota_gui.gui.session_dialogs import NewSessionRequest
from robota_gui.inputs import VirtualJoystick
from robota_gui.teleop import angles_to_stick

DEADZONE = 0.1
LAUNCH, STOP, HIT_BUTTON, MISS_BUTTON = 0, 1, 2, 3


def make_config(tmp_path, **robot) -> Config:
    options = {"port": "sim", "sim_seed": 5, "sim_wear_per_launch": 0.0, "sim_realtime": True}
    return Config(
        robot=RobotConfig(**{**options, **robot}),
        sessions=SessionsConfig(root=str(tmp_path / "sessions")),
    )


@pytest.fixture
def app_services(tmp_path):
    services = build_services(make_config(tmp_path), profile_dir=tmp_path / "profiles")
    yield services
    services.close()


def open_window(qtbot, services, *, timeout_ms: int = 5000) -> MainWindow:
    """The main window on `services`, shown and connected to its robot."""
    w = MainWindow(services)
    w.is_close_asked = False  # pytest-qt closes the window before the test's shutdown
    qtbot.addWidget(w)
    w.show()
    qtbot.waitUntil(lambda: w.watcher.snapshot().phase == "connected", timeout=timeout_ms)
    return w


def session_request(**changes) -> NewSessionRequest:
    """What the New session dialog returns: volunteer S07, operator ab, 20 trials."""
    values = dict(
        subject_id="S07",
        operator="ab",
        is_pilot=False,
        quota=20,
        notes="test session",
        speed_mode="direct",
        strike_trigger="auto",
        review_s=0.0,
    )
    values.update(changes)
    return NewSessionRequest(**values)


@pytest.fixture
def window(qtbot, app_services):
    w = open_window(qtbot, app_services)
    yield w
    w.shutdown()


class TrialRecorder:
    """Collects the robot's own TRIAL_DONE reports (what the simulator executed)."""

    def __init__(self, connection) -> None:
        self.done: list = []
        self._lock = threading.Lock()
        self._unsubscribe = connection.subscribe(self._on)

    def _on(self, event) -> None:
        if event.kind == "trial_done":
            with self._lock:
                self.done.append(event)

    def close(self) -> None:
        self._unsubscribe()


class PadPlayer:
    """Plays trials through a virtual pad plugged into the app's joystick layer."""

    def __init__(self, qtbot, services) -> None:
        self.qtbot = qtbot
        self.services = services
        self.js = services.joystick
        self.pad: VirtualJoystick | None = None

    def plug(self) -> VirtualJoystick:
        js = self.js
        pad = js.attach_virtual_pad(6, 12)
        self.pad = pad
        self.qtbot.waitUntil(
            lambda: js.profile is not None and any(d.is_active for d in js.devices()),
            timeout=3000,
        )
        # The speed level from axis 2 (a throttle), so a trial sets it in one move.
        js.set_profile(replace(js.profile, speed_axis=2), save=False)
        teleop = self.services.teleop
        self.qtbot.waitUntil(lambda: teleop.active_input is js, timeout=3000)
        return pad

    def unplug(self) -> None:
        if self.pad is not None and self.pad.is_attached:
            self.pad.detach()
        self.pad = None

    @property
    def snap(self):
        return self.services.teleop.snapshot()

    def stick(self, x: float, y: float) -> None:
        """Put the shaped stick at (x, y) in [-1, 1] (undoing the deadzone and y inversion)."""

        def raw(v: float) -> float:
            return 0.0 if v == 0 else (DEADZONE + abs(v) * (1 - DEADZONE)) * (1 if v > 0 else -1)

        assert self.pad is not None
        self.pad.set_axis(0, raw(x))
        self.pad.set_axis(1, -raw(y))

    def aim(self, theta1_deg: float, theta2_deg: float) -> None:
        robot = self.services.connection.robot
        self.stick(*angles_to_stick(theta1_deg, theta2_deg, robot.identity.limits))

    def speed(self, v: float) -> None:
        assert self.pad is not None
        self.pad.set_axis(2, 2.0 * v - 1.0)
        self.qtbot.waitUntil(lambda: abs(self.js.latest().speed - v) < 0.005, timeout=2000)

    def tap(self, button: int) -> None:
        assert self.pad is not None
        # SDL keeps only the newest state between two reads: hold until the press was seen.
        self.pad.set_button(button, True)
        self.qtbot.waitUntil(lambda: self._button(button), timeout=2000)
        self.pad.set_button(button, False)
        self.qtbot.waitUntil(lambda: not self._button(button), timeout=2000)

    def _button(self, button: int) -> bool:
        raw = self.js.latest().raw_buttons
        return button < len(raw) and raw[button]

    def _robot_ready(self) -> bool:
        st = self.snap.robot_state
        return st is not None and st.launch_arm == "idle" and not st.trial_active

    def launch(self, v: float) -> None:
        self.qtbot.waitUntil(lambda: self.snap.state == "armed", timeout=5000)
        self.stick(0.0, 0.0)
        self.speed(v)
        # Like a volunteer, press again when the robot was still busy with the last ball.
        for _ in range(10):
            self.qtbot.waitUntil(self._robot_ready, timeout=3000)
            self.tap(LAUNCH)
            try:
                self.qtbot.waitUntil(lambda: self.snap.state == "launched", timeout=300)
                return
            except Exception:
                if "busy" not in self.snap.message:
                    break
        raise AssertionError(f"no launch: {self.snap.message} ({self.snap.state})")

    def play(self, v: float, strike_after_ms: int, theta1_deg: float, theta2_deg: float):
        """One whole trial; returns the committed record."""
        n = len(self.snap.trials)
        self.launch(v)
        # The volunteer's reaction time is the behaviour under test, not a wait for a condition.
        self.qtbot.wait(strike_after_ms)
        self.aim(theta1_deg, theta2_deg)
        self.qtbot.waitUntil(lambda: self.snap.state != "launched", timeout=2000)
        self.stick(0.0, 0.0)
        self.qtbot.waitUntil(lambda: len(self.snap.trials) > n, timeout=5000)
        return self.snap.trials[-1]
