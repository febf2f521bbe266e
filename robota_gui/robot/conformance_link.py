"""check-robot's side of the wire: the raw link it reads and writes itself, its limits, and
the report's shapes.

Part of `robota_gui.robot.conformance` (the checker): this module holds what every rule uses
to talk to the robot (`_Link`: frames out, frames in, keep-alive, reconnect), the timing
bounds of docs/protocol.md the rules check against, and the verdicts and figures they report.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import random
import re
import select
import statistics
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

from robota_gui.robot.wire import Frame, FrameParser, crc16_ccitt, encode

log = logging.getLogger(__name__)

#: Longest frame a 1.0 host accepts (docs/protocol.md section 2); the lead's wire.py has the
#: same constant, restated so this checker reads as a transcription of the document.
MAX_FRAME_BYTES_1_0 = 250
#: Robot reply bound (section 4).
REPLY_BOUND_MS = 20.0
#: A host gives up after this long of BUSY (section 10).
BUSY_GIVE_UP_S = 5.0
#: How far past its `retry` a command may still be BUSY before the line says so.
BUSY_RETRY_SLACK_MS = 500.0
#: Scripted strike onset tolerance on the robot clock (section 10).
STRIKE_TOLERANCE_MS = 1.0
HOST_NAME = "robota-check"
#: The version of docs/protocol.md this checker transcribes, sent in its HELLO.
CHECKER_PROTO = "1.2"
#: Commands sent between a trial and its repeated copy: well past the 64 replies a robot
#: remembers (section 4), so only the robot's memory of launch ids can refuse the copy.
N_COMMANDS_BEFORE_REPEAT = 110
#: The fields of a TRIAL_DONE a record must repeat with the same values (sections 4 and 5);
#: `why` too when the trial was aborted. Any other key is ignored (section 2).
RECORD_KEYS = ("out", "v", "dt", "t1", "t2", "tl", "ts")
#: Longest the checker stays silent while it waits, except where a rule is about silence:
#: section 8 has a host PING after at most 100 ms without sending, section 10 says 50 ms for
#: Robota Workbench; a slow line (a reply takes 300 ms at 9 600 baud with padding) must not
#: trip the robot's watchdog while the checker waits for that reply.
KEEPALIVE_S = 0.05
#: What a port raises when the link is gone: pyserial's SerialException is an OSError, a closed
#: port's file a ValueError, and tcdrain() on a pty whose other end closed a termios.error.
LINK_ERRORS: tuple[type[Exception], ...] = (OSError, ValueError)
with contextlib.suppress(ImportError):  # POSIX only
    import termios

    LINK_ERRORS += (termios.error,)
#: A host's reconnect backoff (section 10), and how long the checker tries before the rule
#: after a dropped link fails; once it has failed, later rules try once each.
RECONNECT_BACKOFF_S = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
RECONNECT_BUDGET_S = 5.0
#: Bytes asked of the OS per read: a pty hands out at most 4 kB a read, a socket all it holds.
READ_CHUNK_BYTES = 1 << 16
#: Most bytes one drain reads before it parses them (a robot cannot flood faster than this is
#: read, but the checker must not hold an unbounded backlog in memory either).
MAX_DRAIN_BYTES = 4 << 20


class Verdict(StrEnum):
    PASS = "PASS"
    FAIL = "FAIL"
    SKIP = "SKIP"  # the rule is about a capability the robot says it lacks


@dataclass(frozen=True)
class CheckResult:
    """One rule of docs/protocol.md and how the robot did on it."""

    verdict: Verdict
    section: str
    rule: str
    detail: str = ""
    key: str = ""  # short name, for `check-robot --only KEY`

    def line(self) -> str:
        text = f"{self.verdict.value}  section {self.section:<3} {self.rule}"
        return f"{text}: {self.detail}" if self.detail else text


@dataclass(frozen=True)
class LatencyFigures:
    """Reply latency seen by the host: last byte written to the reply's last byte read."""

    n_replies: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    telemetry_hz: int


@dataclass(frozen=True)
class TelemetryFigures:
    requested_hz: int
    applied_hz: int
    n_samples: int
    robot_clock_hz: float
    arrival_hz: float


@dataclass(frozen=True)
class ConformanceReport:
    results: tuple[CheckResult, ...]
    latency: LatencyFigures | None
    telemetry: TelemetryFigures | None
    duration_s: float

    @property
    def n_failed(self) -> int:
        return sum(r.verdict is Verdict.FAIL for r in self.results)

    @property
    def is_conforming(self) -> bool:
        return self.n_failed == 0

    def failed_rules(self) -> list[str]:
        return [r.rule for r in self.results if r.verdict is Verdict.FAIL]

    def lines(self) -> list[str]:
        out = [r.line() for r in self.results]
        n_skipped = sum(r.verdict is Verdict.SKIP for r in self.results)
        if self.latency is not None:
            lat = self.latency
            out.append(
                f"reply latency: p50 {lat.p50_ms:.2f} ms, p99 {lat.p99_ms:.2f} ms, "
                f"max {lat.max_ms:.2f} ms over {lat.n_replies} PINGs "
                f"(telemetry at {lat.telemetry_hz} Hz)"
            )
        if self.telemetry is not None:
            tel = self.telemetry
            out.append(
                f"telemetry: asked {tel.requested_hz} Hz, applied {tel.applied_hz} Hz, "
                f"{tel.n_samples} samples at {tel.robot_clock_hz:.1f} Hz on the robot clock, "
                f"{tel.arrival_hz:.1f} Hz on arrival"
            )
        n = len(self.results) - n_skipped
        out.append(
            f"{n - self.n_failed} of {n} rules pass ({self.duration_s:.1f} s)"
            + ("" if self.is_conforming else f"; {self.n_failed} FAIL")
            + (f"; {n_skipped} skipped (capability not offered)" if n_skipped else "")
        )
        return out


class SerialPort(Protocol):
    """What the checker needs of a pyserial port (`serial.serial_for_url(url, timeout=...)`)."""

    timeout: float | None

    def write(self, data: bytes) -> int | None: ...
    def flush(self) -> None: ...
    def read(self, size: int = 1) -> bytes: ...
    def open(self) -> None: ...
    def close(self) -> None: ...


class CheckFailed(Exception):
    """A rule the robot broke; the message says how, in words."""


_RECONNECT_ERRORS: tuple[type[Exception], ...] = (CheckFailed, *LINK_ERRORS)


class NotApplicable(Exception):
    """The rule is about an optional capability the robot does not list in `caps`."""


@dataclass(frozen=True)
class Received:
    frame: Frame
    t_s: float  # host monotonic time its last byte was read


def _frame_len(frame: Frame) -> int:
    """Bytes of the frame on the wire: `$`, body, `*`, 4 hex digits, `\\n`."""
    body = " ".join([str(frame.seq), frame.verb, *(f"{k}={v}" for k, v in frame.fields)])
    return len(body) + 7


def _with_check(body: bytes, check: bytes | None = None) -> bytes:
    crc = f"{crc16_ccitt(body):04X}".encode() if check is None else check
    return b"$" + body + b"*" + crc + b"\n"


def _num(frame: Frame, key: str) -> float:
    text = frame.get(key)
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise CheckFailed(
            f"{frame.verb} {frame.get('cmd') or frame.get('ev') or ''} has no "
            f"number in '{key}' ({text!r})"
        )
    return value


_CHECK_ON_WIRE = re.compile(rb"\*([0-9A-Fa-f]{4})\r?\n")


class _Link:
    """The checker's end of the port: raw writes, and every frame read, stamped on arrival.

    It reads everything the OS holds in one go and feeds the parser whole chunks: a robot that
    pads its frames or floods telemetry is read far faster than any line carries it, so a reply
    never waits behind the checker's own backlog (section 4: a late host is not a silent robot).
    """

    def __init__(self, port: SerialPort, reply_timeout_s: float, rng: random.Random) -> None:
        self.port = port
        self.reply_timeout_s = reply_timeout_s
        self.parser = FrameParser()
        self.log: list[Received] = []
        self._seq = rng.randrange(1, 60000)
        # The parser drops a frame whose check is in lower-case hex like any bad frame; these
        # are counted apart so that the report can name the fault. A check whose four digits
        # happen to have no letter reads the same in either case, so only the count over the
        # whole run tells such a robot apart, never one reply.
        self.n_lower_case_checks = 0
        self._tail = b""  # the last bytes read, so a check split across reads is still seen
        self.n_reads = 0  # reads that returned bytes (a benchmark and a test look at it)
        self.last_write_s = -math.inf
        # The seqs of the keep-alive PINGs: their replies are no rule's business.
        self._keepalive_seqs: set[int] = set()
        self._latencies_s: deque[float] = deque(maxlen=16)
        self.reconnects: list[int] = []  # log length at each reopening
        self._fileno: int | None = None
        self._use_port()

    def _use_port(self) -> None:
        """Non-blocking reads from now on; waits go through select() on the port's descriptor
        where it has one (a pty, a UART, a socket), else through a one-byte timed read."""
        self.port.timeout = 0
        try:
            self._fileno = int(self.port.fileno())  # type: ignore[attr-defined]
        except (AttributeError, OSError, ValueError, TypeError):
            self._fileno = None

    def reopen(self, budget_s: float) -> None:
        """Close the port and open it again (the same device or URL), backing off between
        tries for up to `budget_s`; raises the last OSError when it stays closed."""
        with contextlib.suppress(*LINK_ERRORS):
            self.port.close()
        end = time.monotonic() + budget_s
        delays = itertools.chain(RECONNECT_BACKOFF_S, itertools.repeat(RECONNECT_BACKOFF_S[-1]))
        for delay in delays:
            try:
                self.port.open()
                break
            except LINK_ERRORS:
                if time.monotonic() + delay > end:
                    raise
                time.sleep(delay)
        self._use_port()
        self.parser.reset()
        self._tail = b""
        self.reconnects.append(len(self.log))

    def next_seq(self) -> int:
        self._seq = self._seq % 65535 + 1
        self._keepalive_seqs.discard(self._seq)  # the counter wrapped: a command's seq now
        return self._seq

    def write(self, data: bytes) -> float:
        self.port.write(data)
        self.port.flush()
        self.last_write_s = time.monotonic()
        return self.last_write_s

    def keep_alive(self) -> None:
        seq = self.next_seq()
        self._keepalive_seqs.add(seq)
        self.write(encode(seq, "PING"))

    def is_keepalive_reply(self, frame: Frame) -> bool:
        return frame.verb in ("ACK", "ERR") and frame.seq in self._keepalive_seqs

    @property
    def round_trip_s(self) -> float:
        """The link's usual reply time (median of the last replies): what a slow line or a
        far robot adds to every wait for something the robot sends."""
        return statistics.median(self._latencies_s) if self._latencies_s else 0.0

    def take_waiting(self) -> bool:
        """Read and parse everything the OS holds now, without waiting; True if it read any."""
        chunks = []
        n = 0
        while n < MAX_DRAIN_BYTES:
            data = self.port.read(READ_CHUNK_BYTES)
            if not data:
                break
            chunks.append(data)
            n += len(data)
        if not chunks:
            return False
        self.n_reads += len(chunks)
        self._handle(chunks[0] if len(chunks) == 1 else b"".join(chunks))
        return True

    def _handle(self, data: bytes) -> None:
        t = time.monotonic()
        self._count_lower_case_checks(data)
        self.log += [Received(f, t) for f in self.parser.feed(data)]

    def _wait_readable(self, until_s: float) -> None:
        """Block until bytes arrive or `until_s`, whichever is first (reads nothing itself
        when the port has a descriptor)."""
        left = max(until_s - time.monotonic(), 0.0)
        if self._fileno is not None:
            with contextlib.suppress(OSError, ValueError):  # a closed port: the read says so
                select.select([self._fileno], [], [], left)
            return
        self.port.timeout = left
        try:
            data = self.port.read(1)
        finally:
            self.port.timeout = 0
        if data:
            self._handle(data)

    def pump(self, until_s: float, *, is_done_on_data: bool = False) -> None:
        """Read what arrives until `until_s` (at least one read), or only until the first
        bytes arrive with `is_done_on_data` (so a reply is seen as soon as it comes)."""
        while True:
            got = self.take_waiting()
            if (got and is_done_on_data) or time.monotonic() >= until_s:
                return
            self._wait_readable(until_s)

    def _count_lower_case_checks(self, data: bytes) -> None:
        text = self._tail + data
        self.n_lower_case_checks += sum(
            1 for m in _CHECK_ON_WIRE.finditer(text) if m.group(1) != m.group(1).upper()
        )
        # Keep less than one whole check, so that no check is counted twice.
        self._tail = text[-6:] if not text.endswith(b"\n") else b""

    def wait_for(
        self,
        predicate: Callable[[Frame], bool],
        timeout_s: float,
        start: int,
        *,
        keep_alive: bool = True,
    ) -> Received | None:
        """The first frame from log index `start` on that matches, reading up to `timeout_s`,
        with a PING whenever the checker has sent nothing for KEEPALIVE_S (`keep_alive`).

        A late host is not a silent robot (section 4): before it gives up, it reads and
        parses everything the OS already holds, so a reply that came in while the checker was
        held up (a busy machine, a slow parse) is found, never called missing."""
        end = time.monotonic() + timeout_s
        i = start
        is_last_look = False
        while True:
            while i < len(self.log):
                if predicate(self.log[i].frame):
                    return self.log[i]
                i += 1
            if is_last_look:
                return None
            now = time.monotonic()
            if now >= end:
                self.take_waiting()
                is_last_look = True
                continue
            wake = end
            if keep_alive:
                if now - self.last_write_s >= KEEPALIVE_S:
                    self.keep_alive()
                wake = min(end, self.last_write_s + KEEPALIVE_S)
            self.pump(wake, is_done_on_data=True)

    def since(self, start: int, stop: int | None = None) -> list[Frame]:
        """The frames from log index `start`, without the replies to keep-alive PINGs."""
        return [r.frame for r in self.log[start:stop] if not self.is_keepalive_reply(r.frame)]

    def send(
        self, verb: str, fields: Mapping[str, object] | None = None, *, seq: int | None = None
    ) -> tuple[Frame | None, int, float]:
        """Send a command; return (its reply or None, log index at sending, latency s)."""
        seq = self.next_seq() if seq is None else seq
        return self.send_raw(encode(seq, verb, fields), seq)

    def send_raw(
        self, data: bytes, seq: int, timeout_s: float | None = None
    ) -> tuple[Frame | None, int, float]:
        # What already came is not caused by this command: read it first, so that the frames
        # from `start` on are the robot's answer to this one.
        self.take_waiting()
        start = len(self.log)
        t_sent = self.write(data)
        got = self.wait_for(
            lambda f: f.verb in ("ACK", "ERR") and f.seq == seq,
            self.reply_timeout_s if timeout_s is None else timeout_s,
            start,
        )
        if got is None:
            return None, start, math.inf
        self._latencies_s.append(got.t_s - t_sent)
        return got.frame, start, got.t_s - t_sent

    def exchange(
        self,
        verb: str,
        fields: Mapping[str, object] | None = None,
        *,
        what: str | None = None,
        data: bytes | None = None,
        seq: int | None = None,
    ) -> tuple[Frame, list[Frame]]:
        """Send a command and wait for its reply, matched by seq. Return the reply and the
        robot's frames from the sending up to it, without the replies to other commands (a
        late one, a keep-alive PING's): what the robot sent for this command and meanwhile.
        No reply is CheckFailed in those words, whatever the rule was about."""
        if data is None:
            seq = self.next_seq() if seq is None else seq
            data = encode(seq, verb, fields)
        elif seq is None:
            raise ValueError("raw bytes need their seq")
        reply, start, _ = self.send_raw(data, seq)
        if reply is None:
            raise CheckFailed(self.no_reply(what or verb))
        frames = []
        for r in self.log[start:]:
            f = r.frame
            if f.verb not in ("ACK", "ERR") or f is reply:
                frames.append(f)
            if f is reply:
                break
        return reply, frames

    def no_reply(self, what: str) -> str:
        return (
            f"no reply to {what} within {self.reply_timeout_s:.2f} s "
            "(section 4: every valid command is answered, within 20 ms)"
        )

    def request(
        self, verb: str, fields: Mapping[str, object] | None = None, *, seq: int | None = None
    ) -> Frame:
        return self.exchange(verb, fields, seq=seq)[0]

    def listen(self, duration_s: float) -> list[Frame]:
        """Wait `duration_s`, keeping the robot's watchdog fed; return what the robot sent."""
        start = len(self.log)
        self.wait_for(lambda _: False, duration_s, start)
        return self.since(start)

    def quiet(self, duration_s: float) -> list[Frame]:
        """Say nothing for `duration_s` (the watchdog rules); return what the robot sent."""
        start = len(self.log)
        self.pump(time.monotonic() + duration_s)
        return self.since(start)
