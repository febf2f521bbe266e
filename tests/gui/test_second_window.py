"""A second window on the same sessions folder is told, and only views: it records nothing,
offers no resume of the first window's sessions, and says who holds the folder. Once the first
window closes, a new one records again."""

from __future__ import annotations

from PySide6.QtWidgets import QMessageBox
from test_human_session import request
from test_main_window import _services

from robota_gui.gui.main_window import MainWindow
from robota_gui.storage.folder_claim import CLAIM_FILE, SessionsFolderClaim


def _window(qtbot, services) -> MainWindow:
    window = MainWindow(services, connect_on_start=False)
    window.is_close_asked = False
    qtbot.addWidget(window)
    return window


def test_a_second_window_on_the_same_folder_is_told_and_views_only(qtbot, tmp_path):
    first_services = _services(tmp_path)
    first = _window(qtbot, first_services)
    assert first.read_only_reason == "" and first.read_only_box is None
    writer = first.human_tab.start_new_session(request())
    assert writer is not None

    second_services = _services(tmp_path / "other-home")
    second_services.store = first_services.store  # the same sessions folder
    second = _window(qtbot, second_services)
    assert "Another Robota Workbench" in second.read_only_reason
    assert str(first_services.store.root) in second.read_only_reason
    qtbot.waitUntil(lambda: second.read_only_box is not None and second.read_only_box.isVisible())
    assert isinstance(second.read_only_box, QMessageBox)
    assert [b.text() for b in second.read_only_box.buttons()] == ["View read-only", "Quit"]
    assert "read-only" in second.windowTitle()
    tab = second.human_tab
    assert tab.start_new_session(request(subject_id="S99")) is None
    assert "only views" in tab.last_problem
    assert tab.resumable() == [] and second.offer_resume() is None
    second.refresh()
    assert not tab.new_button.isEnabled() and not tab.resume_button.isEnabled()
    data_tab = second.tabs.widget(2)
    assert not data_tab.demo_button.isEnabled()
    qtbot.waitUntil(lambda: data_tab.browser.rowCount() == 1)  # the first window's session
    second.read_only_box.buttons()[0].click()
    second.shutdown()
    second_services.close()

    first.shutdown()
    first_services.close()
    third_services = _services(tmp_path)
    third = _window(qtbot, third_services)
    assert third.read_only_reason == ""  # the first window's claim went with it
    third.shutdown()
    third_services.close()


def test_the_claim_says_who_holds_it_and_dies_with_its_holder(tmp_path):
    claim = SessionsFolderClaim.try_claim(tmp_path)
    assert claim is not None and claim.is_held and (tmp_path / CLAIM_FILE).exists()
    assert SessionsFolderClaim.try_claim(tmp_path) is None
    holder = SessionsFolderClaim.holder(tmp_path)
    assert holder.pid.isdigit() and "process" in holder.words()
    claim.release()
    again = SessionsFolderClaim.try_claim(tmp_path)
    assert again is not None
    again.release()
