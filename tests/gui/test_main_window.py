from robota_gui.config import Config
from robota_gui.gui.main_window import MainWindow


def test_main_window_opens_with_tabs(qtbot):
    window = MainWindow(config=Config())
    qtbot.addWidget(window)
    window.show()
    titles = [window.tabs.tabText(i) for i in range(window.tabs.count())]
    assert titles[:3] == ["Human session", "Robot learns", "Data"]
