"""`GuiThreadCollector`: Python's cyclic garbage collection only on the GUI thread.

Left automatic, a collection runs in whichever thread happens to allocate: the teleop loop, a
learning run, the density thread. If it frees a Qt object there, that thread takes the object's
Qt lock and then waits for the GIL, while the GUI thread, holding the GIL, waits for the same Qt
lock: the window freezes for good (seen in the test suite: the teleop thread collecting a
destroyed tab's widgets while the GUI thread deleted a menu). Reference counting still frees
most objects at once; only cycles wait for the timer.
"""

from __future__ import annotations

import gc

from PySide6.QtCore import QObject, QTimer

#: How often the GUI thread checks whether a collection is due (ms).
CHECK_INTERVAL_MS = 250


class GuiThreadCollector(QObject):
    """Turns automatic collection off and collects from a GUI-thread timer instead, with the
    interpreter's own thresholds (generation by generation, as the automatic collector would).
    Build it on the GUI thread; `stop()` puts automatic collection back as it was."""

    def __init__(self, parent: QObject | None = None, interval_ms: int = CHECK_INTERVAL_MS):
        super().__init__(parent)
        self._was_enabled = gc.isenabled()
        self._thresholds = gc.get_threshold()
        gc.disable()
        self.n_collections = 0
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.check)
        self._timer.start(interval_ms)

    def check(self) -> None:
        """Collect the generations whose counts passed their thresholds (GUI thread)."""
        counts = gc.get_count()
        for generation in range(3):
            if counts[generation] <= self._thresholds[generation]:
                break
            gc.collect(generation)
            self.n_collections += 1

    def stop(self) -> None:
        self._timer.stop()
        if self._was_enabled:
            gc.enable()


__all__ = ["CHECK_INTERVAL_MS", "GuiThreadCollector"]
