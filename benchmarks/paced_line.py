"""A serial line of a given baud rate between two ptys, for benchmarks: bytes written at one end
come out at the other no sooner than a UART would deliver them (10 bits a byte: 8N1), one
direction at a time never faster than the rate, both directions at once (full duplex).

`PacedLine(robot_url, baud)` opens the robot's pty and a new pty for the host (`.url`), and
relays in a child process of its own, so the relay never competes with the host for its GIL.
"""

from __future__ import annotations

import multiprocessing
import os
import pty
import select
import time
import tty

BITS_PER_BYTE = 10  # start bit, 8 data bits, stop bit


def wire_time_s(n_bytes: int, baud: int) -> float:
    """How long `n_bytes` take on an 8N1 line of `baud` bits per second."""
    return n_bytes * BITS_PER_BYTE / baud


def _raw(fd: int) -> None:
    tty.setraw(fd)


def _relay(host_master: int, robot_path: str, baud: int, ready, counts) -> None:
    robot = os.open(robot_path, os.O_RDWR | os.O_NOCTTY)
    _raw(robot)
    ready.set()
    byte_s = BITS_PER_BYTE / baud
    # Per direction: bytes read but not yet "on the far end", and when the line is next free.
    queues = {host_master: [], robot: []}  # fd read from -> [(due_s, data)]
    free_at = {host_master: 0.0, robot: 0.0}
    other = {host_master: robot, robot: host_master}
    while True:
        now = time.monotonic()
        due = [q[0][0] for q in queues.values() if q]
        timeout = max(0.0, min(due) - now) if due else 0.5
        try:
            readable, _, _ = select.select([host_master, robot], [], [], timeout)
        except OSError:
            return
        now = time.monotonic()
        for fd in readable:
            try:
                data = os.read(fd, 65536)
            except OSError:
                return
            if not data:
                return
            counts[0 if fd == host_master else 1] += len(data)
            start = max(now, free_at[fd])
            free_at[fd] = start + len(data) * byte_s
            queues[fd].append((free_at[fd], data))
        now = time.monotonic()
        for fd, queue in queues.items():
            while queue and queue[0][0] <= now:
                _, data = queue.pop(0)
                os.write(other[fd], data)


class PacedLine:
    """A `baud` line from a new host pty (`.url`) to the robot's pty at `robot_url`."""

    def __init__(self, robot_url: str, baud: int) -> None:
        master, slave = pty.openpty()
        _raw(master)
        _raw(slave)
        self.url = os.ttyname(slave)
        self._slave = slave  # kept open so the host's pty never sees a hang-up between opens
        ctx = multiprocessing.get_context("fork")
        ready = ctx.Event()
        #: bytes carried so far: [host -> robot, robot -> host]
        self.counts = ctx.Array("q", 2, lock=False)
        self._proc = ctx.Process(
            target=_relay, args=(master, robot_url, baud, ready, self.counts), daemon=True
        )
        self._proc.start()
        os.close(master)
        if not ready.wait(10.0):
            self.close()
            raise OSError("the paced line did not start")

    def close(self) -> None:
        self._proc.terminate()
        self._proc.join(5.0)
        os.close(self._slave)

    def __enter__(self) -> PacedLine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
