"""`LaunchJournal`: where a control core notes a teleoperated launch just before it goes out,
so that a core killed at that moment still leaves the launch behind for its window.

A teleoperated `LAUNCH` has no trial id, so the robot keeps no record that a new core could
ask for (docs/protocol.md section 5), and a push on the channel could come too late (the
robot launches within a millisecond; the core may be killed before it reads `EVT LAUNCHED`) or
block the control loop behind a stalled window. A write to this file does neither: it is an
anonymous file (`memfd`, or an unlinked temporary file) made by the window and inherited by
the core; `os.pwrite` of one small record lands in the page cache at once, and the window
reads it after the core died. Nobody else can open it: it has no name.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
import time

#: The command-line option that hands the core the journal's file descriptor.
JOURNAL_ARG = "--journal"
_SIZE = 256


class LaunchJournal:
    """One record: the latest teleoperated launch noted (host monotonic time, speed)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._n = 0

    @classmethod
    def create(cls) -> LaunchJournal:
        """A new, empty journal (the window's; its descriptor is inheritable)."""
        if hasattr(os, "memfd_create"):
            fd = os.memfd_create("robota-launch-journal", 0)
        else:
            with tempfile.TemporaryFile() as f:
                fd = os.dup(f.fileno())
        os.ftruncate(fd, _SIZE)
        return cls(fd)

    def note_launch(self, speed: float) -> None:
        """Called in the core just before a teleoperated LAUNCH goes out (never blocks)."""
        self._n += 1
        record = json.dumps({"n": self._n, "t_s": time.monotonic(), "v": float(speed)})
        os.pwrite(self.fd, record.encode().ljust(_SIZE, b" "), 0)

    def last_launch(self) -> tuple[float, float] | None:
        """(host monotonic time, speed) of the latest launch noted, or None."""
        try:
            raw = os.pread(self.fd, _SIZE, 0).strip(b" \0")
            record = json.loads(raw) if raw else None
        except (OSError, ValueError):
            return None
        if not isinstance(record, dict):
            return None
        t_s, v = record.get("t_s"), record.get("v")
        if not (isinstance(t_s, float) and isinstance(v, float)):
            return None
        return (t_s, v) if math.isfinite(t_s) and math.isfinite(v) else None

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)
