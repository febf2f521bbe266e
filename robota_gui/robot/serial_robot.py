"""`SerialRobot`: the host-side driver for a Robota (real or simulated) over pyserial.

One link thread reads and parses frames, keeps the latest state under a lock, sends the
heartbeat the firmware watchdog needs, and reconnects with backoff; commands are written
under a lock from any thread and matched to replies by sequence number.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import random
import statistics
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace

import serial

from robota_gui.robot.interface import (
    JointLimits,
    LinkStats,
    RobotError,
    RobotEvent,
    RobotIdentity,
    RobotState,
    TrialResult,
)
from robota_gui.robot.protocol import (
    ERROR_CODES,
    PROTOCOL_MAJOR,
    PROTOCOL_VERSION,
    ROBOT_MODEL,
    capabilities,
    event_from_frame,
    identity_from_frame,
    state_from_frame,
)
from robota_gui.robot.wire import MAX_SEQ, Frame, FrameParser, encode

_log = logging.getLogger(__name__)
_READ_TIMEOUT_S = 0.01
#: Keep-alive after this much silence. The protocol allows up to 100 ms; half of it leaves a
#: 250 ms robot watchdog 200 ms of host stall (a busy machine) instead of 150.
KEEPALIVE_MS = 50.0
#: A write that makes no progress for this long means a wedged port. pyserial measures its
#: write timeout from the start of the call, so a process stalled that long by the OS after
#: the bytes went out also "timed out"; the link was then dropped for a write that succeeded.
#: It must therefore be far longer than the worst stall of a busy machine.
_WRITE_STALL_S = 5.0
#: Telemetry samples kept for `recent_states` (2 s at 1000 Hz).
N_HISTORY = 2000
#: How often a waiting run_trial asks for the result when telemetry gives no hint.
_RESULT_POLL_S = 0.5
_BACKOFF_S = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
#: HELLO is resent (identical bytes) this many times in all before "no reply": a retried HELLO
#: is answered from the robot's memory, so extra tries only help through a noisy line.
N_HELLO_TRIES = 6
#: ... and up to this many while damaged frames show a robot is there behind a noisy line: each
#: try is a fresh chance for the reply (about 230 bytes) to arrive whole. Only damaged frames
#: that begin like a Robota frame count: another device's `$`-led lines say nothing of a robot.
N_HELLO_TRIES_NOISY = 20
#: Section 9: a command refused with BUSY did nothing; send it again after `retry` ms (bounded),
#: as a new command, for at most this long.
BUSY_GIVE_UP_S = 5.0
_BUSY_WAIT_S = (0.02, 0.5)
_BUSY_WAIT_DEFAULT_S = 0.05
#: Commands worth waiting for when the robot is busy. Not STRIKE or SET: a teleoperated swing
#: that cannot start now must not start late.
_BUSY_RETRIED = ("LAUNCH", "TRIAL", "HOME", "MAINT")
#: A request's timeout is stretched up to this factor while the host is still reading a backlog
#: of robot frames: a late host is not a silent robot (section 4).
_BACKLOG_STRETCH = 4.0
#: A TRIAL proven never to have run (no reply, then UNKNOWN_TRIAL) is sent again this often.
_N_TRIAL_RESENDS = 2
_NOT_STARTED = "trial not started"
#: How long a trial cut by a lost link waits for the reconnect to ask the robot what happened.
_RECONCILE_WAIT_S = 3.0
#: Section 6: on a UART the host asks for at most half of the line's frames (10 bits a byte,
#: about 80 bytes a telemetry frame).
_UART_TEL_BYTES = 160
#: ERR codes that map to their own RobotError code; the rest are "rejected".
#: Commands the robot accepts without a session (so they need not wait for a re-HELLO).
_SESSIONLESS = ("HELLO", "PING", "STATE", "ESTOP")
_ERR_TO_CODE = {"ESTOP": "estop", "VERSION": "version", "NO_SESSION": "link_lost"}


@dataclass
class _Pending:
    verb: str
    t_sent_s: float
    event: threading.Event = field(default_factory=threading.Event)
    frame: Frame | None = None
    failure: str = ""
    is_waited: bool = True


@dataclass
class _TrialWait:
    event: threading.Event = field(default_factory=threading.Event)
    done: Frame | None = None
    abort_reason: str = ""
    #: The abort is the robot's own word (it rebooted): nothing left to reconcile.
    is_final: bool = False
    #: The robot said LAUNCHED for this trial: it ran, whatever happens to the replies.
    is_launched: bool = False


def _host_now() -> float:
    return time.monotonic()


def _new_nonce() -> str:
    return f"{random.getrandbits(32):08X}"


def is_uart(url: str) -> bool:
    """A real serial line (baud-limited), not a pty, a socket or another pyserial URL."""
    if "://" in url:
        return False
    try:
        real = os.path.realpath(url)
    except OSError:
        return True
    return not (real.startswith("/dev/pts/") or real.startswith("/dev/pty"))


def open_error(url: str, exc: BaseException) -> RobotError:
    """A pyserial open failure in words an operator can act on."""
    text = str(exc)
    code = getattr(exc, "errno", None)
    lowered = text.lower()
    if code in (errno.EBUSY, errno.EAGAIN) or "busy" in lowered or "exclusively lock" in lowered:
        return RobotError(
            "port_busy",
            f"{url} is busy: another program (or another Robota Workbench) has it open. "
            "Close it and try again.",
        )
    if (
        code in (errno.EACCES, errno.EPERM)
        or "permission" in lowered
        or "access is denied" in lowered
    ):
        return RobotError(
            "permission",
            f"Permission denied opening {url}. On Linux add yourself to the 'dialout' group "
            "(sudo usermod -aG dialout $USER), then log out and back in.",
        )
    if code == errno.ENOENT or "no such file" in lowered or "cannot find" in lowered:
        return RobotError(
            "not_found",
            f"There is no port {url}. Is the robot plugged in and powered? "
            "`robota-gui ports` lists the ports this computer sees.",
        )
    if "refused" in lowered:
        return RobotError("not_found", f"Nothing is listening at {url}. Is the simulator running?")
    return RobotError("link_lost", f"Could not open {url}: {text}")


class SerialRobot:
    """A Robota on a serial port or any pyserial URL (`/dev/ttyUSB0`, `COM3`,
    `socket://host:port`, the pty path of the built-in simulator). Implements `Robot`."""

    def __init__(
        self,
        url: str,
        baudrate: int = 115200,
        timeout_s: float = 0.5,
        reconnect: bool = True,
        *,
        telemetry_hz: int = 200,
        heartbeat_ms: float = KEEPALIVE_MS,
        n_retries: int = 2,
        link_silence_s: float = 1.0,
    ) -> None:
        self.url = url
        self.baudrate = baudrate
        self.timeout_s = timeout_s
        self.reconnect = reconnect
        self.telemetry_hz = telemetry_hz
        self.heartbeat_s = heartbeat_ms / 1000.0
        self.n_retries = n_retries
        self.link_silence_s = link_silence_s
        self._ser: serial.SerialBase | None = None
        self._identity: RobotIdentity | None = None
        self._caps: frozenset[str] = frozenset()
        self._write_lock = threading.Lock()
        self._lock = threading.Lock()  # state, pending, trials, subscribers, stats
        self._pending: dict[int, _Pending] = {}
        self._trials: dict[int, _TrialWait] = {}
        self._subscribers: list[Callable[[RobotEvent], None]] = []
        self._latest: RobotState | None = None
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
        self._history: deque[RobotState] = deque(maxlen=N_HISTORY)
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
        self._rehello: tuple[int, bytes] | None = None  # the link thread's HELLO, for retries
        self._rehello_sent_s = 0.0
        self._drained_s = 0.0  # when the link thread last found nothing left to read

    # ----- connection

    @property
    def identity(self) -> RobotIdentity | None:
        return self._identity

    @property
    def is_connected(self) -> bool:
        return self._is_connected

    def connect(self) -> RobotIdentity:
        if self._running:
            if self._identity is None:
                raise RobotError("link_lost", f"{self.url}: reconnecting, not ready yet")
            return self._identity
        ser = self._open()
        try:
            identity = self._handshake(ser)
        except RobotError:
            ser.close()
            raise
        self._attach(ser, identity)
        self._running = True
        self._thread = threading.Thread(target=self._link_loop, name="robota-link", daemon=True)
        self._thread.start()
        hz = self._telemetry_request_hz()
        if hz:
            try:
                self._apply_telemetry_rate(hz)
            except RobotError as exc:
                # Telemetry is optional (section 7): carry on without it, and say so.
                _log.warning("%s: no telemetry (%s)", self.url, exc.message)
                self._last_error = f"no telemetry: {exc.message}"
        return identity

    def _telemetry_request_hz(self) -> int:
        """The rate to ask for: the wanted one, within the robot's `telmax` and, on a UART, half
        of what the line carries (section 6); 0 for a robot without telemetry."""
        if not self.telemetry_hz or "telemetry" not in self._caps:
            return 0
        hz = self.telemetry_hz
        ident = self._identity
        if ident is not None and ident.max_telemetry_hz > 0:
            hz = min(hz, ident.max_telemetry_hz)
        if is_uart(self.url):
            hz = min(hz, max(self.baudrate // 10 // _UART_TEL_BYTES, 1))
        return hz

    def disconnect(self) -> None:
        self._running = False
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._thread = None
        self._drop_link("disconnected by the host", emit=False)

    def __enter__(self) -> SerialRobot:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    def _open(self) -> serial.SerialBase:
        kwargs: dict[str, object] = {
            "baudrate": self.baudrate,
            "timeout": _READ_TIMEOUT_S,
            "write_timeout": _WRITE_STALL_S,
        }
        if "://" not in self.url:
            kwargs["exclusive"] = True  # a second program must not share the robot
        try:
            ser = serial.serial_for_url(self.url, **kwargs)
        except (serial.SerialException, OSError) as exc:
            raise open_error(self.url, exc) from None
        except ValueError as exc:
            raise RobotError("not_found", f"{self.url} is not a usable port: {exc}") from None
        with contextlib.suppress(serial.SerialException, OSError):
            ser.reset_input_buffer()  # stale bytes from before we opened it
        return ser

    def _next_seq(self) -> int:
        with self._lock:
            self._seq = self._seq % MAX_SEQ + 1
            return self._seq

    def _hello_bytes(self) -> tuple[int, bytes]:
        """A HELLO for a new connection: a random starting seq and a fresh nonce (section 4),
        so no robot can answer it, or the frames after it, from another host's memory."""
        with self._lock:
            self._seq = random.randint(1, MAX_SEQ)
            seq = self._seq
        fields = {"proto": PROTOCOL_VERSION, "host": "robota-gui", "nonce": _new_nonce()}
        return seq, encode(seq, "HELLO", fields)

    def _handshake(self, ser: serial.SerialBase) -> RobotIdentity:
        """HELLO on this thread, before the link thread owns the port. Retries resend the
        identical bytes, and a late reply to any try is taken (section 4)."""
        parser = FrameParser()
        n_bytes = 0
        seq, hello = self._hello_bytes()
        tries = max(N_HELLO_TRIES, 1 + self.n_retries)
        n_tries = 0
        while n_tries < tries or (n_tries < N_HELLO_TRIES_NOISY and parser.n_bad_numbered_frames):
            n_tries += 1
            try:
                ser.write(hello)
            except (serial.SerialException, OSError) as exc:
                raise RobotError("link_lost", f"Could not write to {self.url}: {exc}") from None
            deadline = _host_now() + self.timeout_s
            while _host_now() < deadline:
                try:
                    data = ser.read(ser.in_waiting or 1)
                except (serial.SerialException, OSError) as exc:
                    raise RobotError("link_lost", f"{self.url} failed: {exc}") from None
                n_bytes += len(data)
                for frame in parser.feed(data):
                    is_reply = frame.verb in ("ACK", "ERR") and frame.get("cmd") in (None, "HELLO")
                    if frame.seq == seq and is_reply:
                        self._n_bad_frames_before += parser.n_bad_frames
                        return self._check_hello(frame)
        self._n_bad_frames_before += parser.n_bad_frames
        if n_bytes and parser.n_frames == 0:
            raise RobotError(
                "not_robota",
                f"The device at {self.url} sends data but does not speak the Robota protocol "
                "(wrong port, or wrong baud rate?).",
            )
        if parser.n_frames or parser.n_bad_frames:
            raise RobotError(
                "no_reply",
                f"{self.url} sends Robota frames but never answered HELLO ({n_tries} tries of "
                f"{self.timeout_s:.1f} s; {parser.n_bad_frames} damaged frames): the line is "
                "noisy or the robot is busy. Check the cable, then try again.",
            )
        raise RobotError(
            "no_reply",
            f"No reply from {self.url} within {self.timeout_s:.1f} s ({tries} tries). Is the "
            f"robot powered, and is the baud rate {self.baudrate}?",
        )

    def _check_hello(self, frame: Frame) -> RobotIdentity:
        if frame.verb == "ERR":
            if frame.get("code") == "VERSION":
                raise RobotError(
                    "version",
                    f"The robot speaks protocol {frame.get('proto', '?')} but this app speaks "
                    f"{PROTOCOL_VERSION}. Update the firmware or the app so the major "
                    "versions match.",
                )
            raise RobotError(
                "not_robota", f"The robot refused the handshake ({frame.get('code')})."
            )
        try:
            identity = identity_from_frame(frame)
        except ValueError:
            raise RobotError("not_robota", "The robot's identity reply is malformed.") from None
        if identity.model != ROBOT_MODEL:
            raise RobotError(
                "not_robota", f"The device is a '{identity.model}', not a {ROBOT_MODEL}."
            )
        if identity.protocol_version.partition(".")[0] != str(PROTOCOL_MAJOR):
            raise RobotError(
                "version",
                f"The robot speaks protocol {identity.protocol_version} but this app speaks "
                f"{PROTOCOL_VERSION}. Update the firmware or the app so the major versions match.",
            )
        self._caps = capabilities(frame)
        self._session_id = frame.get("sid") or None
        return identity

    def _attach(self, ser: serial.SerialBase, identity: RobotIdentity) -> None:
        with self._lock:
            self._n_bad_frames_before += self._parser.n_bad_frames
            self._parser = FrameParser()
            self._ser = ser
            self._identity = identity
            self._last_unsolicited_seq = None
            self._last_rx_s = self._last_tx_s = _host_now()
            self._is_connected = True
        self._session_ready.set()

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

    # ----- link thread

    def _link_loop(self) -> None:
        # Nothing may end this thread but disconnect(): a dead link thread would leave the
        # window saying "connected" with no heartbeat, no telemetry and no reconnect.
        while self._running:
            try:
                self._link_step()
            except RobotError as exc:  # a failed write: the link is already dropped and logged
                if self._running:
                    self._drop_link(f"link lost: {exc.message}")
            except Exception as exc:
                if not self._running:
                    return
                # Not an I/O fault: a bug, or a robot we do not understand. It goes to the log
                # file and the window's status bar; the link is dropped and reconnects.
                _log.error("%s: link error: %r", self.url, exc, exc_info=True)
                self._drop_link(f"link lost: {exc}")

    def _link_step(self) -> None:
        ser = self._ser
        if ser is None:
            if not self.reconnect:
                self._running = False
                return
            self._reconnect_with_backoff()
            return
        try:
            # Read everything waiting in one go: at a high telemetry rate on a busy machine,
            # reading a frame at a time lets the backlog (and the replies behind it) grow.
            data = ser.read(ser.in_waiting or 1)
            if data and ser.in_waiting:  # the rest of the frame that woke us
                data += ser.read(ser.in_waiting)
            backlog = ser.in_waiting
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            # TypeError/AttributeError: pyserial racing with close() on another thread.
            if self._running:
                self._drop_link(f"link lost: {exc}")
            return
        now = _host_now()
        if data:
            self._last_rx_s = now
            with self._lock:
                frames = self._parser.feed(data)
            for frame in frames:
                self._dispatch(frame, now)
        if not backlog:
            self._drained_s = now
        if now - self._last_rx_s > self.link_silence_s:
            self._drop_link(f"link lost: the robot has been silent for {self.link_silence_s:.1f} s")
            return
        if self._needs_hello:
            self._needs_hello = False
            self._rehello = self._hello_bytes()
            self._send_hello_again(now)
        elif (
            self._rehello is not None
            and not self._session_ready.is_set()
            and now - self._rehello_sent_s > self.timeout_s
        ):
            self._send_hello_again(now)  # the same bytes: a retry (section 4)
        if now - self._last_tx_s >= self.heartbeat_s:
            self._send_nowait("PING", {})
        self._prune_pending(now)

    def _send_hello_again(self, now: float) -> None:
        assert self._rehello is not None
        seq, data = self._rehello
        with self._lock:
            self._pending.setdefault(seq, _Pending("HELLO", now, is_waited=False))
        self._rehello_sent_s = now
        self._write(data)

    def _reconnect_with_backoff(self) -> None:
        for delay_s in (*_BACKOFF_S, *([_BACKOFF_S[-1]] * 10_000)):
            if not self._running:
                return
            try:
                ser = self._open()
            except RobotError as exc:
                self._last_error = exc.message
                self._sleep_while_running(delay_s)
                continue
            try:
                identity = self._handshake(ser)
            except RobotError as exc:
                self._last_error = exc.message
                ser.close()
                self._sleep_while_running(delay_s)
                continue
            self._attach(ser, identity)
            self._n_reconnects += 1
            hz = self._telemetry_request_hz()
            if hz:
                self._send_nowait("TELEM", {"hz": hz})
            self._emit("link_restored", None, None, {"message": f"reconnected to {self.url}"})
            return

    def _sleep_while_running(self, delay_s: float) -> None:
        end = _host_now() + delay_s
        while self._running and _host_now() < end:
            time.sleep(min(0.02, delay_s))

    def _prune_pending(self, now: float) -> None:
        with self._lock:
            stale = [
                s
                for s, p in self._pending.items()
                if not p.is_waited and now - p.t_sent_s > 4 * self.timeout_s
            ]
            for s in stale:
                del self._pending[s]

    def _dispatch(self, frame: Frame, now: float) -> None:
        verb = frame.verb
        if verb in ("ACK", "ERR"):
            self._on_reply(frame, now)
            return
        if verb not in ("TEL", "EVT"):
            return
        is_boot = verb == "EVT" and frame.get("ev") == "BOOT"
        with self._lock:
            last = self._last_unsolicited_seq
            if last is not None and not is_boot:
                gap = (frame.seq - last - 1) % (MAX_SEQ + 1)
                # More than half the counter is a restart of it we did not see (a lost BOOT),
                # not tens of thousands of lost frames: the link would have been declared lost.
                if gap <= MAX_SEQ // 2:
                    self._n_lost += gap
            self._last_unsolicited_seq = frame.seq
        try:
            if verb == "TEL":
                state = state_from_frame(frame, now)
                with self._lock:
                    self._latest = state
                    self._history.append(state)
                    self._n_telemetry += 1
                    self._tel_times.append(now)
            else:
                self._on_event(frame, now)
        except ValueError:
            self._n_bad_frames_before += 1

    def _on_reply(self, frame: Frame, now: float) -> None:
        with self._lock:
            p = self._pending.get(frame.seq)
            if p is None or frame.get("cmd") not in (None, p.verb):
                return
            if not p.is_waited:
                del self._pending[frame.seq]
            if p.frame is None:
                self._rtts_ms.append((now - p.t_sent_s) * 1000.0)
            p.frame = frame
        p.event.set()
        if p.verb == "HELLO" and frame.verb == "ACK" and not p.is_waited:
            try:
                self._identity = self._check_hello(frame)
            except RobotError as exc:
                self._drop_link(exc.message)
                return
            self._rehello = None
            self._session_ready.set()
            hz = self._telemetry_request_hz()
            if hz:
                self._send_nowait("TELEM", {"hz": hz})
        elif frame.verb == "ERR" and not p.is_waited:
            code = frame.get("code") or "?"
            if code == "NO_SESSION":
                self._session_lost()
            if code == "UNSUPPORTED" and p.verb == "TELEM":
                return  # optional capability (section 7)
            self._emit("error", None, None, {"message": f"{p.verb} refused: {_err_words(frame)}"})

    def _on_event(self, frame: Frame, now: float) -> None:
        event = event_from_frame(frame, now)
        wire = frame.get("ev")
        if wire == "BOOT":
            # Everything the robot knew is gone, including a trial and our session.
            self._session_lost()
            self._session_id = "lost"  # launches tagged with it are refused until HELLO
            self._abort_trials("the robot rebooted during the trial", is_final=True)
        elif wire == "LAUNCHED":
            trial = frame.get("id")
            with self._lock:
                wait = self._trials.get(int(trial)) if trial and trial.isdigit() else None
            if wait is not None:
                wait.is_launched = True
        elif wire == "TRIAL_DONE":
            trial = frame.get("id")
            with self._lock:
                wait = self._trials.get(int(trial)) if trial and trial.isdigit() else None
            if wait is not None:
                wait.done = frame
                wait.event.set()
            # Subscribers get the TrialResult fields (teleoperated launches have trial_id 0).
            result = self._trial_from_frame(
                frame,
                _num(frame, "v", math.nan),
                math.nan,
                _num(frame, "t1", math.nan),
                _num(frame, "t2", math.nan),
            )
            event = replace(event, data={**asdict(result), "wire": wire})
        self._deliver(event)

    def _session_lost(self) -> None:
        self._session_ready.clear()
        self._needs_hello = True

    def _abort_trials(self, reason: str, *, is_final: bool = False) -> None:
        with self._lock:
            trials = list(self._trials.values())
        for t in trials:
            if t.done is None:
                t.abort_reason = reason
                t.is_final = t.is_final or is_final
                t.event.set()

    # ----- events

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        with self._lock:
            self._subscribers.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                if callback in self._subscribers:
                    self._subscribers.remove(callback)

        return unsubscribe

    def _emit(
        self, kind: str, t_robot_ms: float | None, trial_id: int | None, data: Mapping[str, object]
    ) -> None:
        self._deliver(RobotEvent(kind, t_robot_ms, _host_now(), trial_id, dict(data)))

    def _deliver(self, event: RobotEvent) -> None:
        with self._lock:
            subscribers = list(self._subscribers)
        for callback in subscribers:
            try:
                callback(event)
            except Exception:  # a broken subscriber must not kill the link thread
                _log.exception("robot event subscriber %r failed", callback)

    # ----- requests

    def _write(self, data: bytes) -> None:
        ser = self._ser
        if ser is None:
            raise RobotError("link_lost", self._not_connected_words())
        try:
            with self._write_lock:
                ser.write(data)
                self._last_tx_s = _host_now()
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            # An I/O error on write loses the link as one on read does (section 10): the link
            # thread reconnects.
            if self._running and self._ser is ser:
                self._drop_link(f"link lost: could not write: {exc}")
            raise RobotError("link_lost", f"Could not write to {self.url}: {exc}") from None

    def _not_connected_words(self) -> str:
        extra = f" ({self._last_error})" if self._last_error else ""
        return f"The robot at {self.url} is not connected{extra}."

    def _send_nowait(self, verb: str, fields: Mapping[str, object]) -> int:
        """Send without waiting; the reply is matched (round-trip time, ERR as an event)."""
        seq = self._next_seq()
        with self._lock:
            self._pending[seq] = _Pending(verb, _host_now(), is_waited=False)
        try:
            self._write(encode(seq, verb, fields))
        except RobotError:
            with self._lock:
                self._pending.pop(seq, None)
            raise
        return seq

    def _request(
        self, verb: str, fields: Mapping[str, object], n_retries: int | None = None
    ) -> Frame:
        """Send and wait for ACK; retries reuse the sequence number, so the robot never acts
        twice. A BUSY refusal did nothing, so it is sent again as a new command after the
        robot's `retry` hint (section 9). Raises RobotError for ERR, no reply, or a lost link."""
        give_up_s = _host_now() + BUSY_GIVE_UP_S
        while True:
            frame = self._request_once(verb, fields, n_retries)
            if (
                frame.verb == "ERR"
                and frame.get("code") == "BUSY"
                and verb in _BUSY_RETRIED
                and _host_now() < give_up_s
            ):
                self._sleep_while_running(_busy_wait_s(frame))
                continue
            break
        if frame.verb == "ERR":
            code = frame.get("code") or "?"
            if code == "NO_SESSION":
                self._session_lost()
            raise RobotError(
                _ERR_TO_CODE.get(code, "rejected"), f"{verb}: {_err_words(frame)}", refusal=code
            )
        return frame

    def _request_once(
        self, verb: str, fields: Mapping[str, object], n_retries: int | None
    ) -> Frame:
        if not self._is_connected:
            raise RobotError("link_lost", self._not_connected_words())
        if verb not in _SESSIONLESS and not self._session_ready.wait(
            self.timeout_s * (1 + self.n_retries)
        ):
            raise RobotError(
                "link_lost", f"{verb} not sent: the robot rebooted and has not answered HELLO"
            )
        if verb in ("LAUNCH", "TRIAL"):
            fields = {**fields, "sid": self._session_id}
        seq = self._next_seq()
        data = encode(seq, verb, fields)
        p = _Pending(verb, _host_now())
        with self._lock:
            self._pending[seq] = p
        try:
            tries = 1 + (self.n_retries if n_retries is None else n_retries)
            for _ in range(tries):
                self._write(data)
                if self._wait_reply(p):
                    break
                with self._lock:
                    self._n_timeouts += 1
            else:
                self._last_error = f"no reply to {verb}"
                raise RobotError(
                    "no_reply",
                    f"The robot did not answer {verb} within {self.timeout_s:.1f} s "
                    f"({tries} tries).",
                )
        finally:
            with self._lock:
                self._pending.pop(seq, None)
        if p.frame is None:
            raise RobotError("link_lost", f"{verb} not confirmed: {p.failure}")
        return p.frame

    def _wait_reply(self, p: _Pending) -> bool:
        """Wait one timeout for the reply, longer while the link thread has not yet read what
        arrived before the timeout ran out (a busy host, not a silent robot)."""
        start = _host_now()
        if p.event.wait(self.timeout_s):
            return True
        while _host_now() - start < self.timeout_s * _BACKLOG_STRETCH:
            deadline = start + self.timeout_s
            if self._drained_s >= deadline or not self._is_connected:
                return p.event.is_set()
            if p.event.wait(0.01):
                return True
        return p.event.is_set()

    # ----- state

    def latest_state(self) -> RobotState | None:
        with self._lock:
            return self._latest

    def recent_states(self, after_t_robot_ms: float | None = None) -> list[RobotState]:
        """Every telemetry sample received (the last N_HISTORY), oldest first, optionally only
        those stamped after `after_t_robot_ms`: for recording without missing any, where
        polling `latest_state` at the control rate would skip some."""
        with self._lock:
            states = list(self._history)
        if after_t_robot_ms is None:
            return states
        return [s for s in states if s.t_robot_ms > after_t_robot_ms]

    def query_state(self) -> RobotState:
        frame = self._request("STATE", {})
        state = state_from_frame(frame, _host_now())
        with self._lock:
            self._latest = state
        return state

    def set_telemetry_rate(self, hz: int) -> int:
        """Ask for `hz` samples/s (kept as the wanted rate across reconnects); returns the rate
        applied, which the robot's `telmax` and a UART's bandwidth may lower (section 6)."""
        self.telemetry_hz = max(int(hz), 0)
        return self._apply_telemetry_rate(self._telemetry_request_hz() if hz else 0)

    def _apply_telemetry_rate(self, hz: int) -> int:
        frame = self._request("TELEM", {"hz": int(hz)})
        try:
            return int(frame.get("hz") or "0")
        except ValueError:
            return 0

    def stats(self) -> LinkStats:
        now = _host_now()
        with self._lock:
            recent = [t for t in self._tel_times if now - t <= 1.0]
            rtt = statistics.median(self._rtts_ms) if self._rtts_ms else None
            return LinkStats(
                round_trip_ms=rtt,
                telemetry_hz=float(len(recent)),
                n_bad_frames=self._n_bad_frames_before + self._parser.n_bad_frames,
                n_timeouts=self._n_timeouts,
                last_error=self._last_error,
                n_telemetry=self._n_telemetry,
                n_unsolicited_lost=self._n_lost,
                n_reconnects=self._n_reconnects,
            )

    # ----- commands

    def _limits(self) -> JointLimits:
        if self._identity is None:
            raise RobotError("link_lost", self._not_connected_words())
        return self._identity.limits

    def home(self) -> None:
        self._request("HOME", {})

    def stream_setpoint(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        lim = self._limits()
        _, t1, t2 = lim.clamp(lim.speed_min, _finite(theta1_deg), _finite(theta2_deg))
        t1, t2 = round(t1, 3), round(t2, 3)
        # Streamed at the control rate: never wait; a refusal arrives as an "error" event.
        self._send_nowait("SET", {"t1": t1, "t2": t2})
        return t1, t2

    def stop_motion(self) -> None:
        self._request("STOP", {})

    def launch(self, speed: float) -> float:
        lim = self._limits()
        v = round(lim.clamp(_finite(speed), 0.0, 0.0)[0], 3)
        self._request("LAUNCH", {"v": v})
        return v

    def start_strike(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        lim = self._limits()
        _, t1, t2 = lim.clamp(lim.speed_min, _finite(theta1_deg), _finite(theta2_deg))
        t1, t2 = round(t1, 3), round(t2, 3)
        self._request("STRIKE", {"t1": t1, "t2": t2})
        return t1, t2

    def emergency_stop(self) -> None:
        self._request("ESTOP", {}, n_retries=max(self.n_retries, 3))

    def reset_stop(self) -> None:
        self._request("RESET", {})

    def maintenance(self) -> None:
        """Simulated robot only: re-tighten the catapult (resets wear)."""
        if "maintenance" not in self._caps:
            raise RobotError("rejected", "This robot has no remote maintenance.")
        self._request("MAINT", {})

    def run_trial(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        timeout_s: float = 5.0,
    ) -> TrialResult:
        with self._lock:
            self._trial_id += 1
            trial_id = self._trial_id
        try:
            lim = self._limits()
            v, t1, t2 = lim.clamp(_finite(speed), _finite(theta1_deg), _finite(theta2_deg))
            dt = min(max(_finite(delay_ms), 0.0), lim.delay_max_ms)
        except (RobotError, ValueError) as exc:
            reason = exc.message if isinstance(exc, RobotError) else str(exc)
            return _aborted(trial_id, speed, delay_ms, theta1_deg, theta2_deg, reason)
        v, dt, t1, t2 = round(v, 3), round(dt, 3), round(t1, 3), round(t2, 3)
        wait = _TrialWait()
        with self._lock:
            self._trials[trial_id] = wait
        try:
            return self._run_trial(wait, trial_id, v, dt, t1, t2, timeout_s)
        finally:
            with self._lock:
                self._trials.pop(trial_id, None)

    def _run_trial(
        self,
        wait: _TrialWait,
        trial_id: int,
        v: float,
        dt: float,
        t1: float,
        t2: float,
        timeout_s: float,
    ) -> TrialResult:
        # _request adds the session id: a retry reaching a rebooted robot is refused.
        fields = {"id": trial_id, "v": v, "dt": dt, "t1": t1, "t2": t2}
        for attempt in range(1 + _N_TRIAL_RESENDS):
            try:
                ack = self._request("TRIAL", fields)
            except RobotError as exc:
                if exc.refusal:
                    # The robot refused it: nothing was launched.
                    return _aborted(trial_id, v, dt, t1, t2, f"trial not started: {exc.message}")
                # No reply, or the link went: the robot may have launched. Ask it (section 6,
                # "Late results"), never guess.
                result = self._reconcile(wait, trial_id, v, dt, t1, t2, timeout_s, exc.message)
                # Proven never to have run (UNKNOWN_TRIAL after every copy): send it again as
                # a new command, which cannot launch a second ball.
                if result.reason.startswith(_NOT_STARTED) and attempt < _N_TRIAL_RESENDS:
                    wait.event.clear()
                    wait.abort_reason = ""
                    continue
                return result
            t_ack_ms = _num(ack, "t", math.inf)
            return self._await_trial(wait, trial_id, v, dt, t1, t2, timeout_s, t_ack_ms)
        raise AssertionError("unreachable")

    def _await_trial(
        self,
        wait: _TrialWait,
        trial_id: int,
        v: float,
        dt: float,
        t1: float,
        t2: float,
        timeout_s: float,
        t_ack_ms: float,
    ) -> TrialResult:
        deadline = _host_now() + timeout_s
        # A noisy line may eat the replies to RESULT too: keep asking a while longer, as long
        # as the robot is there (only "no reply" extends it).
        noisy_deadline = deadline + 2 * timeout_s
        next_poll_s = _host_now() + _RESULT_POLL_S
        while True:
            slice_s = min(0.02, max(deadline - _host_now(), 0.0))
            if wait.event.wait(slice_s):
                if wait.done is not None:
                    return self._trial_from_frame(wait.done, v, dt, t1, t2)
                if wait.is_final:
                    return _aborted(trial_id, v, dt, t1, t2, wait.abort_reason)
                return self._reconcile(wait, trial_id, v, dt, t1, t2, timeout_s, wait.abort_reason)
            now = _host_now()
            state = self.latest_state()
            # Telemetry says the trial is over but TRIAL_DONE has not come (lost on a noisy
            # line), or it has been a while: ask the robot for its record.
            is_over = state is not None and not state.trial_active and state.t_robot_ms > t_ack_ms
            if not (is_over or now >= next_poll_s or now >= deadline):
                continue
            next_poll_s = now + _RESULT_POLL_S
            t_ack_ms = state.t_robot_ms if is_over and state is not None else t_ack_ms
            try:
                frame = self._request("RESULT", {"id": trial_id})
            except RobotError as exc:
                if exc.code == "rejected":
                    return _aborted(trial_id, v, dt, t1, t2, "the robot lost the trial")
                if wait.event.is_set():
                    continue
                limit = noisy_deadline if exc.code == "no_reply" else deadline
                if _host_now() >= limit:
                    return _aborted(trial_id, v, dt, t1, t2, f"no result: {exc.message}")
                continue
            if frame.get("state") == "done":
                return self._trial_from_frame(frame, v, dt, t1, t2)
            if _host_now() >= deadline:
                return _aborted(trial_id, v, dt, t1, t2, f"no result within {timeout_s:.1f} s")

    def _result_through_noise(self, trial_id: int, timeout_s: float) -> Frame:
        """RESULT, asked again while the link is up but the replies do not get through (a
        noisy line), for up to `timeout_s`; a refusal or a lost link ends it at once."""
        end_s = _host_now() + timeout_s
        while True:
            try:
                return self._request("RESULT", {"id": trial_id})
            except RobotError as exc:
                if exc.refusal or exc.code != "no_reply" or _host_now() >= end_s:
                    raise

    def _reconcile(
        self,
        wait: _TrialWait,
        trial_id: int,
        v: float,
        dt: float,
        t1: float,
        t2: float,
        timeout_s: float,
        reason: str,
    ) -> TrialResult:
        """What became of a trial whose TRIAL got no reply or whose link was cut: its events,
        or the robot's record after a reconnect (records survive a new HELLO), decide."""
        if wait.done is not None:
            return self._trial_from_frame(wait.done, v, dt, t1, t2)
        end_s = _host_now() + _RECONCILE_WAIT_S
        while not self._session_ready.is_set() and self._running and _host_now() < end_s:
            if wait.is_final:
                return _aborted(trial_id, v, dt, t1, t2, wait.abort_reason)
            self._session_ready.wait(0.05)
        if wait.done is not None:
            return self._trial_from_frame(wait.done, v, dt, t1, t2)
        if wait.is_final:
            return _aborted(trial_id, v, dt, t1, t2, wait.abort_reason)
        try:
            frame = self._result_through_noise(trial_id, timeout_s)
        except RobotError as exc:
            if exc.refusal == "UNKNOWN_TRIAL" and not wait.is_launched:
                return _aborted(trial_id, v, dt, t1, t2, f"{_NOT_STARTED}: {reason}")
            what = "launched" if wait.is_launched else "may have launched"
            return _aborted(
                trial_id, v, dt, t1, t2, f"{reason}; the robot {what} (no result: {exc.message})"
            )
        if frame.get("state") == "done":
            return self._trial_from_frame(frame, v, dt, t1, t2)
        # It is running: wait for it as for any trial (a fresh wait, the link may be new).
        wait.event.clear()
        wait.abort_reason = ""
        return self._await_trial(wait, trial_id, v, dt, t1, t2, timeout_s, -math.inf)

    def _trial_from_frame(
        self, frame: Frame, v: float, dt: float, t1: float, t2: float
    ) -> TrialResult:
        def num(key: str) -> float | None:
            text = frame.get(key)
            try:
                value = float(text) if text not in (None, "-") else None
            except ValueError:
                value = None
            return value if value is not None and math.isfinite(value) else None

        outcome = frame.get("out") or "aborted"
        if outcome not in ("hit", "miss", "aborted", "unknown"):
            outcome = "aborted"
        has_sensor = self._identity is not None and self._identity.has_hit_sensor
        measured_dt = num("dt")
        return TrialResult(
            trial_id=int(frame.get("id") or 0),
            speed=v,
            delay_ms=measured_dt if measured_dt is not None else math.nan,
            theta1_deg=t1,
            theta2_deg=t2,
            outcome=outcome,  # type: ignore[arg-type]
            outcome_source="none" if outcome == "aborted" or not has_sensor else "sensor",
            reason=(frame.get("why") or "").replace("_", " "),
            t_launch_ms=num("tl"),
            t_strike_ms=num("ts"),
        )


def _num(frame: Frame, key: str, default: float) -> float:
    try:
        return float(frame.get(key) or "")
    except ValueError:
        return default


def _finite(x: float) -> float:
    value = float(x)
    if not math.isfinite(value):
        raise ValueError(f"{x!r} is not a finite number")
    return value


def _busy_wait_s(frame: Frame) -> float:
    """How long to wait before resending a command refused with BUSY."""
    try:
        retry_s = float(frame.get("retry") or "nan") / 1000.0
    except ValueError:
        retry_s = math.nan
    if not math.isfinite(retry_s) or retry_s <= 0:
        return _BUSY_WAIT_DEFAULT_S
    low, high = _BUSY_WAIT_S
    return min(max(retry_s, low), high)


def _err_words(frame: Frame) -> str:
    code = frame.get("code") or "?"
    return f"{ERROR_CODES.get(code, 'refused')} ({code})"


def _aborted(
    trial_id: int, speed: float, delay_ms: float, t1: float, t2: float, reason: str
) -> TrialResult:
    return TrialResult(
        trial_id=trial_id,
        speed=float(speed),
        delay_ms=math.nan,
        theta1_deg=float(t1),
        theta2_deg=float(t2),
        outcome="aborted",
        outcome_source="none",
        reason=reason or "aborted",
    )
