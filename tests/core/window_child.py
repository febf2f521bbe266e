"""A window process for the control-core tests: it builds the app's services with the core in
its own process, on the robot at argv[1], plays one whole keyboard trial, launches a second
and then says `IN_FLIGHT <core pid> <session id>` and waits to be killed."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from robota_gui.app import build_services
from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.storage import SessionMeta, new_session_id


def wait_for(predicate, keyboard, timeout_s: float = 30.0) -> None:
    """Poll, beating the keyboard's heartbeat as the window's key filter does."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError("the window child waited in vain")
        keyboard.heartbeat()
        time.sleep(0.01)


def main() -> None:
    port, root = sys.argv[1], Path(sys.argv[2])
    config = Config(robot=RobotConfig(port=port), sessions=SessionsConfig(root=str(root)))
    services = build_services(
        config, profile_dir=root / "profiles", use_joystick=False, separate_core=True
    )
    services.connection.connect()
    teleop, keyboard = services.teleop, services.keyboard
    sid = new_session_id("kill")
    writer = services.session_writers.create(
        SessionMeta(session_id=sid, kind="human", subject_id="V1")
    )
    teleop.start_session(writer, quota=5)
    wait_for(lambda: teleop.snapshot().state == "armed", keyboard)
    # Launch, strike, and accept the outcome at once: one committed trial.
    keyboard.press("Space")
    keyboard.release("Space")
    wait_for(lambda: teleop.snapshot().state == "launched", keyboard)
    keyboard.press("Space")
    keyboard.release("Space")
    wait_for(lambda: teleop.snapshot().state in ("outcome", "reset", "armed"), keyboard)
    teleop.accept_outcome()
    wait_for(lambda: len(teleop.snapshot().trials) == 1, keyboard)
    wait_for(lambda: teleop.snapshot().state == "armed", keyboard)
    keyboard.press("Space")  # the second launch: this trial is in flight when we die
    keyboard.release("Space")
    wait_for(lambda: teleop.snapshot().state == "launched", keyboard)
    print(f"IN_FLIGHT {services.core.pid} {sid}", flush=True)
    while True:
        keyboard.heartbeat()
        time.sleep(0.02)


if __name__ == "__main__":
    main()
