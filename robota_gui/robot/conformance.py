"""`robota-gui check-robot`: checks a robot against docs/protocol.md over a raw pyserial port.

Pure checking logic: it writes raw (and deliberately broken) bytes and reads frames itself,
never through `SerialRobot`, whose retries and reconnects would hide a robot's faults.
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
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

from robota_gui.robot.wire import MAX_FRAME_BYTES, Frame, FrameParser, crc16_ccitt, encode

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


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


def _expect_ack(reply: Frame, verb: str) -> Frame:
    if reply.verb != "ACK" or reply.get("cmd") != verb:
        raise CheckFailed(
            f"{verb} got {reply.verb} cmd={reply.get('cmd')} code={reply.get('code')}"
        )
    return reply


def _expect_err(reply: Frame, verb: str, code: str) -> None:
    if reply.verb != "ERR" or reply.get("code") != code:
        got = reply.get("code") if reply.verb == "ERR" else "ACK"
        raise CheckFailed(f"{verb} answered {got}, expected ERR code={code}")
    if reply.get("cmd") != verb:
        raise CheckFailed(f"ERR code={code} names cmd={reply.get('cmd')}, not {verb}")


def _events(frames: list[Frame], name: str | None = None) -> list[Frame]:
    return [f for f in frames if f.verb == "EVT" and (name is None or f.get("ev") == name)]


def _launched(frames: list[Frame], trial_id: int | object) -> list[Frame]:
    return [f for f in _events(frames, "LAUNCHED") if f.get("id") == str(trial_id)]


def _kinds(frames: list[Frame]) -> list[str]:
    return [f.get("ev") or f.verb for f in frames if f.verb in ("ACK", "ERR", "EVT", "TEL")]


@dataclass
class _Robot:
    """What the handshake said, with the defaults of Robota 1 until it has said it."""

    sid: str = "0"
    proto: tuple[int, int] = (1, 0)
    caps: frozenset[str] = frozenset()
    wdog_ms: float = 250.0
    telmax_hz: int = 1000
    v_range: tuple[float, float] = (0.0, 1.0)
    t1_range: tuple[float, float] = (-105.0, 21.27)
    t2_range: tuple[float, float] = (-105.0, 21.27)
    dtmax_ms: float = 2000.0
    next_trial_id: int = 1  # the checker starts it at a random value (section 4)

    def trial_id(self) -> int:
        self.next_trial_id += 1
        return self.next_trial_id


def _range(frame: Frame, key: str) -> tuple[float, float]:
    lo, sep, hi = (frame.get(key) or "").partition(":")
    try:
        low, high = float(lo), float(hi)
    except ValueError:
        low = high = math.nan
    if not sep or not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise CheckFailed(f"HELLO ACK range {key}={frame.get(key)!r} is not min:max")
    return low, high


_Check = Callable[["Checker"], None]
_CHECKS: list[tuple[str, str, _Check]] = []
#: Runs first even when only some rules are asked for: the others need its session.
HANDSHAKE_KEY = "handshake"


def _key(fn: _Check) -> str:
    return fn.__name__.lstrip("_")


def _rule(section: str, rule: str) -> Callable[[_Check], _Check]:
    def register(fn: _Check) -> _Check:
        _CHECKS.append((section, rule, fn))
        return fn

    return register


class Checker:
    """Runs every rule in turn against one robot; a failing rule never stops the run."""

    def __init__(
        self,
        port: SerialPort,
        *,
        reply_timeout_s: float = 0.5,
        seed: int | None = None,
        telemetry_hz: int = 50,
        n_latency_pings: int = 60,
        line_baud: int | None = None,
    ) -> None:
        """`line_baud`: the speed of a real UART (None for a pty, a socket or USB CDC), which
        bounds the telemetry asked for and is the reply's own time on the line."""
        self.rng = random.Random(seed)
        self.line_baud = line_baud
        self.link = _Link(port, reply_timeout_s, self.rng)
        self.robot = _Robot(next_trial_id=self.rng.randrange(1, 10**8))
        self.telemetry_hz = telemetry_hz
        self.n_latency_pings = n_latency_pings
        self.latency: LatencyFigures | None = None
        self.telemetry: TelemetryFigures | None = None
        self.has_identity = False
        self._dropped: str | None = None  # why the link dropped, until it is reopened
        self.link_drops: list[str] = []
        self._reconnect_budget_s = RECONNECT_BUDGET_S
        # What a passing rule saw that the document leaves to the robot: said, not failed.
        self._remarks: list[str] = []

    def run(
        self,
        progress: Callable[[CheckResult], None] | None = None,
        only: Collection[str] | None = None,
    ) -> ConformanceReport:
        """Every rule in turn (or the handshake and the rules whose keys are in `only`)."""
        if only is not None:
            unknown = set(only) - set(rule_keys())
            if unknown:
                raise ValueError(
                    f"unknown rule {', '.join(sorted(unknown))}; known: {', '.join(rule_keys())}"
                )
        t0 = time.monotonic()
        results = []
        for section, rule, fn in _CHECKS:
            key = _key(fn)
            if only is not None and key not in only and key != HANDSHAKE_KEY:
                continue
            result = self._run_rule(section, rule, fn, key)
            results.append(result)
            if progress is not None:
                progress(result)
        return ConformanceReport(
            tuple(results), self.latency, self.telemetry, time.monotonic() - t0
        )

    def _run_rule(self, section: str, rule: str, fn: _Check, key: str) -> CheckResult:
        """One rule, after reconnecting if the link dropped before it; then settle."""
        note = ""
        if self._dropped is not None:
            try:
                self._reconnect()
            except _RECONNECT_ERRORS as exc:
                why = f"the link dropped ({self._dropped}) and could not be reopened: {exc}"
                return CheckResult(Verdict.FAIL, section, rule, why, key=key)
            note = f"the link dropped ({self._dropped}); reopened it and said HELLO again"
            self._dropped = None
        n_frames_before = len(self.link.log)
        self._remarks = []
        try:
            fn(self)
            detail = _join(note, *self._remarks)
            result = CheckResult(Verdict.PASS, section, rule, detail, key=key)
        except CheckFailed as exc:
            result = CheckResult(Verdict.FAIL, section, rule, _join(note, str(exc)), key=key)
        except NotApplicable as exc:
            result = CheckResult(Verdict.SKIP, section, rule, _join(note, str(exc)), key=key)
        except LINK_ERRORS as exc:
            self._link_dropped(rule, exc)
            why = f"the link dropped: {exc}; the rule could not be checked"
            result = CheckResult(Verdict.FAIL, section, rule, _join(note, why), key=key)
        if self._dropped is None and len(self.link.log) > n_frames_before:
            self._settle()  # a robot that said nothing needs no settling
        return result

    def _link_dropped(self, where: str, exc: BaseException) -> None:
        log.warning("the link dropped during %r: %r", where, exc)
        self._dropped = str(exc) or type(exc).__name__
        self.link_drops.append(self._dropped)

    def _reconnect(self) -> None:
        """Open the port again (backing off as section 10 has a host do) and open a session:
        the rules after a dropped link are checked, not failed with a broken pipe."""
        budget_s, self._reconnect_budget_s = self._reconnect_budget_s, 0.0
        self.link.reopen(budget_s)
        self.hello()
        self._reconnect_budget_s = RECONNECT_BUDGET_S  # it came back: allow it again

    # ----- helpers shared by the rules

    def _settle(self) -> None:
        """Between rules: telemetry off, e-stop released. A ball may still be in flight: the
        rules that need a free robot wait for it themselves (`wait_until_free`)."""
        try:
            if self.has("telemetry"):
                self.link.request("TELEM", {"hz": 0})
            self.link.request("RESET")
        except CheckFailed:
            pass
        except LINK_ERRORS as exc:
            self._link_dropped("settling", exc)

    def hello(self, proto: str = CHECKER_PROTO, nonce: str | None = None) -> Frame:
        nonce = nonce or f"{self.rng.getrandbits(32):08X}"
        ack = _expect_ack(
            self.link.request("HELLO", {"proto": proto, "host": HOST_NAME, "nonce": nonce}),
            "HELLO",
        )
        self.robot.sid = ack.get("sid") or "0"
        return ack

    def wait_until_free(self, timeout_s: float = 5.0) -> None:
        """Poll STATE until no ball is in flight and both arms are still."""
        end = time.monotonic() + timeout_s
        while True:
            state = self.link.request("STATE")
            if (
                state.get("tr") == "0"
                and state.get("la") == "idle"
                and (state.get("sa") != "striking")
            ):
                return
            if time.monotonic() >= end:
                raise CheckFailed(f"the robot stayed busy for {timeout_s:.0f} s")
            self.link.listen(0.02)

    def keep_alive_for(self, duration_s: float) -> list[Frame]:
        """Wait while sending PING as a host does (section 8)."""
        return self.link.listen(duration_s)

    def launch_fields(self, v: float | None = None, **extra: object) -> dict[str, object]:
        lo, hi = self.robot.v_range
        speed = v if v is not None else round(lo + 0.9 * (hi - lo), 3)
        return {"v": speed, "sid": self.robot.sid, **extra}

    def trial_fields(self, dt_ms: float = 300.0) -> dict[str, object]:
        (a1, b1), (a2, b2) = self.robot.t1_range, self.robot.t2_range
        return {
            "id": self.robot.trial_id(),
            **self.launch_fields(),
            "dt": min(dt_ms, self.robot.dtmax_ms),
            "t1": round((a1 + b1) / 2, 3),
            "t2": round(b2 - 0.1 * (b2 - a2), 3),
        }

    def telemetry_rate(self, wanted_hz: int) -> int:
        """What to ask for: at most `telmax`, and on a UART at most half the line (section 6:
        `baud / 10 / 160` samples a second)."""
        hz = min(wanted_hz, self.robot.telmax_hz)
        return min(hz, max(self.line_baud // 1600, 1)) if self.line_baud else hz

    def line_time_s(self, frame: Frame) -> float:
        """How long `frame` takes on the line itself (10 bits a byte on a UART, else 0)."""
        return _frame_len(frame) * 10.0 / self.line_baud if self.line_baud else 0.0

    def remark(self, text: str) -> None:
        """Note something on the rule's line without failing it (a verdict blames the robot
        only for what the document says it must do)."""
        self._remarks.append(text)

    def wait_for_launched(self, trial_id: int | object, start: int) -> Received | None:
        """EVT LAUNCHED of `trial_id` from log index `start` on, waiting a reply's time."""
        return self.link.wait_for(
            lambda f: bool(_launched([f], trial_id)),
            self.link.reply_timeout_s + self.link.round_trip_s,
            start,
        )

    def has(self, cap: str) -> bool:
        return cap in self.robot.caps

    def require(self, cap: str) -> None:
        """Skip a rule about an optional capability the robot says it does not have."""
        if not self.has_identity:
            raise CheckFailed("the robot never completed a handshake")
        if not self.has(cap):
            raise NotApplicable(f"no '{cap}' in caps")


# ----- the rules, in the order they run (each names its section of docs/protocol.md)


_HELLO_KEYS: tuple[str, ...] = (
    *("sid", "model", "serial", "fw", "proto", "v", "t1", "t2", "dtmax", "caps"),
    *("wdog", "telmax", "t"),
)


@_rule("7", "HELLO is answered with the identity")
def _handshake(c: Checker) -> None:
    ack = c.hello()
    missing = [k for k in _HELLO_KEYS if k not in ack.as_dict()]
    if missing:
        raise CheckFailed(f"HELLO ACK lacks {', '.join(missing)}")
    if ack.get("model") != "Robota":
        raise CheckFailed(f"model={ack.get('model')}, must be Robota")
    if (ack.get("proto") or "").partition(".")[0] != "1":
        raise CheckFailed(f"proto={ack.get('proto')} is not a 1.x version")
    r = c.robot
    major, _, minor = (ack.get("proto") or "").partition(".")
    r.proto = (int(major), int(minor)) if major.isdigit() and minor.isdigit() else (1, 0)
    r.caps = frozenset(x for x in (ack.get("caps") or "").split(",") if x and x != "-")
    r.v_range, r.t1_range, r.t2_range = (_range(ack, k) for k in ("v", "t1", "t2"))
    r.dtmax_ms = _num(ack, "dtmax")
    r.wdog_ms = _num(ack, "wdog")
    r.telmax_hz = int(_num(ack, "telmax"))
    if not 1 <= int(_num(ack, "sid")) <= 65535:
        raise CheckFailed(f"sid={ack.get('sid')} is outside 1..65535")
    c.has_identity = True


@_rule("4", "a retried HELLO (same seq and body) is answered from memory")
def _hello_retry(c: Checker) -> None:
    seq = c.link.next_seq()
    data = encode(seq, "HELLO", {"proto": CHECKER_PROTO, "host": HOST_NAME, "nonce": "C0FFEE01"})
    first, _, _ = c.link.send_raw(data, seq)
    c.link.listen(0.005)  # a robot that re-executes would answer with a later `t`
    again, _, _ = c.link.send_raw(data, seq)
    if first is None or again is None:
        raise CheckFailed("no reply to HELLO")
    _expect_ack(first, "HELLO")
    if again != first:
        raise CheckFailed(
            f"the retry was executed again (sid {first.get('sid')} -> {again.get('sid')}, "
            f"t {first.get('t')} -> {again.get('t')})"
        )
    c.robot.sid = first.get("sid") or "0"


@_rule("4", "a new HELLO clears the reply memory and turns telemetry off")
def _memory_across_hello(c: Checker) -> None:
    c.hello()
    seq = c.link.next_seq()
    ping = encode(seq, "PING")
    first, _, _ = c.link.send_raw(ping, seq)
    c.link.listen(0.005)
    retry, _, _ = c.link.send_raw(ping, seq)
    if first is None or retry is None:
        raise CheckFailed("no reply to PING")
    if retry != first:
        raise CheckFailed("a retried PING (same seq) was executed again, not answered from memory")
    if c.has("telemetry"):
        c.link.request("TELEM", {"hz": c.telemetry_rate(20)})
    old_sid = c.robot.sid
    ack = c.hello()
    if ack.get("sid") == old_sid:
        raise CheckFailed(f"the new session kept sid {old_sid}")
    c.link.listen(0.005)
    after, _, _ = c.link.send_raw(ping, seq)
    if after is None:
        raise CheckFailed("no reply to PING after HELLO")
    if after == first:
        raise CheckFailed("after a new HELLO, an old PING's reply came back from memory")
    if c.has("telemetry"):
        tel = [f for f in c.link.listen(0.25) if f.verb == "TEL"]
        if tel:
            raise CheckFailed(f"{len(tel)} TEL frames in 0.25 s after a new HELLO (rate not reset)")


@_rule("2", "a frame ending in \\r\\n is accepted")
def _crlf(c: Checker) -> None:
    seq = c.link.next_seq()
    reply, _, _ = c.link.send_raw(encode(seq, "PING")[:-1] + b"\r\n", seq)
    if reply is None:
        raise CheckFailed("no reply to a PING ending in \\r\\n")


def _refused_silently(c: Checker, data: bytes, seq: int, what: str) -> None:
    # A reply is due within 20 ms (section 4): a few times that is long enough to be sure.
    reply, start, _ = c.link.send_raw(data, seq, timeout_s=min(c.link.reply_timeout_s, 0.15))
    follow = c.link.next_seq()
    if reply is None and c.link.send_raw(encode(follow, "PING"), follow)[0] is None:
        raise CheckFailed(f"after {what}, a good PING got no reply")
    # A late answer to the bad frame, come in while waiting for the PING's, counts too.
    answers = [f for f in c.link.since(start) if f.seq == seq and f.verb in ("ACK", "ERR")]
    if answers:
        raise CheckFailed(f"{what} was answered ({answers[0].verb} cmd={answers[0].get('cmd')})")


@_rule("2", "a frame with a bad check gets no reply")
def _bad_check(c: Checker) -> None:
    seq = c.link.next_seq()
    body = f"{seq} PING".encode()
    wrong = f"{crc16_ccitt(body) ^ 0x0101:04X}".encode()
    _refused_silently(c, _with_check(body, wrong), seq, "a PING with a wrong check")


@_rule("2", "a check in lower-case hex gets no reply")
def _lower_case_hex(c: Checker) -> None:
    # A body whose check has a letter in it: lower-casing must change the text.
    while True:
        seq = c.link.next_seq()
        body = f"{seq} PING".encode()
        check = f"{crc16_ccitt(body):04X}"
        if any(ch in "ABCDEF" for ch in check):
            break
    data = _with_check(body, check.lower().encode())
    _refused_silently(c, data, seq, f"a PING with check {check.lower()}")


def _padded_ping(seq: int, n_bytes: int) -> bytes:
    """A valid PING of exactly `n_bytes` (unknown keys pad it; receivers ignore them)."""
    head = f"{seq} PING"
    pads: list[str] = []
    remaining = n_bytes - 7 - len(head)  # `$`, `*`, the check and `\n` take 7
    while remaining > 0:
        key = f"x{len(pads)}"
        overhead = len(key) + 2  # the space before it and the `=`
        if remaining - overhead <= 64:
            value_len = remaining - overhead
        else:  # leave enough for one more field rather than a stub too short to hold one
            value_len = min(64, remaining - overhead - 8)
        pads.append(f"{key}={'p' * value_len}")
        remaining -= overhead + value_len
    return _with_check(" ".join([head, *pads]).encode())


@_rule("2", "a valid 512-byte frame is accepted")
def _frame_at_limit(c: Checker) -> None:
    seq = c.link.next_seq()
    if c.link.send_raw(_padded_ping(seq, MAX_FRAME_BYTES), seq)[0] is None:
        raise CheckFailed(f"no reply to a valid {MAX_FRAME_BYTES}-byte PING")


@_rule("2", "a frame over 512 bytes gets no reply")
def _frame_over_limit(c: Checker) -> None:
    seq = c.link.next_seq()
    data = _padded_ping(seq, MAX_FRAME_BYTES + 40)
    _refused_silently(c, data, seq, f"a {len(data)}-byte PING")


@_rule("2", "the robot resynchronises after noise and a cut frame")
def _resync(c: Checker) -> None:
    noise = bytes(c.rng.randrange(256) for _ in range(200)).replace(b"$", b"#")
    seq = c.link.next_seq()
    cut = f"${c.link.next_seq()} SET t1=0.0".encode()  # a frame cut off by the next `$`
    reply, _, _ = c.link.send_raw(noise + b"\n" + cut + encode(seq, "PING"), seq)
    if reply is None:
        raise CheckFailed("no reply to a PING after noise and a cut frame")
    seq = c.link.next_seq()
    start = len(c.link.log)
    for byte in encode(seq, "PING"):  # one byte at a time, as a slow UART delivers it
        c.link.write(bytes([byte]))
    if c.link.wait_for(lambda f: f.seq == seq and f.verb == "ACK", 0.5, start) is None:
        raise CheckFailed("no reply to a PING sent one byte at a time")


@_rule("5", "PING, STATE, HOME, SET, STOP acknowledge with their fields")
def _basic_commands(c: Checker) -> None:
    _num(_expect_ack(c.link.request("PING"), "PING"), "t")
    state = _expect_ack(c.link.request("STATE"), "STATE")
    for key in ("t", "t1", "t2"):
        _num(state, key)
    if state.get("la") not in ("idle", "launching", "returning"):
        raise CheckFailed(f"STATE la={state.get('la')}")
    if state.get("sa") not in ("idle", "tracking", "striking", "stopped"):
        raise CheckFailed(f"STATE sa={state.get('sa')}")
    if state.get("es") not in ("0", "1") or state.get("tr") not in ("0", "1"):
        raise CheckFailed(f"STATE es={state.get('es')} tr={state.get('tr')}")
    home = _expect_ack(c.link.request("HOME"), "HOME")
    if (_num(home, "t1"), _num(home, "t2")) != (0.0, 0.0):
        raise CheckFailed(f"HOME ACK t1={home.get('t1')} t2={home.get('t2')}, not the target 0 0")
    t1 = round(c.robot.t1_range[0] / 4, 3)
    sset = _expect_ack(c.link.request("SET", {"t1": t1, "t2": 0.0}), "SET")
    if abs(_num(sset, "t1") - t1) > 1e-3:
        raise CheckFailed(f"SET ACK t1={sset.get('t1')}, sent {t1}")
    stop = _expect_ack(c.link.request("STOP"), "STOP")
    for key in ("t1", "t2"):
        _num(stop, key)  # where it stopped


@_rule("6", "STRIKE: EVT STRIKE_STARTED, then the ACK with t1 t2 t")
def _strike(c: Checker) -> None:
    reply, frames = c.link.exchange("STRIKE", {"t1": 0.0, "t2": 0.0})
    _expect_ack(reply, "STRIKE")
    _num(reply, "t")
    order = [k for k in _kinds(frames) if k != "TEL"]
    if order != ["STRIKE_STARTED", "ACK"]:
        raise CheckFailed(f"frames for STRIKE: {order[:3]}")


@_rule("5", "UNKNOWN_CMD for an unknown verb, UNSUPPORTED for a missing capability")
def _unknown_and_unsupported(c: Checker) -> None:
    c.wait_until_free()  # MAINT waits for a ball in flight
    _expect_err(c.link.request("FLY"), "FLY", "UNKNOWN_CMD")
    for verb, cap, fields in (
        ("MAINT", "maintenance", None),
        ("TELEM", "telemetry", {"hz": 0}),
    ):
        reply = c.link.request(verb, fields)
        if c.has(cap):
            _expect_ack(reply, verb)
        else:
            _expect_err(reply, verb, "UNSUPPORTED")
    if not c.has("trial"):
        _expect_err(c.link.request("TRIAL", c.trial_fields()), "TRIAL", "UNSUPPORTED")


@_rule("9", "RANGE, BAD_ARG and NO_SESSION refusals, in the order of section 5")
def _refusals(c: Checker) -> None:
    hi = c.robot.t1_range[1]
    _expect_err(c.link.request("SET", {"t1": hi + 50.0, "t2": 0.0}), "SET", "RANGE")
    _expect_err(c.link.request("SET", {"t1": "abc", "t2": 0.0}), "SET", "BAD_ARG")
    _expect_err(c.link.request("SET", {"t1": "1e1", "t2": 0.0}), "SET", "BAD_ARG")
    _expect_err(c.link.request("LAUNCH", {"sid": c.robot.sid}), "LAUNCH", "BAD_ARG")
    v_hi = c.robot.v_range[1]
    _expect_err(c.link.request("LAUNCH", c.launch_fields(v_hi + 1.0)), "LAUNCH", "RANGE")
    wrong_sid = int(c.robot.sid) % 65535 + 1
    reply = c.link.request("LAUNCH", {"v": "abc", "sid": wrong_sid})
    _expect_err(reply, "LAUNCH", "NO_SESSION")  # NO_SESSION is checked before BAD_ARG


@_rule("5", "RESULT: UNKNOWN_TRIAL for an unknown id, BAD_ARG for id=0")
def _result_refusals(c: Checker) -> None:
    unknown = c.robot.trial_id() + 500_000_000
    reply = c.link.request("RESULT", {"id": unknown})
    _expect_err(reply, "RESULT", "UNKNOWN_TRIAL")
    if reply.get("id") != str(unknown):
        raise CheckFailed(f"UNKNOWN_TRIAL carries id={reply.get('id')}, not {unknown}")
    _expect_err(c.link.request("RESULT", {"id": 0}), "RESULT", "BAD_ARG")


@_rule("4", "a retried LAUNCH is answered again and launches one ball")
def _launch_retry(c: Checker) -> None:
    c.wait_until_free()
    seq = c.link.next_seq()
    trial_id = c.robot.trial_id()
    data = encode(seq, "LAUNCH", c.launch_fields(id=trial_id))
    first, start, _ = c.link.send_raw(data, seq)
    if first is None:
        raise CheckFailed(c.link.no_reply("LAUNCH"))
    _expect_ack(first, "LAUNCH")
    again, _, _ = c.link.send_raw(data, seq)
    if again is None:
        raise CheckFailed(c.link.no_reply("LAUNCH sent again (the same seq and body)"))
    if again != first:
        raise CheckFailed(f"the retry got {again}, not the first reply again")
    # EVT LAUNCHED may come before or after the ACK (section 6: a host accepts either order).
    if c.wait_for_launched(trial_id, start) is None:
        raise CheckFailed(f"no EVT LAUNCHED id={trial_id} for an acknowledged LAUNCH")
    c.link.listen(0.05 + c.link.round_trip_s)  # time for a second one to show
    n = len(_launched(c.link.since(start), trial_id))
    if n != 1:
        raise CheckFailed(f"{n} LAUNCHED events for one LAUNCH sent twice")


@_rule("9", "BUSY carries retry, and the command succeeds once the robot is free")
def _busy(c: Checker) -> None:
    # The ball of the LAUNCH retry rule may still be in the air: no need for another.
    state = c.link.request("STATE")
    if state.get("tr") != "1":
        c.link.request("LAUNCH", c.launch_fields())
    # RANGE is checked before BUSY (section 5).
    v_hi = c.robot.v_range[1]
    _expect_err(c.link.request("LAUNCH", c.launch_fields(v_hi + 1.0)), "LAUNCH", "RANGE")
    reply = c.link.request("LAUNCH", c.launch_fields())
    _expect_err(reply, "LAUNCH", "BUSY")
    retry_ms = _num(reply, "retry")
    t_busy = time.monotonic()
    c.keep_alive_for(min(max(retry_ms, 20.0), 5000.0) / 1000.0)
    # `retry` is an estimate, not a promise (section 5): a wrong one is said, not failed. A
    # robot BUSY for longer than a host waits (5 s, section 10) while it says it is free is.
    while True:
        reply = c.link.request("LAUNCH", c.launch_fields())
        if reply.verb == "ACK":
            break
        waited_s = time.monotonic() - t_busy
        if reply.get("code") != "BUSY":
            raise CheckFailed(
                f"LAUNCH {waited_s * 1000:.0f} ms after BUSY retry={retry_ms:.0f} was "
                f"{reply.verb} code={reply.get('code')}"
            )
        if waited_s >= BUSY_GIVE_UP_S:
            state = c.link.request("STATE")
            raise CheckFailed(
                f"LAUNCH still BUSY {waited_s:.1f} s after BUSY retry={retry_ms:.0f}, with STATE "
                f"tr={state.get('tr')} la={state.get('la')} (section 5: BUSY while a ball is "
                "in flight or the launch arm moves)"
            )
        c.keep_alive_for(0.02)
    late_ms = (time.monotonic() - t_busy) * 1000.0 - retry_ms
    if retry_ms > 0 and late_ms > BUSY_RETRY_SLACK_MS:
        c.remark(f"retry={retry_ms:.0f} ms, but LAUNCH was BUSY for {late_ms:.0f} ms longer")


@_rule("5", "TRIAL: strike onset dt after the launch; RESULT pending, then done")
def _trial_and_result(c: Checker) -> None:
    c.require("trial")
    c.wait_until_free()
    if c.has("telemetry"):
        c.link.request("TELEM", {"hz": c.telemetry_rate(10)})
    fields = c.trial_fields(dt_ms=300.0)
    reply, start, _ = c.link.send("TRIAL", fields)
    if reply is None:
        raise CheckFailed(c.link.no_reply("TRIAL"))
    _expect_ack(reply, "TRIAL")
    trial_id = fields["id"]
    pending = _expect_ack(c.link.request("RESULT", {"id": trial_id}), "RESULT")
    if pending.get("state") != "pending":
        raise CheckFailed(f"RESULT of a trial in flight says state={pending.get('state')}")
    got = c.link.wait_for(
        lambda f: f.get("ev") == "TRIAL_DONE" and f.get("id") == str(trial_id), 3.0, start
    )
    if got is None:
        raise CheckFailed("no TRIAL_DONE within 3 s")
    # The RESULT's reply may come between; the order rules are about the rest.
    frames = [f for f in c.link.since(start) if f.get("cmd") != "RESULT"]
    order = [k for k in _kinds(frames) if k != "TEL"]
    # LAUNCHED, then the ACK, or the other way round: section 6 has a host accept either.
    if sorted(order[:2]) != ["ACK", "LAUNCHED"]:
        raise CheckFailed(f"frames after TRIAL: {order[:3]} (section 6: LAUNCHED and the ACK)")
    launched: Frame | None = next(iter(_launched(frames, trial_id)), None)
    strikes = [f for f in _events(frames, "STRIKE_STARTED") if f.get("id") == str(trial_id)]
    if launched is None or not strikes:
        raise CheckFailed("no LAUNCHED or no STRIKE_STARTED with the trial's id")
    onset_ms = _num(strikes[0], "t") - _num(launched, "t")
    if abs(onset_ms - float(str(fields["dt"]))) > STRIKE_TOLERANCE_MS:
        raise CheckFailed(f"strike onset {onset_ms:.3f} ms after the launch, asked {fields['dt']}")
    done = got.frame
    if abs(_num(done, "dt") - (_num(done, "ts") - _num(done, "tl"))) > 1e-3:
        raise CheckFailed("TRIAL_DONE dt is not ts - tl")
    i = frames.index(done)
    decided = frames[i - 1] if i else None
    if c.has("hit_sensor"):
        if decided is None or decided.get("ev") not in ("HIT", "MISS"):
            raise CheckFailed("no HIT or MISS just before TRIAL_DONE")
        if c.has("telemetry") and (i < 2 or frames[i - 2].verb != "TEL"):
            raise CheckFailed("no TEL sample just before the HIT/MISS (section 6)")
    elif done.get("out") != "unknown":
        raise CheckFailed(f"a robot without hit_sensor says out={done.get('out')}")
    result = _expect_ack(c.link.request("RESULT", {"id": trial_id}), "RESULT")
    if result.get("state") != "done" or result.get("id") != str(trial_id):
        raise CheckFailed(f"RESULT of a finished trial: state={result.get('state')}")
    _check_record(result, done, "RESULT")


def _check_record(reply: Frame, done: Frame, what: str) -> None:
    """A reply with `state=done` carries at least the TRIAL_DONE's fields, with its values."""
    keys = RECORD_KEYS + (("why",) if done.get("out") == "aborted" else ())
    differ = [k for k in keys if reply.get(k) != done.get(k)]
    if differ:
        got = " ".join(f"{k}={reply.get(k)}" for k in differ)
        want = " ".join(f"{k}={done.get(k)}" for k in differ)
        raise CheckFailed(f"{what} says {got}, its TRIAL_DONE {want} (section 5)")


@_rule("4", "a repeated TRIAL id never launches again, also 100+ frames later (1.2)")
def _trial_id_repeated(c: Checker) -> None:
    c.require("trial")
    if c.robot.proto < (1, 2):
        major, minor = c.robot.proto
        raise NotApplicable(f"proto={major}.{minor}: trial ids are idempotency keys from 1.2 on")
    c.wait_until_free()
    fields = c.trial_fields(dt_ms=100.0)
    trial_id = fields["id"]
    first, start, _ = c.link.send("TRIAL", fields)
    if first is None:
        raise CheckFailed(c.link.no_reply("TRIAL"))
    tl = _expect_ack(first, "TRIAL").get("t")
    # A copy under a new seq while the ball is in the air: its state, never a second ball.
    copy = c.link.request("TRIAL", fields)
    if copy.verb != "ACK" or copy.get("state") not in ("pending", "done"):
        raise CheckFailed(
            f"a copy of TRIAL id={trial_id} in flight got {copy.verb} code={copy.get('code')} "
            f"state={copy.get('state')}, not ACK state=pending (section 4)"
        )
    got = c.link.wait_for(
        lambda f: f.get("ev") == "TRIAL_DONE" and f.get("id") == str(trial_id),
        3.0 + c.link.round_trip_s,
        start,
    )
    if got is None:
        raise CheckFailed("no TRIAL_DONE within 3 s")
    for _ in range(N_COMMANDS_BEFORE_REPEAT):
        _expect_ack(c.link.request("PING"), "PING")
    c.wait_until_free()  # so that a robot that forgot the id could launch, and show it
    again, _, _ = c.link.send("TRIAL", fields)
    if again is None:
        raise CheckFailed(c.link.no_reply(f"TRIAL id={trial_id} sent again"))
    c.link.listen(0.1 + c.link.round_trip_s)  # time for a launch to show
    n = len(_launched(c.link.since(start), trial_id))
    if n != 1:
        raise CheckFailed(
            f"{n} launches for TRIAL id={trial_id} sent three times, the last "
            f"{N_COMMANDS_BEFORE_REPEAT} commands later (section 4: a repeated id is not "
            "executed)"
        )
    if again.verb == "ERR":
        if again.get("code") != "REPEATED" or again.get("id") != str(trial_id):
            raise CheckFailed(
                f"TRIAL id={trial_id} sent again got ERR code={again.get('code')} "
                f"id={again.get('id')}, not its state or REPEATED (section 4)"
            )
        return
    if again.get("state") != "done" or again.get("id") != str(trial_id) or again.get("t") != tl:
        raise CheckFailed(
            f"TRIAL id={trial_id} sent again after it finished: state={again.get('state')} "
            f"id={again.get('id')} t={again.get('t')}, not state=done with t={tl} (section 4)"
        )
    _check_record(again, got.frame, "the repeated TRIAL's ACK")


@_rule("8", "ESTOP latches, aborts a trial, refuses motion; ESTOP and RESET are idempotent")
def _estop(c: Checker) -> None:
    c.wait_until_free()
    trial = c.has("trial")
    if trial:
        c.link.request("TRIAL", c.trial_fields(dt_ms=1000.0))
    else:
        c.link.request("LAUNCH", c.launch_fields(id=c.robot.trial_id()))
    reply, frames = c.link.exchange("ESTOP", what="ESTOP during a trial")
    _expect_ack(reply, "ESTOP")
    order = [k for k in _kinds(frames) if k != "TEL"]
    if order != ["ESTOP", "TRIAL_DONE", "ACK"]:
        raise CheckFailed(f"frames for ESTOP during a trial: {order[:4]} (section 6)")
    done = _events(frames, "TRIAL_DONE")[0]
    if (done.get("out"), done.get("why")) != ("aborted", "estop"):
        raise CheckFailed(f"TRIAL_DONE out={done.get('out')} why={done.get('why')}")
    motions = {
        "HOME": None,
        "SET": {"t1": 0.0, "t2": 0.0},
        "STRIKE": {"t1": 0.0, "t2": 0.0},
        "LAUNCH": c.launch_fields(),
    }
    if trial:
        motions["TRIAL"] = c.trial_fields()
    for verb, fields in motions.items():
        _expect_err(c.link.request(verb, fields), verb, "ESTOP")
    # BAD_ARG comes before ESTOP, ESTOP before RANGE (section 5).
    _expect_err(c.link.request("SET", {"t1": "x", "t2": 0.0}), "SET", "BAD_ARG")
    _expect_err(c.link.request("SET", {"t1": 999.0, "t2": 0.0}), "SET", "ESTOP")
    if c.link.request("STATE").get("es") != "1":
        raise CheckFailed("STATE es is not 1 while latched")
    reply, frames = c.link.exchange("ESTOP", what="ESTOP while latched")
    _expect_ack(reply, "ESTOP")
    if _events(frames, "ESTOP"):
        raise CheckFailed("ESTOP while latched sent EVT ESTOP again")
    reply, frames = c.link.exchange("RESET", what="RESET while latched")
    _expect_ack(reply, "RESET")
    order = [k for k in _kinds(frames) if k != "TEL"]
    if order != ["ESTOP_RESET", "ACK"]:
        raise CheckFailed(f"frames for RESET while latched: {order[:3]} (section 6)")
    unlatched, start, _ = c.link.send("RESET")
    if unlatched is None:
        raise CheckFailed(c.link.no_reply("RESET while not latched"))
    _expect_ack(unlatched, "RESET")
    # An EVT sent after the ACK would still be this RESET's: read on to the SET's reply.
    _expect_ack(c.link.request("SET", {"t1": 0.0, "t2": 0.0}), "SET")
    if _events(c.link.since(start), "ESTOP_RESET"):
        raise CheckFailed("RESET while not latched sent EVT ESTOP_RESET")


@_rule("8", "the watchdog trips once per silence, also when idle")
def _watchdog_idle(c: Checker) -> None:
    c.link.request("PING")
    silence_ms = 2.5 * c.robot.wdog_ms
    # The robot's WATCHDOG comes one round trip later on a slow line than on a fast one.
    frames = c.link.quiet(silence_ms / 1000.0 + c.link.round_trip_s)
    trips = _events(frames, "WATCHDOG")
    if len(trips) != 1:
        raise CheckFailed(f"{len(trips)} WATCHDOG events in one silence of {silence_ms:.0f} ms")
    silent = _num(trips[0], "silent")
    if silent < c.robot.wdog_ms:
        raise CheckFailed(f"WATCHDOG silent={silent:.0f} ms, less than wdog")
    c.link.request("PING")
    again = c.link.quiet(1.4 * c.robot.wdog_ms / 1000.0 + c.link.round_trip_s)
    again = _events(again, "WATCHDOG")
    if len(again) != 1:
        raise CheckFailed(f"{len(again)} WATCHDOG events in the next silence (re-armed?)")


@_rule("8", "the watchdog aborts a trial and does not latch")
def _watchdog_trial(c: Checker) -> None:
    c.wait_until_free()
    if c.has("trial"):
        reply = c.link.request("TRIAL", c.trial_fields(dt_ms=1000.0))
    else:
        reply = c.link.request("LAUNCH", c.launch_fields(id=c.robot.trial_id()))
    _expect_ack(reply, "TRIAL" if c.has("trial") else "LAUNCH")
    start = len(c.link.log)
    frames = c.link.quiet(1.6 * c.robot.wdog_ms / 1000.0 + 0.05 + c.link.round_trip_s)
    order = [k for k in _kinds(frames) if k in ("WATCHDOG", "TRIAL_DONE")]
    if order[:2] != ["WATCHDOG", "TRIAL_DONE"]:
        raise CheckFailed(f"after a silence during a trial: {order[:2]}")
    done = _events(c.link.since(start), "TRIAL_DONE")[0]
    if (done.get("out"), done.get("why")) != ("aborted", "watchdog"):
        raise CheckFailed(f"TRIAL_DONE out={done.get('out')} why={done.get('why')}")
    _expect_ack(c.link.request("SET", {"t1": 0.0, "t2": 0.0}), "SET")


@_rule("6", "telemetry comes at the rate asked, on the robot clock and on arrival")
def _telemetry_rate(c: Checker) -> None:
    c.require("telemetry")
    asked = c.telemetry_rate(c.telemetry_hz)
    ack = _expect_ack(c.link.request("TELEM", {"hz": asked}), "TELEM")
    applied = int(_num(ack, "hz"))
    if applied != asked:
        raise CheckFailed(f"TELEM hz={asked} applied hz={applied}")
    start = len(c.link.log)
    t0 = time.monotonic()
    c.keep_alive_for(0.6)
    received = [r for r in c.link.log[start:] if r.frame.verb == "TEL"]
    duration_s = time.monotonic() - t0
    if len(received) < 3:
        raise CheckFailed(f"{len(received)} TEL frames in 0.6 s at hz={asked}")
    robot_t = [_num(r.frame, "t") for r in received]
    periods = [b - a for a, b in itertools.pairwise(robot_t)]
    # The usual period, so that a TEL dropped for a slow host (section 1 allows it) does not
    # read as a slower rate.
    typical_ms = statistics.median(periods) if periods else 0.0
    robot_hz = 1000.0 / typical_ms if typical_ms > 0 else 0.0
    arrival_hz = len(received) / duration_s
    c.telemetry = TelemetryFigures(asked, applied, len(received), robot_hz, arrival_hz)
    period_ms = 1000.0 / asked
    if abs(robot_hz - asked) > 0.05 * asked:
        raise CheckFailed(f"{robot_hz:.1f} Hz on the robot clock, asked {asked}")
    if max(periods) > 2.0 * period_ms + 1.0:
        raise CheckFailed(f"a gap of {max(periods):.1f} ms between samples (period {period_ms} ms)")
    if abs(arrival_hz - asked) > 0.5 * asked:  # host-side: the OS and the line add their share
        c.remark(f"{arrival_hz:.1f} Hz on arrival, asked {asked}")
    over = _expect_ack(c.link.request("TELEM", {"hz": c.robot.telmax_hz + 1}), "TELEM")
    if int(_num(over, "hz")) != c.robot.telmax_hz:
        raise CheckFailed(
            f"TELEM above telmax applied hz={over.get('hz')}, not {c.robot.telmax_hz}"
        )


@_rule("4", "replies come within 20 ms (median; p50 and p99 printed)")
def _latency(c: Checker) -> None:
    hz = 0
    if c.has("telemetry"):
        hz = c.telemetry_rate(c.telemetry_hz)
        c.link.request("TELEM", {"hz": hz})
    latencies_ms = []
    for _ in range(c.n_latency_pings):
        reply, _, latency_s = c.link.send("PING")
        if reply is None:
            raise CheckFailed(c.link.no_reply("a PING"))
        # The bound is the robot's (section 4): the reply's own bytes on a slow UART are not.
        latencies_ms.append((latency_s - c.line_time_s(reply)) * 1000.0)
        c.link.listen(0.002)
    latencies_ms.sort()
    p99 = latencies_ms[min(len(latencies_ms) - 1, math.ceil(0.99 * len(latencies_ms)) - 1)]
    c.latency = LatencyFigures(
        len(latencies_ms), statistics.median(latencies_ms), p99, latencies_ms[-1], hz
    )
    if c.latency.p50_ms > REPLY_BOUND_MS:
        raise CheckFailed(f"median reply latency {c.latency.p50_ms:.1f} ms")


@_rule("2", "towards a proto=1.0 host every frame fits 250 bytes")
def _old_host(c: Checker) -> None:
    reply = c.link.request("HELLO", {"proto": "1.0", "host": HOST_NAME})
    _expect_ack(reply, "HELLO")
    if _frame_len(reply) > MAX_FRAME_BYTES_1_0:
        raise CheckFailed(f"the HELLO ACK to a 1.0 host is {_frame_len(reply)} bytes")
    c.hello()


@_rule("7", "HELLO of another major version: ERR code=VERSION with the robot's proto")
def _version_refused(c: Checker) -> None:
    reply = c.link.request("HELLO", {"proto": "9.0", "host": HOST_NAME, "nonce": "0000A9A9"})
    _expect_err(reply, "HELLO", "VERSION")
    if (reply.get("proto") or "").partition(".")[0] != "1":
        raise CheckFailed(f"ERR code=VERSION says proto={reply.get('proto')}, not 1.x")
    c.hello()


@_rule("6", "TEL and EVT count up by one, and every robot frame is valid")
def _unsolicited_seq(c: Checker) -> None:
    lost_events, lost_tel = _sequence_gaps(c.link)
    n_unsolicited = sum(r.frame.verb in ("TEL", "EVT") for r in c.link.log)
    problems = [] if n_unsolicited else ["the robot sent no TEL or EVT frame during the whole run"]
    if c.link.parser.n_bad_frames:  # named first: a frame refused here is also a gap below
        lower = c.link.n_lower_case_checks
        problems.insert(
            0,
            f"{c.link.parser.n_bad_frames} invalid frames from the robot"
            + (f", {lower} of them with the check in lower-case hex" if lower else ""),
        )
    if lost_events:
        problems.append(
            f"{lost_events} frames missing from the TEL/EVT sequence while telemetry was off: "
            "events lost (section 1: a robot must not drop an event)"
        )
    if lost_tel:
        c.remark(f"{lost_tel} frames missing while telemetry was on (a robot may drop TEL)")
    if problems:
        raise CheckFailed("; ".join(problems))


def _sequence_gaps(link: _Link) -> tuple[int, int]:
    """Frames missing from the robot's TEL/EVT counter: (while telemetry was off, so they
    were events; while it was on, so they may have been TEL, which a robot may drop). Frames
    lost while the link was down, or across a BOOT, are not counted."""
    lost_events = lost_tel = 0
    tel_on = False  # the rate asked last (a HELLO sets it to 0, section 4)
    tel_since_last = False  # telemetry was on at some point since the last TEL/EVT
    last: int | None = None
    reopened = set(link.reconnects)
    for i, r in enumerate(link.log):
        f = r.frame
        if i in reopened:
            last = None
        if f.verb == "ACK" and f.get("cmd") == "TELEM":
            tel_on = f.get("hz") not in ("0", None)
        elif f.get("cmd") == "HELLO":
            tel_on = False
        tel_since_last = tel_since_last or tel_on
        if f.verb not in ("TEL", "EVT"):
            continue
        if last is not None and f.seq != 0:
            n_lost = (f.seq - last - 1) % 65536
            if tel_since_last or f.verb == "TEL":
                lost_tel += n_lost
            else:
                lost_events += n_lost
        last, tel_since_last = f.seq, tel_on
    return lost_events, lost_tel


def rule_keys() -> list[str]:
    """The short name of every rule, in the order they run."""
    return [_key(fn) for _, _, fn in _CHECKS]
