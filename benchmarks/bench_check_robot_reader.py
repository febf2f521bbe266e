"""How fast `robota-gui check-robot` reads a robot's output: MB/s through its `_Link`.

Target (issue 24): at least 1 MB/s of valid frames, more than 10x a 115 200-baud line. The
robot side is a thread writing prepared bytes as fast as the link takes them: 20 kB of junk
(no `$`), then frames padded to the 512-byte limit (section 2 allows it), then the reply the
reader waits for; over a TCP socket (`socket://`, how the issue's second robot was reached,
where pyserial's `in_waiting` only says "1 or more") and over a pseudo-terminal.
Peer in the same run: the reader as it was before (one byte, then `in_waiting` more, parse,
and return on each chunk), kept here so the ratio can be measured again.
Run: python benchmarks/bench_check_robot_reader.py [n_padded_frames]
"""

from __future__ import annotations

import contextlib
import os
import random
import socket
import statistics
import sys
import threading
import time
import tty

import serial

from robota_gui.robot import conformance
from robota_gui.robot.wire import MAX_FRAME_BYTES, crc16_ccitt, encode

REPLY_SEQ = 4242
JUNK_BYTES = 20_000


class _OldLink(conformance._Link):
    """The reader before issue 24: a one-byte read, then what `in_waiting` reports, parsed at
    once, returning on every chunk (a socket's `in_waiting` is 0 or 1: two bytes a loop)."""

    def pump(self, until_s: float, *, is_done_on_data: bool = False) -> None:
        while True:
            left = until_s - time.monotonic()
            self.port.timeout = min(max(left, 0.0), 0.05)
            data = self.port.read(1)
            if data:
                waiting = self.port.in_waiting
                if waiting:
                    data += self.port.read(waiting)
                self._handle(data)
                if is_done_on_data:
                    return
            if time.monotonic() >= until_s:
                return


def _padded_frame(seq: int) -> bytes:
    """A valid robot frame of exactly MAX_FRAME_BYTES (unknown keys, which receivers ignore)."""
    head = f"{seq} TEL t={seq}.000"
    fields = []
    room = MAX_FRAME_BYTES - 7 - len(head)
    while room > 0:
        key = f"x{len(fields)}"
        size = min(64, room - len(key) - 2) if room - len(key) - 2 <= 64 else 56
        fields.append(f"{key}={'p' * size}")
        room -= len(key) + 2 + size
    body = " ".join([head, *fields]).encode()
    frame = b"$" + body + b"*" + f"{crc16_ccitt(body):04X}".encode() + b"\n"
    assert len(frame) == MAX_FRAME_BYTES, len(frame)
    return frame


def _payload(n_frames: int) -> tuple[bytes, int]:
    rng = random.Random(0)
    junk = bytes(rng.choice(b"abcdefghij0123456789 #\r") for _ in range(JUNK_BYTES)) + b"\n"
    frames = b"".join(_padded_frame(i) for i in range(n_frames))
    reply = encode(REPLY_SEQ, "ACK", {"cmd": "HELLO", "sid": 7})
    return junk + frames + reply, len(frames) + len(reply)


class _TcpRobot:
    """Accepts one client and writes the payload to it as fast as it is taken."""

    def __init__(self, payload: bytes) -> None:
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.url = f"socket://127.0.0.1:{self._listener.getsockname()[1]}"
        self._payload = payload
        self.go = threading.Event()  # set once the host's port is open: pyserial's open()
        # reads and throws away whatever a socket already holds
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        client, _ = self._listener.accept()
        self.go.wait(10)
        with client:
            client.sendall(self._payload)
            with contextlib.suppress(OSError):
                while client.recv(4096):  # the reader's keep-alive PINGs, until it closes
                    pass

    def close(self) -> None:
        self._listener.close()
        self._thread.join(timeout=5)


class _PtyRobot:
    """A pseudo-terminal whose robot end writes the payload once the host has opened it."""

    def __init__(self, payload: bytes) -> None:
        self._master, slave = os.openpty()
        tty.setraw(slave)
        self.url = os.ttyname(slave)
        self._slave = slave
        self._payload = payload
        self.go = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        self.go.wait(10)
        view = memoryview(self._payload)
        while view:
            view = view[os.write(self._master, view[:65536]) :]

    def close(self) -> None:
        self._thread.join(timeout=30)
        os.close(self._master)
        os.close(self._slave)


def read_once(kind: str, link_class: type[conformance._Link], n_frames: int) -> tuple[float, float]:
    """(MB/s of all bytes, MB/s of the valid frames) for one read of the payload."""
    payload, n_frame_bytes = _payload(n_frames)
    robot = _TcpRobot(payload) if kind == "tcp" else _PtyRobot(payload)
    port = serial.serial_for_url(robot.url, timeout=0.05)
    try:
        link = link_class(port, 30.0, random.Random(0))
        t0 = time.perf_counter()
        robot.go.set()
        got = link.wait_for(lambda f: f.seq == REPLY_SEQ and f.verb == "ACK", 60.0, 0)
        elapsed = time.perf_counter() - t0
        assert got is not None, "the reply was never read"
        assert len(link.log) == n_frames + 1, len(link.log)
    finally:
        port.close()
        robot.close()
    return len(payload) / elapsed / 1e6, n_frame_bytes / elapsed / 1e6


def main() -> None:
    n_frames = int(sys.argv[1]) if len(sys.argv) > 1 else 4000
    n_old = max(n_frames // 20, 50)  # the old reader is slow: a smaller payload, same shape
    for kind in ("tcp", "pty"):
        rates = {}
        for label, cls, n in (("new", conformance._Link, n_frames), ("old", _OldLink, n_old)):
            runs = [read_once(kind, cls, n) for _ in range(3)]
            total = statistics.median(r[0] for r in runs)
            valid = statistics.median(r[1] for r in runs)
            rates[label] = valid
            print(
                f"{kind} {label} reader: {valid:.2f} MB/s of valid frames "
                f"({total:.2f} MB/s with the junk; 20 kB junk + {n} frames of "
                f"{MAX_FRAME_BYTES} B, median of 3)"
            )
        print(f"{kind}: new / old = {rates['new'] / rates['old']:.1f}x")


if __name__ == "__main__":
    main()
