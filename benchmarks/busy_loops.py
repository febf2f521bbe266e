"""`BusyLoops`: CPU-burning child processes that make this machine "busy" for a benchmark, and
the load average that shows it. Benchmark helper only; nothing in the app imports it.

Each loop is its own Python process at normal priority (as a video recorder or a notebook
would be). They are killed on `stop()`, on leaving the `with` block (an exception or Ctrl-C
included) and at interpreter exit; a loop whose benchmark was killed outright notices that its
parent is gone within a few tens of milliseconds and exits.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import os
import subprocess
import sys

log = logging.getLogger(__name__)

# Spins, and every million iterations checks that the benchmark that started it is still its
# parent (no preexec_fn: forking a process with threads running makes that unsafe).
_LOOP_CODE = """
import os, sys
parent = int(sys.argv[1])
while os.getppid() == parent:
    for _ in range(1_000_000):
        pass
"""


def n_cores() -> int:
    """Cores this process may run on (the affinity mask, not the machine's total)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def load_average() -> tuple[float, float, float] | None:
    """The 1, 5 and 15 minute load averages, or None where the system has none (Windows)."""
    try:
        return os.getloadavg()
    except (AttributeError, OSError):
        return None


def runqueue_wait_s(native_thread_id: int) -> float:
    """Seconds the thread has spent runnable but waiting for a CPU (Linux schedstat; nan
    elsewhere): how much a busy machine starved it, whatever else runs there."""
    try:
        with open(f"/proc/self/task/{native_thread_id}/schedstat") as f:
            return int(f.read().split()[1]) / 1e9
    except (OSError, IndexError, ValueError):
        return float("nan")


def load_words(load: tuple[float, float, float] | None) -> str:
    return "n/a" if load is None else " / ".join(f"{v:.2f}" for v in load)


class BusyLoops:
    """`n_per_core` busy loops per core, as separate processes. Use as a context manager."""

    def __init__(self, n_per_core: int = 2) -> None:
        if n_per_core < 1:
            raise ValueError(f"n_per_core must be at least 1, not {n_per_core}")
        self.n_loops = n_per_core * n_cores()
        self._procs: list[subprocess.Popen[bytes]] = []

    @property
    def pids(self) -> tuple[int, ...]:
        return tuple(p.pid for p in self._procs)

    def start(self) -> None:
        if self._procs:
            return
        atexit.register(self.stop)
        try:
            for _ in range(self.n_loops):
                self._procs.append(
                    subprocess.Popen(
                        [sys.executable, "-c", _LOOP_CODE, str(os.getpid())],
                        stdin=subprocess.DEVNULL,
                        stdout=subprocess.DEVNULL,
                        stderr=subprocess.DEVNULL,
                    )
                )
        except BaseException:
            self.stop()
            raise
        dead = [p.pid for p in self._procs if p.poll() is not None]
        if dead:
            self.stop()
            raise RuntimeError(f"busy loop(s) {dead} exited at once")

    def stop(self) -> None:
        """Kill every loop this object started and reap it (idempotent)."""
        procs, self._procs = self._procs, []
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
        for proc in procs:
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                log.error("busy loop %d did not exit after SIGKILL", proc.pid)
        with contextlib.suppress(Exception):
            atexit.unregister(self.stop)

    def __enter__(self) -> BusyLoops:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()
