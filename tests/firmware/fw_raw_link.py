"""The host side of the protocol written out by hand on pyserial, for tests that must stay
silent or break the rules on purpose (a SerialRobot would keep the link alive)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import serial

from robota_gui.robot.wire import FrameParser, encode


def wait_for(predicate: Callable[[], object], timeout_s: float = 5.0) -> float:
    """Poll `predicate` until true; the seconds it took. AssertionError after `timeout_s`."""
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(0.002)
    return time.monotonic() - t0


class RawLink:
    """Send frames; a reader thread collects every frame the robot sends."""

    def __init__(self, url: str) -> None:
        self.port = serial.serial_for_url(url, baudrate=115200, timeout=0.05)
        self.frames: list = []
        self._lock = threading.Lock()
        self._parser = FrameParser()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            data = self.port.read(4096)
            if data:
                got = self._parser.feed(data)
                with self._lock:
                    self.frames.extend(got)

    def send(self, seq: int, verb: str, fields: dict | None = None) -> None:
        self.port.write(encode(seq, verb, fields))

    def send_raw(self, data: bytes) -> None:
        self.port.write(data)

    def reply(self, seq: int, timeout_s: float = 5.0):
        """The ACK/ERR with `seq` (the first one after those already taken)."""
        found: list = []

        def has() -> bool:
            with self._lock:
                found[:] = [f for f in self.frames if f.verb in ("ACK", "ERR") and f.seq == seq]
            return bool(found)

        wait_for(has, timeout_s)
        return found[-1]

    def events(self, name: str) -> list:
        with self._lock:
            return [f for f in self.frames if f.verb == "EVT" and f.get("ev") == name]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.port.close()
