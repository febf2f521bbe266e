"""The one place that decides who drives the robot: teleop, the learner or nobody.

Both the human-session loop and the learning run loop must hold the arbiter's lease before they
command motion; a second controller is refused with a message naming the first.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

from robota_gui.robot.interface import RobotError


class ControlArbiter:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._owner: str | None = None

    @property
    def owner(self) -> str | None:
        """Who holds control now ("Human session", "Robot learns"...), or None."""
        with self._lock:
            return self._owner

    def acquire(self, who: str) -> None:
        """Take control; raises RobotError("busy") if someone else holds it."""
        with self._lock:
            if self._owner is not None and self._owner != who:
                raise RobotError(
                    "busy",
                    f"The robot is being driven by {self._owner}; stop it there first.",
                )
            self._owner = who

    def release(self, who: str) -> None:
        with self._lock:
            if self._owner == who:
                self._owner = None

    @contextmanager
    def lease(self, who: str) -> Iterator[None]:
        self.acquire(who)
        try:
            yield
        finally:
            self.release(who)
