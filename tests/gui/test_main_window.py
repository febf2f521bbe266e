from robota_gui.app import build_services
from robota_gui.config import Config, SessionsConfig
from robota_gui.gui.main_window import MainWindow


def test_main_window_opens_with_tabs(qtbot, tmp_path):
    config = Config(sessions=SessionsConfig(root=str(tmp_path / "sessions")))
    services = build_services(config, profile_dir=tmp_path / "profiles", use_joystick=False)
    window = MainWindow(services)
    qtbot.addWidget(window)
    window.show()
    titles = [window.tabs.tabText(i) for i in range(window.tabs.count())]
    assert titles[:3] == ["Human session", "Robot learns", "Data"]
    services.close()
