"""The link thread of `SerialRobot`, and the handshake it shares with `connect()`.

One thread reads everything the OS holds, parses the frames and dispatches them: TEL is kept
as it came (decoded when asked for), ACK/ERR wake their requester, EVT updates the trials in
hand, the e-stop latch and the session. Between reads it sends the heartbeat the firmware's
watchdog needs, says HELLO again after a reboot, and reconnects with backoff when the link
is lost (docs/protocol.md sections 4-10)."""

from __future__ import annotations

import contextlib
import logging
import math
import random
from dataclasses import asdict, replace

import serial

from robota_gui.robot.interface import RobotError, RobotIdentity
from robota_gui.robot.link_requests import SETTLE_MAX_S, LinkRequests, err_words
from robota_gui.robot.link_state import Pending, host_now
from robota_gui.robot.port_io import (
    SOCKET_CHUNK,
    has_unread,
    has_unread_safe,
    is_uart,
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
)
from robota_gui.robot.trial_results import (
    REBOOTED_LAUNCHED,
    REBOOTED_MAYBE,
    TrialWait,
    int_field,
    opt_num,
    result_from_record,
)
from robota_gui.robot.wire import MAX_SEQ, Frame, FrameParser, encode

_log = logging.getLogger(__name__)
#: Waits between reconnect tries; the last one repeats until the robot is back.
_BACKOFF_S = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
#: HELLO is resent (identical bytes) this many times in all before "no reply": a retried HELLO
#: is answered from the robot's memory, so extra tries only help through a noisy line.
N_HELLO_TRIES = 6
#: ... and up to this many while damaged frames show a robot is there behind a noisy line: each
#: try is a fresh chance for the reply (about 230 bytes) to arrive whole. Only damaged frames
#: that begin like a Robota frame count: another device's `$`-led lines say nothing of a robot.
N_HELLO_TRIES_NOISY = 20
#: Section 6: on a UART the host asks for at most half of the line's frames (10 bits a byte,
#: about 80 bytes a telemetry frame).
_UART_TEL_BYTES = 160


def _new_nonce() -> str:
    return f"{random.getrandbits(32):08X}"


class LinkThread(LinkRequests):
    """The handshake and the link thread (see the module docstring)."""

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

    def _ask_latch(self) -> None:
        """STATE, unwaited: its `es` tells whether the e-stop is latched on a new link (the
        HELLO reply does not say, and a robot without telemetry sends no TEL)."""
        with contextlib.suppress(RobotError):
            self._send_nowait("STATE", {})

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
