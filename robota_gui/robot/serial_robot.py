"""`SerialRobot`: the host-side driver for a Robota (real or simulated) over pyserial.

One link thread reads and parses frames, keeps the latest state, sends the heartbeat the
firmware watchdog needs, and reconnects with backoff; commands are written under a lock from
any thread and matched to replies by sequence number.

What the record of a trial says is what the robot reported (docs/protocol.md sections 4-6):
the trial id is its idempotency key, a trial whose LAUNCHED or ACK was seen is launched
whatever happens next, and no timeout or retry is decided before everything the OS holds
has been read and dispatched.
"""

from __future__ import annotations

import contextlib
import logging
import math
import random
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, replace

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
from robota_gui.robot.link_requests import (
    ESTOP_WORDS,
    SETTLE_MAX_S,
    LinkRequests,
    StopResend,
    err_words,
)
from robota_gui.robot.link_state import Pending, host_now
from robota_gui.robot.port_io import (
    SOCKET_CHUNK,
    has_unread,
    has_unread_safe,
    is_uart,
    open_error,
    open_port,
    read_some,
)
from robota_gui.robot.protocol import (
    PROTOCOL_MAJOR,
    PROTOCOL_VERSION,
    ROBOT_MODEL,
    capabilities,
    event_from_frame,
    identity_from_frame,
    state_from_frame,
)
from robota_gui.robot.trial_results import (
    REBOOTED_LAUNCHED,
    REBOOTED_MAYBE,
    TrialWait,
    aborted,
    finite,
    int_field,
    nan_or,
    not_started,
    opt_num,
    result_from_record,
)
from robota_gui.robot.wire import MAX_SEQ, Frame, FrameParser, encode

#: What others import from here (`is_uart` and `open_error` live in port_io.py).
__all__ = [
    "ESTOP_WORDS",
    "KEEPALIVE_MS",
    "N_HELLO_TRIES",
    "SerialRobot",
    "is_uart",
    "open_error",
]

_log = logging.getLogger(__name__)
#: Keep-alive after this much silence. The protocol allows up to 100 ms; half of it leaves a
#: 250 ms robot watchdog 200 ms of host stall (a busy machine) instead of 150.
KEEPALIVE_MS = 50.0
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
#: A TRIAL proven never to have run (no reply, then UNKNOWN_TRIAL) is sent again this often.
_N_TRIAL_RESENDS = 2
#: How long a trial cut by a lost link waits for the reconnect to ask the robot what happened.
_RECONCILE_WAIT_S = 3.0
#: Section 6: on a UART the host asks for at most half of the line's frames (10 bits a byte,
#: about 80 bytes a telemetry frame).
_UART_TEL_BYTES = 160
#: Refusals of a TRIAL (or LAUNCH) that prove it never ran (contract of issue 24): NO_SESSION
#: only while no ACK or LAUNCHED was seen and the robot did not reboot under it.
_NOT_STARTED_REFUSALS = ("BUSY", "RANGE", "ESTOP", "UNSUPPORTED", "NO_SESSION")


def _new_nonce() -> str:
    return f"{random.getrandbits(32):08X}"


class SerialRobot(LinkRequests):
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
        super().__init__()
        #: Called with the speed just before a teleoperated LAUNCH goes out (a control core
        #: notes it where a kill cannot lose it: that launch has no id to ask the robot about).
        self.before_launch: Callable[[float], None] | None = None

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
        self._event_t_ms = self._hello_t_ms if self._hello_t_ms is not None else -math.inf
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
        self._ask_latch()
        return identity

    def _ask_latch(self) -> None:
        """STATE, unwaited: its `es` tells whether the e-stop is latched on a new link (the
        HELLO reply does not say, and a robot without telemetry sends no TEL)."""
        with contextlib.suppress(RobotError):
            self._send_nowait("STATE", {})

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
        return open_port(self.url, self.baudrate)

    def _hello_bytes(self) -> tuple[int, bytes]:
        """A HELLO for a new connection: a random starting seq and a fresh nonce (section 4),
        so no robot can answer it, or the frames after it, from another host's memory."""
        with self._lock:
            self._seq = random.randint(1, MAX_SEQ)
            seq = self._seq
        fields = {
            "proto": PROTOCOL_VERSION,
            "host": "robota-gui",
            "nonce": _new_nonce(),
        }
        return seq, encode(seq, "HELLO", fields)

    def _handshake(self, ser: serial.SerialBase) -> RobotIdentity:
        """HELLO on this thread, before the link thread owns the port. Retries resend the
        identical bytes, and a late reply to any try is taken (section 4); a try is over only
        once what the OS holds has been read. The parser and the frames after the reply go to
        the link thread (`_attach`)."""
        parser = FrameParser()
        buffer = bytearray(SOCKET_CHUNK)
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
            deadline = host_now() + self.timeout_s
            give_up_s = deadline + SETTLE_MAX_S
            while True:
                try:
                    data = read_some(ser, buffer)
                except (serial.SerialException, OSError, ValueError) as exc:
                    raise RobotError("link_lost", f"{self.url} failed: {exc}") from None
                n_bytes += len(data)
                frames = parser.feed(data)
                for i, frame in enumerate(frames):
                    is_reply = frame.verb in ("ACK", "ERR") and frame.get("cmd") in (
                        None,
                        "HELLO",
                    )
                    if frame.seq == seq and is_reply:
                        identity = self._check_hello(frame)
                        self._handed_over = (parser, frames[i + 1 :])
                        return identity
                now = host_now()
                if now >= deadline and (now >= give_up_s or not has_unread_safe(ser)):
                    break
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
                "not_robota",
                f"The device is a '{identity.model}', not a {ROBOT_MODEL}.",
            )
        if identity.protocol_version.partition(".")[0] != str(PROTOCOL_MAJOR):
            raise RobotError(
                "version",
                f"The robot speaks protocol {identity.protocol_version} but this app speaks "
                f"{PROTOCOL_VERSION}. Update the firmware or the app so the major versions match.",
            )
        self._caps = capabilities(frame)
        self._session_id = frame.get("sid") or None
        self._hello_t_ms = opt_num(frame, "t")
        return identity

    def _attach(self, ser: serial.SerialBase, identity: RobotIdentity) -> None:
        parser, frames = self._handed_over or (FrameParser(), [])
        self._handed_over = None
        with self._lock:
            self._n_bad_frames_before += self._parser.n_bad_frames
            self._parser = parser  # a frame cut by the end of the handshake's last read
            self._unhandled = frames
            self._ser = ser
            self._identity = identity
            self._last_unsolicited_seq = None
            self._last_rx_s = self._last_tx_s = host_now()
            self._is_connected = True
        self._session_ready.set()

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
        if self._unhandled:
            frames, self._unhandled = self._unhandled, []
            self._dispatch_all(frames, host_now())
        io_errors = (
            serial.SerialException,
            OSError,
            TypeError,
            AttributeError,
            ValueError,
        )
        try:
            data = read_some(ser, self._read_buffer)
        except io_errors as exc:
            # TypeError/AttributeError/ValueError: pyserial racing with close() on another
            # thread (a closed socket's fd is -1).
            if self._running:
                self._drop_link(f"link lost: {exc}")
            return
        now = host_now()
        if data:
            self._last_rx_s = now
            self._dispatch_all(self._parser.feed(data), now)
        # Only now, with what was read dispatched: if the OS holds nothing, every reply that
        # arrived before `t_check` has been seen, and a timeout may be decided.
        t_check = host_now()
        try:
            is_unread = has_unread(ser)
        except io_errors:
            is_unread = True  # the next read reports the fault
        if not is_unread:
            self._settled_s = t_check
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
            and self._settled_s - self._rehello_sent_s > self.timeout_s
        ):
            # The same bytes: a retry (section 4), once all that came before was read.
            self._send_hello_again(now)
        if now - self._last_tx_s >= self.heartbeat_s:
            self._send_nowait("PING", {})
        self._prune_pending(now)

    def _send_hello_again(self, now: float) -> None:
        assert self._rehello is not None
        seq, data = self._rehello
        with self._lock:
            self._pending.setdefault(seq, Pending("HELLO", now, is_waited=False))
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
            hello_ms = self._hello_t_ms
            # The robot clock of the latest event or reply (a PING's comes every 50 ms).
            if hello_ms is not None and hello_ms + 1.0 < self._event_t_ms:
                # Its clock went back: it rebooted while the link was down (no BOOT reached
                # us). A trial sent before is not "not started": its record went with it.
                _log.warning("%s: the robot rebooted while the link was down", self.url)
                self._set_estop_latched(False, "reboot")
                self._abort_trials_on_boot()
            self._event_t_ms = hello_ms if hello_ms is not None else -math.inf
            hz = self._telemetry_request_hz()
            if hz:
                self._send_nowait("TELEM", {"hz": hz})
            self._ask_latch()
            self._emit("link_restored", None, None, {"message": f"reconnected to {self.url}"})
            return

    def _prune_pending(self, now: float) -> None:
        with self._lock:
            stale = [
                s
                for s, p in self._pending.items()
                if not p.is_waited and now - p.t_sent_s > 4 * self.timeout_s
            ]
            for s in stale:
                del self._pending[s]

    def _dispatch_all(self, frames: list[Frame], now: float) -> None:
        # Per frame only what must happen now; a TEL is stored as it came and decoded when
        # someone asks (benchmarks/bench_link_reader.py: the reader keeps up with > 1 MB/s).
        for frame in frames:
            verb = frame.verb
            if verb == "TEL":
                self._count_unsolicited(frame.seq)
                self._latest_tel = entry = (frame, now)
                self._history.append(entry)
                self._tel_times.append(now)
                self._n_telemetry += 1
                es = frame.get("es")
                if es is not None and (es == "1") != self._is_estop_latched:
                    self._set_estop_latched(es == "1", "telemetry")
            elif verb == "ACK" or verb == "ERR":
                self._on_reply(frame, now)
            elif verb == "EVT":
                self._count_unsolicited(frame.seq, is_boot=frame.get("ev") == "BOOT")
                try:
                    self._on_event(frame, now)
                except ValueError:
                    self._n_bad_frames_before += 1

    def _count_unsolicited(self, seq: int, *, is_boot: bool = False) -> None:
        """TEL and EVT share the robot's counter: a gap is that many frames lost (section 6)."""
        last = self._last_unsolicited_seq
        if last is not None and not is_boot:
            gap = (seq - last - 1) % (MAX_SEQ + 1)
            # More than half the counter is a restart of it we did not see (a lost BOOT), not
            # tens of thousands of lost frames: the link would have been declared lost.
            if gap <= MAX_SEQ // 2:
                self._n_lost += gap
        self._last_unsolicited_seq = seq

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
        # What the reply says of the robot is noted before its requester wakes up.
        t = opt_num(frame, "t")
        if t is not None and t > self._event_t_ms:
            self._event_t_ms = t
        if frame.verb == "ERR":
            if frame.get("code") == "ESTOP":
                self._set_estop_latched(True, f"{p.verb} refused")
        elif p.verb in ("TRIAL", "LAUNCH"):
            self._note_launch(frame, is_ack=True)
        elif p.verb == "ESTOP":
            self._set_estop_latched(True, "ESTOP acknowledged")
        elif p.verb == "STATE" and frame.get("es") is not None:
            self._set_estop_latched(frame.get("es") == "1", "STATE")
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
            self._ask_latch()
        elif frame.verb == "ERR" and not p.is_waited:
            code = frame.get("code") or "?"
            if code == "NO_SESSION":
                self._session_lost()
            if code == "UNSUPPORTED" and p.verb == "TELEM":
                return  # optional capability (section 7)
            self._emit(
                "error",
                None,
                None,
                {"message": f"{p.verb} refused: {err_words(frame)}"},
            )

    def _wait_of(self, frame: Frame) -> TrialWait | None:
        trial = frame.get("id")
        if not trial or not trial.isdigit() or trial == "0":
            return None
        with self._lock:
            return self._trials.get(int(trial))

    def _note_launch(self, frame: Frame, *, is_ack: bool) -> None:
        """LAUNCHED, or an ACK of TRIAL/LAUNCH: the trial ran (contract of issue 24)."""
        wait = self._wait_of(frame)
        if wait is None:
            return
        wait.is_launched = True
        t = opt_num(frame, "t")
        if is_ack:
            wait.t_ack_ms = t
        else:
            wait.t_launch_ms = t
        if math.isnan(wait.speed):
            v = opt_num(frame, "v")
            wait.speed = v if v is not None else math.nan

    def _on_event(self, frame: Frame, now: float) -> None:
        event = event_from_frame(frame, now)
        wire = frame.get("ev")
        if event.t_robot_ms is not None:
            # After a BOOT the clock starts again: what came before it says nothing now.
            is_newer = wire == "BOOT" or event.t_robot_ms > self._event_t_ms
            self._event_t_ms = event.t_robot_ms if is_newer else self._event_t_ms
        if wire == "BOOT":
            # Everything the robot knew is gone, including a trial, our session and its latch.
            self._session_lost()
            self._session_id = "lost"  # launches tagged with it are refused until HELLO
            self._set_estop_latched(False, "reboot")
            self._abort_trials_on_boot()
        elif wire == "LAUNCHED":
            self._note_launch(frame, is_ack=False)
        elif wire == "STRIKE_STARTED":
            wait = self._wait_of(frame)
            if wait is not None and wait.strike is None:
                wait.strike = frame
        elif wire == "ESTOP":
            self._n_estop_events += 1
            self._set_estop_latched(True, f"EVT ESTOP why={frame.get('why')}")
        elif wire == "ESTOP_RESET":
            self._set_estop_latched(False, "EVT ESTOP_RESET")
        elif wire == "TRIAL_DONE":
            wait = self._wait_of(frame)
            if wait is not None:
                wait.done = frame
                wait.event.set()
            # Subscribers get the TrialResult fields (teleoperated launches have trial_id 0).
            nan = math.nan
            known = wait or TrialWait(int_field(frame, "id"), nan, nan, nan, nan)
            result = result_from_record(known, frame, self._identity)
            event = replace(event, data={**asdict(result), "wire": wire})
        self._deliver(event)

    def _abort_trials_on_boot(self) -> None:
        with self._lock:
            trials = list(self._trials.values())
        for t in trials:
            if math.isnan(t.t_sent_s):
                continue  # not sent yet: it goes to the new boot's session
            t.saw_boot = True
            if t.done is None:
                # A trial it launched stays launched; one it may have received is not "not
                # started" either: its records went with the reboot.
                t.abort_reason = REBOOTED_LAUNCHED if t.is_launched else REBOOTED_MAYBE
                t.is_final = True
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

    # ----- state

    def latest_state(self) -> RobotState | None:
        """Newest state: the last TEL (decoded on first use) or STATE reply, whichever is
        newer. A malformed TEL is skipped (the previous state stays)."""
        entry = self._latest_tel
        cached = self._latest_state
        if entry is None or (cached is not None and cached.t_host_s >= entry[1]):
            return cached
        try:
            state = state_from_frame(*entry)
        except ValueError:
            return cached
        if self._latest_tel is entry:
            self._latest_state = state
        return state

    def recent_states(self, after_t_robot_ms: float | None = None) -> list[RobotState]:
        """Every telemetry sample received (the last N_HISTORY), oldest first, optionally only
        those stamped after `after_t_robot_ms`: for recording without missing any, where
        polling `latest_state` at the control rate would skip some."""
        entries = list(self._history)  # one C call: safe against the link thread's appends
        if after_t_robot_ms is not None:
            # Newest first until the stamp is reached: only those are decoded.
            start = len(entries)
            while start > 0 and _stamp(entries[start - 1][0]) > after_t_robot_ms:
                start -= 1
            entries = entries[start:]
        states = []
        for frame, t_host in entries:
            try:
                states.append(state_from_frame(frame, t_host))
            except ValueError:
                continue  # a malformed TEL: not a sample
        return states

    def query_state(self) -> RobotState:
        frame = self._request("STATE", {})
        state = state_from_frame(frame, host_now())
        self._latest_state = state
        return state

    def set_telemetry_rate(self, hz: int) -> int:
        """Ask for `hz` samples/s (kept as the wanted rate across reconnects); returns the rate
        applied, which the robot's `telmax` and a UART's bandwidth may lower (section 6). A
        robot without `telemetry` in its caps is never sent TELEM: the rate is 0."""
        self.telemetry_hz = max(int(hz), 0)
        if "telemetry" not in self._caps:
            return 0
        return self._apply_telemetry_rate(self._telemetry_request_hz() if hz else 0)

    def _apply_telemetry_rate(self, hz: int) -> int:
        frame = self._request("TELEM", {"hz": int(hz)})
        try:
            return int(frame.get("hz") or "0")
        except ValueError:
            return 0

    def stats(self) -> LinkStats:
        now = host_now()
        times = list(self._tel_times)
        recent = [t for t in times if now - t <= 1.0]
        hz = float(len(recent))
        if len(times) == self._tel_times.maxlen and recent and recent[0] == times[0]:
            # Faster than the window holds: the rate over the span it covers.
            hz = (len(recent) - 1) / max(now - recent[0], 1e-6)
        with self._lock:
            rtt = statistics.median(self._rtts_ms) if self._rtts_ms else None
            return LinkStats(
                round_trip_ms=rtt,
                telemetry_hz=hz,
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
        _, t1, t2 = lim.clamp(lim.speed_min, finite(theta1_deg), finite(theta2_deg))
        t1, t2 = round(t1, 3), round(t2, 3)
        # Streamed at the control rate: never wait; a refusal arrives as an "error" event.
        self._send_nowait("SET", {"t1": t1, "t2": t2})
        return t1, t2

    def stop_motion(self) -> None:
        self._request("STOP", {})

    def launch(self, speed: float) -> float:
        lim = self._limits()
        v = round(lim.clamp(finite(speed), 0.0, 0.0)[0], 3)
        hook = self.before_launch
        if hook is not None and not self._is_estop_latched:  # latched: nothing goes out
            try:
                hook(v)
            except Exception:  # a note that failed must not cost the launch
                _log.exception("%s: the launch note failed", self.url)
        self._request("LAUNCH", {"v": v})
        return v

    def start_strike(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        lim = self._limits()
        _, t1, t2 = lim.clamp(lim.speed_min, finite(theta1_deg), finite(theta2_deg))
        t1, t2 = round(t1, 3), round(t2, 3)
        self._request("STRIKE", {"t1": t1, "t2": t2})
        return t1, t2

    def emergency_stop(self) -> None:
        self._request("ESTOP", {}, n_retries=max(self.n_retries, 3))

    def reset_stop(self) -> None:
        """RESET goes out whatever the host thinks of the latch (section 8)."""
        n_estops = self._n_estop_events
        self._request("RESET", {})
        # EVT ESTOP_RESET came before this ACK when it was latched; a button still held would
        # have latched it again (a new EVT ESTOP). Neither: it is not latched now.
        if self._n_estop_events == n_estops:
            self._set_estop_latched(False, "RESET acknowledged")

    @property
    def is_estop_latched(self) -> bool:
        """The e-stop is latched, as the robot last said: motion commands are not sent."""
        return self._is_estop_latched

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
        """A scripted trial: TRIAL, timed by the robot; without `trial` in the robot's caps,
        LAUNCH (with the id) and a STRIKE sent by the host `delay_ms` later, whose ΔT the
        robot measures. Never raises, never launches twice for one id."""
        with self._lock:
            self._trial_id += 1
            trial_id = self._trial_id
        try:
            lim = self._limits()
            v, t1, t2 = lim.clamp(finite(speed), finite(theta1_deg), finite(theta2_deg))
            dt = min(max(finite(delay_ms), 0.0), lim.delay_max_ms)
        except (RobotError, ValueError) as exc:
            reason = exc.message if isinstance(exc, RobotError) else str(exc)
            v, dt, t1, t2 = (nan_or(x) for x in (speed, delay_ms, theta1_deg, theta2_deg))
            return not_started(TrialWait(trial_id, v, dt, t1, t2), reason, "")
        wait = TrialWait(trial_id, round(v, 3), round(dt, 3), round(t1, 3), round(t2, 3))
        if self._is_estop_latched:
            # Section 8: nothing goes on the wire; nothing happened, so no record either.
            return not_started(wait, ESTOP_WORDS, "ESTOP")
        with self._lock:
            self._trials[trial_id] = wait
        try:
            if "trial" in self._caps:
                return self._run_trial(wait, timeout_s)
            return self._run_launch_strike(wait, timeout_s)
        finally:
            with self._lock:
                self._trials.pop(trial_id, None)

    @property
    def next_trial_id(self) -> int:
        """The id the next `run_trial` sends (a control core announces it to its window
        before the trial goes out, so that a core that dies mid-trial leaves the id behind)."""
        with self._lock:
            return self._trial_id + 1

    def reconcile_trial(
        self,
        trial_id: int,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        timeout_s: float = 5.0,
        *,
        seen_robot_ms: float | None = None,
    ) -> TrialResult:
        """What became of a trial an earlier host (a control core that died) sent with this id:
        the robot's record (RESULT, section 6 "Late results"; records survive a new HELLO),
        waited for while it is in flight. `is_started` is False when the robot never saw it
        (UNKNOWN_TRIAL): nothing launched. Never sends the trial itself. `seen_robot_ms`, the
        robot clock the earlier host saw last: a HELLO reply earlier than it means the robot
        rebooted since (section 4), so its ignorance proves nothing."""
        try:
            lim = self._limits()
            v, t1, t2 = lim.clamp(finite(speed), finite(theta1_deg), finite(theta2_deg))
            dt = min(max(finite(delay_ms), 0.0), lim.delay_max_ms)
        except (RobotError, ValueError):
            v, dt, t1, t2 = (nan_or(x) for x in (speed, delay_ms, theta1_deg, theta2_deg))
        wait = TrialWait(trial_id, round(v, 3), round(dt, 3), round(t1, 3), round(t2, 3))
        hello_ms = self._hello_t_ms
        if seen_robot_ms is not None and hello_ms is not None:
            wait.saw_boot = hello_ms < seen_robot_ms
        with self._lock:
            self._trials[trial_id] = wait
        try:
            return self._reconcile(wait, timeout_s, "the control core died during the trial")
        finally:
            with self._lock:
                self._trials.pop(trial_id, None)

    def _run_trial(self, w: TrialWait, timeout_s: float) -> TrialResult:
        # _request adds the session id: a retry reaching a rebooted robot is refused.
        fields = {"id": w.trial_id, "v": w.v, "dt": w.dt, "t1": w.t1, "t2": w.t2}
        for attempt in range(1 + _N_TRIAL_RESENDS):
            try:
                ack = self._request("TRIAL", fields, trial=w)
            except StopResend:
                return self._reconcile_stopped(w, timeout_s, "TRIAL")
            except RobotError as exc:
                if exc.refusal:
                    return self._refused(w, exc)
                # No reply, or the link went: the robot may have launched. Ask it (section 6,
                # "Late results"), never guess.
                result = self._reconcile(w, timeout_s, exc.message)
                # Proven never to have run (UNKNOWN_TRIAL after every copy): send it again as
                # a new command, which cannot launch a second ball.
                if result.refusal == "UNKNOWN_TRIAL" and attempt < _N_TRIAL_RESENDS:
                    w.event.clear()
                    w.abort_reason = ""
                    continue
                return result
            if ack.get("state") == "done":  # protocol 1.2: a repeat, answered with its record
                return result_from_record(w, ack, self._identity)
            return self._await_trial(w, timeout_s)
        raise AssertionError("unreachable")

    def _run_launch_strike(self, w: TrialWait, timeout_s: float) -> TrialResult:
        """The host's fallback for a robot without `trial` (section 5): LAUNCH with the trial's
        id, then STRIKE when `dt` ms have passed since the LAUNCH went out. The link's latency
        is the same both ways, so the robot runs close to `dt`; its STRIKE_STARTED and
        TRIAL_DONE say the ΔT it ran, and that is what is recorded."""
        try:
            ack = self._request("LAUNCH", {"v": w.v, "id": w.trial_id}, trial=w)
        except StopResend:
            ack = None
        except RobotError as exc:
            if exc.refusal:
                return self._refused(w, exc)
            return self._reconcile(w, timeout_s, exc.message)
        if ack is None and not w.is_launched:
            return self._reconcile_stopped(w, timeout_s, "LAUNCH")
        if ack is not None and ack.get("state") == "done":
            return result_from_record(w, ack, self._identity)
        strike_s = w.t_sent_s + w.dt / 1000.0
        while host_now() < strike_s - 0.002 and not w.event.is_set():
            w.event.wait(min(strike_s - 0.002 - host_now(), 0.05))
        while host_now() < strike_s and not w.event.is_set():
            time.sleep(0)  # the last 2 ms: the OS timer is too coarse for ΔT
        if not w.event.is_set():  # not already over (the ball passed, an e-stop, a reboot)
            try:
                self._request("STRIKE", {"t1": w.t1, "t2": w.t2})
            except RobotError as exc:
                # The trial goes on without a strike; the robot's record says so (dt=-).
                _log.warning(
                    "%s: trial %d: strike not run: %s",
                    self.url,
                    w.trial_id,
                    exc.message,
                )
        return self._await_trial(w, timeout_s)

    def _reconcile_stopped(self, w: TrialWait, timeout_s: float, verb: str) -> TrialResult:
        """The launching command was not sent again (`StopResend`): what became of it."""
        result = self._reconcile(w, timeout_s, f"no reply to {verb}")
        if not result.is_started and self._is_estop_latched:
            return not_started(w, ESTOP_WORDS, "ESTOP")  # proven not run; the latch stops it
        return result

    def _refused(self, w: TrialWait, exc: RobotError) -> TrialResult:
        """The robot (or the host, for a latched e-stop) refused the launching command."""
        code = exc.refusal
        if w.is_launched:
            # A copy ran (its ACK or LAUNCHED was seen); this refusal is of a later copy.
            reason = REBOOTED_LAUNCHED if code == "NO_SESSION" or w.saw_boot else exc.message
            return aborted(w, reason)
        if code == "REPEATED":
            return aborted(
                w,
                f"the robot ran this trial already and no longer keeps its record ({exc.message})",
            )
        if code in _NOT_STARTED_REFUSALS and not (code == "NO_SESSION" and w.saw_boot):
            return not_started(w, exc.message, code)
        if w.saw_boot:
            return aborted(w, REBOOTED_MAYBE)
        return aborted(w, f"the robot refused the trial: {exc.message}")

    def _await_trial(self, w: TrialWait, timeout_s: float) -> TrialResult:
        deadline = host_now() + timeout_s
        # A noisy line may eat the replies to RESULT too: keep asking a while longer, as long
        # as the robot is there (only "no reply" extends it).
        noisy_deadline = deadline + 2 * timeout_s
        next_poll_s = host_now() + _RESULT_POLL_S
        t_hint_ms = w.t_ack_ms if w.t_ack_ms is not None else math.inf
        if w.t_launch_ms is not None:
            t_hint_ms = min(t_hint_ms, w.t_launch_ms)
        while True:
            slice_s = min(0.02, max(deadline - host_now(), 0.0))
            if w.event.wait(slice_s):
                if w.done is not None:
                    return result_from_record(w, w.done, self._identity)
                if w.is_final:
                    return aborted(w, w.abort_reason)
                return self._reconcile(w, timeout_s, w.abort_reason)
            now = host_now()
            state = self.latest_state()
            # Telemetry says the trial is over but TRIAL_DONE has not come (lost on a noisy
            # line), or it has been a while: ask the robot for its record.
            is_over = state is not None and not state.trial_active and state.t_robot_ms > t_hint_ms
            if not (is_over or now >= next_poll_s or now >= deadline):
                continue
            # RESULT's reply waits, as every reply, until what the OS holds is read: a
            # TRIAL_DONE already in the backlog wins over the deadline.
            next_poll_s = now + _RESULT_POLL_S
            t_hint_ms = state.t_robot_ms if is_over and state is not None else t_hint_ms
            try:
                frame = self._request("RESULT", {"id": w.trial_id})
            except RobotError as exc:
                if w.event.is_set():
                    continue
                if exc.code == "rejected":
                    if exc.refusal == "UNKNOWN_TRIAL" and w.saw_boot:
                        return aborted(w, w.abort_reason or REBOOTED_LAUNCHED)
                    return aborted(w, "the robot lost the trial")
                limit = noisy_deadline if exc.code == "no_reply" else deadline
                if host_now() >= limit:
                    return aborted(w, f"no result: {exc.message}")
                continue
            if frame.get("state") == "done":
                return result_from_record(w, frame, self._identity)
            if host_now() >= deadline:
                return aborted(w, f"no result within {timeout_s:.1f} s")

    def _result_through_noise(self, trial_id: int, timeout_s: float) -> Frame:
        """RESULT, asked again while the link is up but the replies do not get through (a
        noisy line), for up to `timeout_s`; a refusal or a lost link ends it at once."""
        end_s = host_now() + timeout_s
        while True:
            try:
                return self._request("RESULT", {"id": trial_id})
            except RobotError as exc:
                if exc.refusal or exc.code != "no_reply" or host_now() >= end_s:
                    raise

    def _reconcile(self, w: TrialWait, timeout_s: float, reason: str) -> TrialResult:
        """What became of a trial whose launching command got no reply or whose link was cut:
        its events, or the robot's record after a reconnect (records survive a new HELLO),
        decide. After a reboot under it the robot has no record: it stays "may have run"."""
        if w.done is not None:
            return result_from_record(w, w.done, self._identity)
        end_s = host_now() + _RECONCILE_WAIT_S
        while not self._session_ready.is_set() and self._running and host_now() < end_s:
            if w.is_final:
                return aborted(w, w.abort_reason)
            self._session_ready.wait(0.05)
        if w.done is not None:
            return result_from_record(w, w.done, self._identity)
        if w.is_final:
            return aborted(w, w.abort_reason)
        try:
            frame = self._result_through_noise(w.trial_id, timeout_s)
        except RobotError as exc:
            if w.done is not None:
                return result_from_record(w, w.done, self._identity)
            if w.is_final:
                return aborted(w, w.abort_reason)
            if exc.refusal == "UNKNOWN_TRIAL" and not w.is_launched and not w.saw_boot:
                return not_started(w, reason, "UNKNOWN_TRIAL")
            what = "launched" if w.is_launched else "may have launched"
            return aborted(w, f"{reason}; the robot {what} (no result: {exc.message})")
        if frame.get("state") == "done":
            return result_from_record(w, frame, self._identity)
        # It is running: wait for it as for any trial (a fresh wait, the link may be new).
        w.is_launched = True
        w.event.clear()
        w.abort_reason = ""
        return self._await_trial(w, timeout_s)


def _stamp(frame: Frame) -> float:
    """A TEL's robot time, -inf when it has none."""
    value = opt_num(frame, "t")
    return -math.inf if value is None else value
