"""`missing_desktop_libraries()`: the system libraries Qt's X11 (xcb) platform plugin needs and
cannot find, checked before the QApplication exists. Without them Qt aborts the process with
its own message, which does not say which package to install."""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable

#: Shared library (its soname) -> the Debian/Ubuntu package that has it.
XCB_LIBRARIES = {
    "libxcb-cursor.so.0": "libxcb-cursor0",
    "libxcb-icccm.so.4": "libxcb-icccm4",
    "libxcb-keysyms.so.1": "libxcb-keysyms1",
    "libxcb-image.so.0": "libxcb-image0",
    "libxcb-render-util.so.0": "libxcb-render-util0",
    "libxcb-xkb.so.1": "libxcb-xkb1",
    "libxkbcommon-x11.so.0": "libxkbcommon-x11-0",
    "libxcb-shape.so.0": "libxcb-shape0",
}


def can_load(soname: str) -> bool:
    """True if the dynamic loader finds `soname` (what Qt's plugin will ask it for)."""
    try:
        ctypes.CDLL(soname)
    except OSError:
        return False
    return True


def missing_desktop_libraries(
    is_loadable: Callable[[str], bool] = can_load,
    environ: dict[str, str] | None = None,
    platform: str = sys.platform,
) -> list[str]:
    """The packages to install before the window can open on this Linux desktop ([] when
    nothing is missing, or when Qt will not use xcb: another platform, offscreen, Wayland)."""
    env = os.environ if environ is None else environ
    if not platform.startswith("linux"):
        return []
    chosen = env.get("QT_QPA_PLATFORM", "")
    if chosen and not chosen.startswith("xcb"):
        return []
    if not chosen and not env.get("DISPLAY"):
        return []  # no X display: Qt reports that itself, in plain words
    return [pkg for lib, pkg in XCB_LIBRARIES.items() if not is_loadable(lib)]


def desktop_libraries_message(packages: list[str]) -> str:
    return (
        "robota-gui: the window cannot open: Qt's X11 platform plugin needs system "
        f"libraries that are missing ({', '.join(packages)}). On Ubuntu or Debian:\n"
        f"    sudo apt-get install -y {' '.join(packages)}\n"
        "(README.md, 'Desktop requirements', lists them for other systems.) Headless: set "
        "QT_QPA_PLATFORM=offscreen."
    )
