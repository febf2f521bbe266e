"""The state every part of `SerialRobot` shares (the port, the lock, the pending replies, the
trials in hand, the counters), and what each part does to it: write a frame, drop the link,
deliver an event, note the e-stop latch. `SerialRobot` (serial_robot.py) is built on it."""

from __future__ import annotations

import contextlib
import logging
import math
import random
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import serial

from robota_gui.robot.interface import RobotError, RobotEvent, RobotIdentity, RobotState
from robota_gui.robot.port_io import SOCKET_CHUNK
from robota_gui.robot.trial_results import TrialWait
from robota_gui.robot.wire import MAX_SEQ, Frame, FrameParser

_log = logging.getLogger(__name__)
#: Telemetry samples kept for `recent_states` (2 s at 1000 Hz).
N_HISTORY = 2000


@dataclass
class Pending:
    """A command sent, waiting for its reply (matched by seq); `is_waited`: a requester
    blocks on `event`, else the link thread notes the reply and forgets it."""

    verb: str
    t_sent_s: float
    event: threading.Event = field(default_factory=threading.Event)
    frame: Frame | None = None
    failure: str = ""
    is_waited: bool = True


def host_now() -> float:
    return time.monotonic()


class LinkState:
    """The driver's shared state and the primitives on it (see the module docstring)."""

    # `SerialRobot.__init__`'s parameters, set before this __init__ runs.
    url: str
    baudrate: int
    timeout_s: float
    reconnect: bool
    telemetry_hz: int
    heartbeat_s: float
    n_retries: int
    link_silence_s: float

    def __init__(self) -> None:
        self._ser: serial.SerialBase | None = None
        self._identity: RobotIdentity | None = None
        self._caps: frozenset[str] = frozenset()
        self._write_lock = threading.Lock()
        self._lock = threading.Lock()  # state, pending, trials, subscribers, stats
        self._pending: dict[int, Pending] = {}
        self._trials: dict[int, TrialWait] = {}
        self._subscribers: list[Callable[[RobotEvent], None]] = []
        # Telemetry is kept as received and decoded when asked for: at 2 kHz most samples are
        # never looked at. (frame, host time); `_latest_state` caches the newest decoded one.
        self._latest_tel: tuple[Frame, float] | None = None
        self._latest_state: RobotState | None = None
        self._seq = 0
        # Section 4: trial ids start at a random value, so that RESULT never finds another
        # host's trial in the robot's records.
        self._trial_id = random.randint(1, 900_000_000)
        self._parser = FrameParser()
        self._n_bad_frames_before = 0
        self._n_timeouts = 0
        self._n_telemetry = 0
        self._n_lost = 0
        self._n_reconnects = 0
        self._last_unsolicited_seq: int | None = None
        self._tel_times: deque[float] = deque(maxlen=2000)
        self._history: deque[tuple[Frame, float]] = deque(maxlen=N_HISTORY)
        self._rtts_ms: deque[float] = deque(maxlen=500)
        self._last_error = ""
        self._last_tx_s = 0.0
        self._last_rx_s = 0.0
        self._is_connected = False
        self._running = False
        self._thread: threading.Thread | None = None
        self._needs_hello = False
        self._session_id: str | None = None
        self._session_ready = threading.Event()  # cleared from a reboot until the re-HELLO
        self._read_buffer = bytearray(SOCKET_CHUNK)
        self._hello_t_ms: float | None = None  # the robot clock in the last HELLO reply
        #: The robot clock in the latest EVT or reply of this boot (TEL is decoded lazily).
        self._event_t_ms = -math.inf
        #: The handshake's parser and the frames it read after the HELLO reply, for `_attach`.
        self._handed_over: tuple[FrameParser, list[Frame]] | None = None
        self._unhandled: list[Frame] = []
        self._rehello: tuple[int, bytes] | None = None  # the link thread's HELLO, for retries
        self._rehello_sent_s = 0.0
        # The link thread had read and dispatched everything the OS held at this host time.
        self._settled_s = 0.0
        #: Section 8, as the robot last said (EVT ESTOP/ESTOP_RESET, TEL or STATE `es`, an
        #: ERR ESTOP): while latched no motion command goes out.
        self._is_estop_latched = False
        self._n_estop_events = 0

    def _next_seq(self) -> int:
        with self._lock:
            self._seq = self._seq % MAX_SEQ + 1
            return self._seq

    def _set_estop_latched(self, is_latched: bool, source: str) -> None:
        if is_latched != self._is_estop_latched:
            _log.info(
                "%s: e-stop %s (%s)",
                self.url,
                "latched" if is_latched else "released",
                source,
            )
        self._is_estop_latched = is_latched

    def _session_lost(self) -> None:
        self._session_ready.clear()
        self._needs_hello = True

    def _sleep_while_running(self, delay_s: float) -> None:
        end = host_now() + delay_s
        while self._running and host_now() < end:
            time.sleep(min(0.02, delay_s))

    def _emit(
        self,
        kind: str,
        t_robot_ms: float | None,
        trial_id: int | None,
        data: Mapping[str, object],
    ) -> None:
        self._deliver(RobotEvent(kind, t_robot_ms, host_now(), trial_id, dict(data)))

    def _deliver(self, event: RobotEvent) -> None:
        with self._lock:
            subscribers = list(self._subscribers)
        for callback in subscribers:
            try:
                callback(event)
            except Exception:  # a broken subscriber must not kill the link thread
                _log.exception("robot event subscriber %r failed", callback)

    def _drop_link(self, reason: str, emit: bool = True) -> None:
        with self._lock:
            ser, self._ser = self._ser, None
            was_connected = self._is_connected
            self._is_connected = False
            self._session_ready.clear()
            if emit:
                self._last_error = reason
            pending = list(self._pending.values())
            self._pending.clear()
            trials = list(self._trials.values())
        if ser is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                ser.close()
        for p in pending:
            p.failure = reason
            p.event.set()
        for t in trials:
            t.abort_reason = reason
            t.event.set()
        if emit and was_connected:
            _log.warning("%s: %s", self.url, reason)
            self._emit("link_lost", None, None, {"message": reason})

    def _write(self, data: bytes) -> None:
        ser = self._ser
        if ser is None:
            raise RobotError("link_lost", self._not_connected_words())
        try:
            with self._write_lock:
                ser.write(data)
                self._last_tx_s = host_now()
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            # An I/O error on write loses the link as one on read does (section 10): the link
            # thread reconnects.
            if self._running and self._ser is ser:
                self._drop_link(f"link lost: could not write: {exc}")
            raise RobotError("link_lost", f"Could not write to {self.url}: {exc}") from None

    def _not_connected_words(self) -> str:
        extra = f" ({self._last_error})" if self._last_error else ""
        return f"The robot at {self.url} is not connected{extra}."
