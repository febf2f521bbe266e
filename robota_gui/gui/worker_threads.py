"""What the window's numeric threads share: their lower priority (`lower_thread_priority`)
and the `FrameGate` at which a fast run's threads wait while the window paints.

Used by the density thread (`density_worker`) and the learner's thread (`learn_worker`); kept
here so that neither imports the other (issue 27: they imported each other).
"""

from __future__ import annotations

import os
import threading

#: Niceness of the threads that only feed the window (density frames, fast runs): the GUI
#: thread, at the default 0, then gets a CPU first when the machine is busy.
BACKGROUND_NICE = 10
#: Longest a fast run's threads hold back for one frame of the window (a hidden window paints
#: nothing, so the gate must never hold them for good).
FRAME_GATE_MAX_WAIT_S = 0.03


def lower_thread_priority(nice: int = BACKGROUND_NICE) -> None:
    """Make the calling thread (and threads it starts later, which inherit it) yield the CPU
    to the GUI thread. Measured in the GUI benchmark: on a busy 2-core machine the GUI
    thread spent 3.5 s of 8 s waiting for a CPU behind the run's own threads. No-op where
    per-thread priorities are not available."""
    if not hasattr(os, "setpriority"):
        return
    try:
        tid = threading.get_native_id()
        current = os.getpriority(os.PRIO_PROCESS, tid)
        if current < nice:
            os.setpriority(os.PRIO_PROCESS, tid, nice)  # on Linux: this thread only
    except OSError:
        pass


class FrameGate:
    """Closed while the window draws a frame: a fast run's threads wait at their next pause
    point (between trials, before a density update) until it is painted.

    Measured in the GUI benchmark: a frame costs the GUI thread about 6 ms of CPU in some
    fifty calls into Python, and each waits for the GIL while the learner, the simulator and
    the density thread run, so a frame took 50 to 120 ms. Held back for those few
    milliseconds, they leave the GIL to the window. Thread-safe.
    """

    def __init__(self) -> None:
        self._open = threading.Event()
        self._open.set()

    def close(self) -> None:
        """GUI thread: a frame begins."""
        self._open.clear()

    def open(self) -> None:
        """GUI thread: the frame is painted (or will not be)."""
        self._open.set()

    @property
    def is_open(self) -> bool:
        return self._open.is_set()

    def wait(self, timeout_s: float = FRAME_GATE_MAX_WAIT_S) -> None:
        """Any thread: return once the gate is open, or after ``timeout_s``."""
        self._open.wait(timeout_s)
