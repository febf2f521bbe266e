"""The window's side of a core that dies mid-trial: the new core records the trial in flight
(aborted, the control core died) in the session the dead one left open, connects back to the
robot by itself, the watcher shows the state it really has, the Human session tab lets go of
the writer the dead core held and says so, and the session resumes."""

from __future__ import annotations

import os
import signal
import sys

import pytest

from robota_gui.app import build_services
from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.gui.main_window import MainWindow
from robota_gui.gui.session_dialogs import NewSessionRequest
from robota_gui.storage import SessionStore

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


def test_a_core_restart_mid_session_leaves_it_to_resume(qtbot, tmp_path):
    config = Config(
        robot=RobotConfig(port="sim", sim_seed=5, sim_wear_per_launch=0.0, sim_realtime=True),
        sessions=SessionsConfig(root=str(tmp_path / "sessions")),
    )
    services = build_services(
        config, profile_dir=tmp_path / "profiles", use_joystick=False, separate_core=True
    )
    window = MainWindow(services)
    window.is_close_asked = False
    qtbot.addWidget(window)
    window.show()
    try:
        qtbot.waitUntil(lambda: window.watcher.snapshot().phase == "connected", timeout=20000)
        tab = window.human_tab
        request = NewSessionRequest(
            subject_id="S07", operator="ab", is_pilot=False, quota=20, notes="",
            speed_mode="direct", strike_trigger="auto", review_s=0.0,
        )  # fmt: skip
        writer = tab.start_new_session(request)
        assert writer is not None
        session_id = writer.session_id
        qtbot.waitUntil(lambda: tab.teleop.snapshot().session_id == session_id, timeout=10000)
        keyboard = services.keyboard

        def beating(predicate):
            def check() -> bool:
                keyboard.heartbeat()  # as the window's key filter does while a key is down
                return predicate()

            return check

        qtbot.waitUntil(beating(lambda: tab.teleop.snapshot().state == "armed"), timeout=10000)
        keyboard.press("Space")  # launch: this trial is in flight when the core dies
        keyboard.release("Space")
        qtbot.waitUntil(
            beating(lambda: (tab.teleop.snapshot().since_launch_s or 0.0) > 0.2), timeout=10000
        )

        first = services.core.pid
        os.kill(first, signal.SIGKILL)
        core = services.core
        # The robot went with the dead core: the watcher says so at once, never "connected"
        # while the core has no robot ...
        qtbot.waitUntil(lambda: window.watcher.snapshot().phase != "connected", timeout=10000)
        shown = window.watcher.snapshot()
        assert shown.phase == "connecting" and "restarted" in shown.words, shown
        qtbot.waitUntil(lambda: core.pid != first and core.is_alive, timeout=30000)
        qtbot.waitUntil(lambda: tab.writer is None, timeout=10000)
        assert "started again" in tab.last_problem and "Resume" in tab.last_problem
        assert session_id in tab.last_problem

        store = SessionStore(tmp_path / "sessions")
        # The new core recorded the trial the dead one had in flight, and left it open.
        qtbot.waitUntil(lambda: len(store.load(session_id).trials) == 1, timeout=20000)
        loaded = store.load(session_id)
        assert loaded.is_open  # the dead core never closed it
        (lost,) = loaded.trials
        assert lost.outcome == "aborted" and lost.outcome_source == "none"
        assert lost.abort_cause == "core_lost" and lost.aborted_by == "system"
        assert "control core died" in lost.reason
        assert lost.speed == pytest.approx(lost.extra["commanded_speed"], abs=0.01)
        assert lost.extra["t_launch_ms"] is not None  # the robot's LAUNCHED, as pushed
        # ... and the new core connects back to the same port without anyone clicking Connect.
        qtbot.waitUntil(lambda: window.watcher.snapshot().phase == "connected", timeout=20000)
        assert core.status.has_robot and core.status.port == "sim" and core.pid != first
        assert core.status.owner is None  # the session that held the robot died with its core
        resumed = tab.resume_session(session_id)
        assert resumed is not None and resumed.session_id == session_id
        qtbot.waitUntil(lambda: tab.teleop.snapshot().session_id == session_id, timeout=10000)
    finally:
        window.shutdown()
        services.close()


def test_a_core_that_cannot_start_runs_in_the_window(tmp_path):
    from robota_gui.app import build_services as real_build
    from robota_gui.app import services_for_window

    def build(config, **kwargs):
        if kwargs.get("separate_core"):  # as a missing interpreter does, in Popen
            raise FileNotFoundError(2, "No such file or directory", "python3.11")
        return real_build(config, profile_dir=tmp_path / "profiles", use_joystick=False, **kwargs)

    config = Config(
        robot=RobotConfig(port="sim", sim_seed=5, sim_wear_per_launch=0.0),
        sessions=SessionsConfig(root=str(tmp_path / "sessions")),
    )
    services = services_for_window(config, None, build=build)
    try:
        assert services.core is None and services.inline_core is not None
        assert any("could not start in its own process" in p for p in services.problems)
        identity = services.connection.connect()  # the core in this process drives the robot
        assert identity.model == "Robota"
    finally:
        services.close()
