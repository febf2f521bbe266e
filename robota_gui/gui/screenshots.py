"""`python -m robota_gui.gui.screenshots DIR`: renders the main window in its main states (start,
the same on a 1024 x 768 screen, session armed with the first-session hint, ball in flight,
striking, ball passed, trials with the scatter, STOP latched, link lost, dialogs, a read-only
second window) on the built-in simulator, plus the states other tabs offer via
`screenshot_states`."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path


def _wait(app, condition: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        app.processEvents()
        time.sleep(0.003)
    return True


def _settle(app, seconds: float = 0.08) -> None:
    _wait(app, lambda: False, seconds)


def render(out_dir: Path, *, with_joystick: bool = True) -> list[Path]:
    """Render every state into `out_dir`; returns the files written."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    from PySide6.QtWidgets import QApplication

    from robota_gui.config import Config, RobotConfig, SessionsConfig
    from robota_gui.gui.main_window import MainWindow
    from robota_gui.gui.session_dialogs import NewSessionDialog, NewSessionRequest
    from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
    from robota_gui.services import build_services
    from robota_gui.teleop import PlannedTrial, ScriptedVolunteer

    out_dir.mkdir(parents=True, exist_ok=True)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    from robota_gui.gui.gui_gc import GuiThreadCollector

    _collector = GuiThreadCollector(app)  # as the app does: workers run while it renders
    written: list[Path] = []
    with tempfile.TemporaryDirectory(prefix="robota-shots-") as tmp:
        config = Config(
            robot=RobotConfig(port="sim", sim_seed=11, sim_wear_per_launch=0.0),
            sessions=SessionsConfig(root=str(Path(tmp) / "sessions")),
        )
        services = build_services(
            config, profile_dir=Path(tmp) / "profiles", use_joystick=with_joystick
        )
        pad = None
        window = MainWindow(services)
        try:
            if services.joystick is not None:
                from robota_gui.inputs import VirtualJoystick

                try:
                    pad = VirtualJoystick.attach(
                        6,
                        12,
                        name="Virtual Robota pad",
                        run_in_sdl=services.joystick.call_in_sdl_thread,
                    )
                except Exception:  # no virtual joystick support: the keyboard is shown
                    pad = None
            window.resize(1440, 920)
            window.show()

            def shot(stem: str, widget=None, settle_s: float = 0.08) -> None:
                _settle(app, settle_s)
                window.refresh()
                path = out_dir / f"{stem}.png"
                (widget or window).grab().save(str(path))
                written.append(path)

            _wait(app, lambda: window.watcher.snapshot().phase == "connected")
            shot("01-start-connected")
            window.resize(1004, 728)  # a 1024 x 768 screen less its taskbar and the frame
            shot("01b-start-1024x768", settle_s=0.2)
            window.resize(1440, 920)

            teleop = services.teleop
            tab = window.human_tab
            tab.start_new_session(
                NewSessionRequest("S07", "ab", False, 20, "screenshot demo", "direct", "auto", 0.0)
            )
            hit = PlannedTrial(0.96, 230.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
            plan = [
                hit,
                PlannedTrial(0.85, 120.0, -25.0, 5.0),
                PlannedTrial(0.93, 300.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG),
                PlannedTrial(0.72, 420.0, -60.0, -80.0),
                PlannedTrial(0.99, 180.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG),
                PlannedTrial(0.55, 2600.0, -20.0, 0.0),  # too late: the ball passes first
            ]
            limits = services.connection.robot.identity.limits
            volunteer = ScriptedVolunteer(plan, limits, is_repeating=True, launch_after_ms=400)
            volunteer.bind(teleop).input.start()
            teleop.set_active_input(volunteer.input)
            _wait(app, lambda: teleop.snapshot().state == "armed")
            shot("02-session-armed")

            def flying() -> bool:
                st = teleop.snapshot().robot_state
                return st is not None and st.ball_x_m is not None and st.ball_x_m > 0.15

            _wait(app, flying)
            shot("03-ball-in-flight")

            def swinging() -> bool:
                snap = teleop.snapshot()
                st = snap.robot_state
                return snap.state == "striking" and st is not None and st.theta2_deg > -20

            _wait(app, swinging)
            shot("04-striking", settle_s=0.0)

            def passed() -> bool:
                snap = teleop.snapshot()
                return snap.state == "launched" and snap.is_ball_passed

            _wait(app, passed, 40.0)
            shot("04b-ball-passed", settle_s=0.0)
            _wait(app, lambda: len(teleop.snapshot().trials) >= 12, 40.0)
            _wait(app, lambda: teleop.snapshot().state == "reset")
            shot("05-trials-and-scatter")
            close_box, _ = window.close_box(window.running_work())
            close_box.show()
            shot("05b-close-confirmation", close_box)
            close_box.close()

            window.stop_control.press("screenshot")
            _wait(app, lambda: teleop.snapshot().is_stop_latched)
            shot("06-stop-latched")
            window.stop_control.reset(confirm=False)
            _wait(app, lambda: not teleop.snapshot().is_stop_latched)

            sim = services.connection.simulator
            sim.disconnect()
            _wait(app, lambda: window.watcher.snapshot().phase == "lost", 5.0)
            shot("07-link-lost")
            sim.restore()
            _wait(app, lambda: window.watcher.snapshot().phase == "connected", 10.0)

            dialog = NewSessionDialog(window, operator="ab")
            dialog.subject.setText("S08")
            dialog.show()
            shot("08-new-session-dialog", dialog)
            dialog.close()

            if services.joystick is not None and pad is not None:
                window.device_bar._on_mapping()
                editor = window.device_bar._mapping_dialog
                pad.set_axis(0, 0.6)
                pad.set_button(2, True)
                _settle(app, 0.2)
                shot("09-mapping-editor", editor)
                pad.set_button(2, False)
                editor.close()

            keys = window.device_bar.open_key_editor()
            keys.start_binding("launch")
            shot("09b-key-bindings-editor", keys)
            keys.reject()

            # The session left open (as after a crash) is offered for resume on start-up.
            teleop.end_session()
            tab._close_writer(keep_open=True)
            box = window.offer_resume()
            if box is not None:
                shot("10-resume-offer", box)
                box.close()

            # A session that reaches its quota says so (two trials of the volunteer's plan).
            tab.start_new_session(
                NewSessionRequest("S09", "ab", False, 2, "quota demo", "direct", "auto", 0.0)
            )
            _wait(app, lambda: "complete" in tab.session_label.text(), 40.0)
            shot("10b-quota-reached")

            for i in range(1, window.tabs.count()):
                page = window.tabs.widget(i)
                title = window.tabs.tabText(i).lower().replace(" ", "-")
                window.tabs.setCurrentIndex(i)
                shot(f"tab-{title}")
                module = sys.modules.get(type(page).__module__)
                states = getattr(module, "screenshot_states", None)
                if callable(states):
                    for stem in states(page):
                        shot(f"tab-{title}-{stem}")
            window.tabs.setCurrentIndex(0)
        finally:
            window.shutdown()
            window.close()
            if pad is not None:
                pad.detach()
            services.close()
        written.extend(_render_read_only(app, Path(tmp) / "sessions", out_dir))
    return written


def _render_read_only(app, root: Path, out_dir: Path) -> list[Path]:
    """A second window on a sessions folder another app holds: told, and read-only."""
    from robota_gui.config import Config, SessionsConfig
    from robota_gui.gui.main_window import MainWindow
    from robota_gui.services import build_services
    from robota_gui.storage.folder_claim import SessionsFolderClaim

    claim = SessionsFolderClaim.try_claim(root)  # stands for the other app
    services = build_services(
        Config(sessions=SessionsConfig(root=str(root))),
        profile_dir=root.parent / "profiles",
        use_joystick=False,
    )
    window = MainWindow(services)
    paths = [out_dir / "11-second-window-read-only.png", out_dir / "11b-folder-in-use.png"]
    try:
        window.resize(1440, 920)
        window.show()
        _wait(app, lambda: window.read_only_box is not None and window.read_only_box.isVisible())
        _settle(app, 0.2)
        window.grab().save(str(paths[0]))
        if window.read_only_box is not None:
            window.read_only_box.grab().save(str(paths[1]))
    finally:
        window.shutdown()
        window.close()
        services.close()
        if claim is not None:
            claim.release()
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m robota_gui.gui.screenshots")
    parser.add_argument("out_dir", help="folder for the PNG files")
    parser.add_argument("--no-joystick", action="store_true", help="do not start SDL")
    args = parser.parse_args(argv)
    files = render(Path(args.out_dir), with_joystick=not args.no_joystick)
    for path in files:
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
