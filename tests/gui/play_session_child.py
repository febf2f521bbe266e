"""Child process for the kill test: opens the real window on a real-time simulator, starts a
human session and lets a scripted volunteer play until the parent kills it (SIGKILL).

Usage: python play_session_child.py SESSIONS_DIR PROFILES_DIR
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def main() -> int:
    from PySide6.QtWidgets import QApplication

    from robota_gui.app import build_services
    from robota_gui.config import Config, RobotConfig, SessionsConfig
    from robota_gui.gui.main_window import MainWindow
    from robota_gui.gui.session_dialogs import NewSessionRequest
    from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
    from robota_gui.teleop import PlannedTrial, ScriptedVolunteer

    app = QApplication(sys.argv[:1])
    config = Config(
        robot=RobotConfig(port="sim", sim_seed=9, sim_wear_per_launch=0.0, sim_realtime=True),
        sessions=SessionsConfig(root=sys.argv[1]),
    )
    services = build_services(config, profile_dir=sys.argv[2], use_joystick=False)
    window = MainWindow(services)
    window.show()
    deadline = time.monotonic() + 10
    while window.watcher.snapshot().phase != "connected":
        app.processEvents()
        time.sleep(0.01)
        if time.monotonic() > deadline:
            print("NOT CONNECTED", flush=True)
            return 1
    writer = window.human_tab.start_new_session(
        NewSessionRequest("S42", "op", False, 50, "", "direct", "auto", 0.0)
    )
    plan = [
        PlannedTrial(0.97, 220.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG),
        PlannedTrial(0.85, 150.0, -30.0, 0.0),
    ]
    volunteer = ScriptedVolunteer(
        plan, services.connection.robot.identity.limits, is_repeating=True
    )
    volunteer.bind(services.teleop).input.start()
    services.teleop.set_active_input(volunteer.input)
    print("READY", writer.session_id, flush=True)
    return app.exec()


if __name__ == "__main__":
    raise SystemExit(main())
