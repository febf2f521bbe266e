"""Before Qt opens a window on a Linux desktop, missing xcb libraries are named with the
package to install (Qt itself aborts with a message that names none)."""

from __future__ import annotations

from robota_gui.gui.platform_check import (
    XCB_LIBRARIES,
    can_load,
    desktop_libraries_message,
    missing_desktop_libraries,
)


def test_a_missing_xcb_cursor_is_named_with_its_package():
    def loadable(soname: str) -> bool:
        return soname != "libxcb-cursor.so.0"

    missing = missing_desktop_libraries(loadable, {"DISPLAY": ":0"}, "linux")
    assert missing == ["libxcb-cursor0"]
    message = desktop_libraries_message(missing)
    assert "sudo apt-get install -y libxcb-cursor0" in message and "README" in message


def test_nothing_is_checked_where_qt_will_not_use_xcb():
    def nothing(_soname: str) -> bool:
        return False

    assert missing_desktop_libraries(nothing, {"QT_QPA_PLATFORM": "offscreen"}, "linux") == []
    assert missing_desktop_libraries(nothing, {"DISPLAY": ":0"}, "win32") == []
    assert missing_desktop_libraries(nothing, {"DISPLAY": ":0"}, "darwin") == []
    assert missing_desktop_libraries(nothing, {}, "linux") == []  # no display at all
    assert len(missing_desktop_libraries(nothing, {"DISPLAY": ":0"}, "linux")) == len(XCB_LIBRARIES)


def test_the_loader_is_asked_for_real():
    assert can_load("libc.so.6")
    assert not can_load("libdoes-not-exist-robota.so.0")
