"""Small things a new operator trips over: the remembered operator is replaced, not appended
to, when the field is clicked and typed into; a session that reaches its quota says so; the
subject code's rule names the characters it allows."""

from __future__ import annotations

import session_play
from PySide6.QtCore import QPoint, Qt
from session_play import PadPlayer
from test_human_session import request

from robota_gui.gui.session_dialogs import NewSessionDialog, check_subject_id
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG

app_services = session_play.app_services
window = session_play.window


def test_clicking_a_remembered_operator_and_typing_replaces_it(qtbot):
    dialog = NewSessionDialog(operator="NC")
    qtbot.addWidget(dialog)
    dialog.show()
    qtbot.waitExposed(dialog)
    field = dialog.operator
    qtbot.mouseClick(field, Qt.MouseButton.LeftButton, pos=QPoint(field.width() - 4, 5))
    qtbot.waitUntil(lambda: field.selectedText() == "NC", timeout=1000)
    qtbot.keyClicks(field, "AB")
    assert field.text() == "AB"


def test_the_subject_rule_names_the_characters():
    assert check_subject_id("S07") == ""
    problem = check_subject_id("Søren")
    assert "A–Z" in problem and "accented" in problem


def test_a_session_that_meets_its_quota_says_so(qtbot, window, app_services):
    player = PadPlayer(qtbot, app_services)
    player.plug()
    tab = window.human_tab
    writer = tab.start_new_session(request(quota=2))
    for _ in range(2):
        player.play(0.97, 200, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    qtbot.waitUntil(lambda: "complete" in tab.session_label.text(), timeout=5000)
    text = tab.session_label.text()
    assert writer.session_id in text and "quota of 2 trials is reached" in text
    assert tab.writer is None
