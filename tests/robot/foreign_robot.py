"""A Robota written from docs/protocol.md alone, by someone who never read this project's robots.

It shares no code with the project (its own framing, CRC, parser and physics), serves the
protocol on a real pseudo-terminal (a stable symlink to the pty's slave, so a "cable pull" can
close the pty and come back under the same path) or on TCP, in a thread of its own, and keeps
its OWN LOG of what it physically did: every launch, every strike, every outcome, every command
it received and what it answered. Tests compare the host's records with that log.

Guesses a new author had to make where the document is silent (written down, as the issue asks):
- The robot clock may run faster than the wall clock while something moves ("time_scale"): the
  simulator's instant mode jumps its clock too (section 12). Replies, the watchdog and the
  telemetry period follow the wall clock; every stamp is the robot clock.
- A reboot keeps the link (a UART stays a UART), clears the session, both memories, the trial
  records, the e-stop latch and the telemetry rate, and restarts the clock and the event counter.
- The reply memory is keyed on the bytes between `$` and `*` (seq and body).
- Commands that need a session: all but HELLO, PING, STATE and ESTOP (section 4's list).
- Telemetry is dropped (never a reply or an event) once 64 kB wait unsent.
"""

from __future__ import annotations

import binascii
import contextlib
import errno
import hashlib
import logging
import os
import random
import re
import select
import socket
import tempfile
import threading
import time
import tty
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

log = logging.getLogger(__name__)

HIT_POSE = (0.0, 21.27)  # the hitting pose at the edge of the workspace (section 3's range)
T_MIN, T_MAX = -105.0, 21.27
DT_MAX = 2000.0
WDOG_MS = 250.0
TELMAX = 1000
SSPD = 450.0  # strike swing speed, deg/s
SET_SPEED = 500.0  # teleoperation tracking speed, deg/s
DRIVE_LATENCY = 20.0  # ms from strike onset to the arm moving
LAUNCH_SWING, LAUNCH_RETURN = 60.0, 240.0
HIT_WINDOW = 40.0  # ms either side of the ball's arrival in which the racket meets it
SHORT_FALL_MS = 900.0
REPLY_MEMORY, RESULT_MEMORY, ID_MEMORY = 64, 32, 256
TEL_BACKLOG_LIMIT = 64 * 1024
NEEDS_NO_SESSION = {"HELLO", "PING", "STATE", "ESTOP"}
# Section 5's table, in its order.
KNOWN_VERBS = {"HELLO", "PING", "STATE", "TELEM", "HOME", "SET", "STOP"} | {
    "LAUNCH", "STRIKE", "TRIAL", "RESULT", "ESTOP", "RESET", "MAINT"
}  # fmt: skip
MOTION_VERBS = {"HOME", "SET", "LAUNCH", "STRIKE", "TRIAL"}

_FRAME_RE = re.compile(
    rb"^\$(\d{1,5}) ([A-Z][A-Z_]{0,11})((?: [a-z][a-z0-9_]{0,11}=[!-#%-)+-<>-~]{1,64})*)"
    rb"\*([0-9A-F]{4})$"
)
_NUMBER_RE = re.compile(r"^-?\d+(\.\d+)?$")


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF): section 2's check."""
    return binascii.crc_hqx(data, 0xFFFF)


def build_frame(seq: int, verb: str, fields: list[tuple[str, str]], pad_to: int = 0) -> bytes:
    """One frame; with `pad_to`, unknown keys fill it to exactly that many bytes (section 2:
    receivers ignore keys they do not know)."""
    body = f"{seq} {verb}" + "".join(f" {k}={v}" for k, v in fields)
    room = pad_to - (len(body) + 7)  # "$" + "*XXXX\n"
    if room >= 4:
        body += "".join(_padding(room))
    raw = body.encode("ascii")
    return b"$" + raw + b"*" + f"{crc16(raw):04X}".encode() + b"\n"


def _padding(room: int):
    """Fields ` zNN=vvv` adding exactly `room` (>= 4) bytes."""
    n = 0
    while room > 0:
        if room > 75:
            size = 69  # " z00=" + 64 characters
        elif room > 69:
            size = room // 2
        else:
            size = room
        key = f"z{n:02d}" if size >= 6 else "z" * (size - 3)
        yield f" {key}=" + "P" * (size - 2 - len(key))
        room -= size
        n += 1


class Deframer:
    """Section 2's receiver: resynchronise on `$`, drop bad or over-long frames silently."""

    def __init__(self, limit: int = 512) -> None:
        self.limit = limit
        self.buf = bytearray()
        self.n_bad = 0

    def feed(self, data: bytes) -> list[tuple[int, str, dict[str, str], bytes]]:
        out = []
        self.buf += data
        while self.buf:
            if self.buf[0] != 0x24:
                i = self.buf.find(b"$")
                if i < 0:
                    self.buf.clear()
                    break
                del self.buf[:i]
            end = self.buf.find(b"\n")
            nxt = self.buf.find(b"$", 1, end if end >= 0 else len(self.buf))
            if nxt > 0:
                del self.buf[:nxt]
                self.n_bad += 1
                continue
            if end < 0:
                if len(self.buf) >= self.limit:
                    self.buf.clear()
                    self.n_bad += 1
                break
            raw = bytes(self.buf[: end + 1])
            del self.buf[: end + 1]
            frame = parse_frame(raw, self.limit)
            if frame is None:
                self.n_bad += 1
            else:
                out.append(frame)
        return out


def parse_frame(raw: bytes, limit: int = 512) -> tuple[int, str, dict[str, str], bytes] | None:
    """(seq, verb, fields, key for the reply memory) or None for a bad frame."""
    if len(raw) > limit:
        return None
    line = raw.rstrip(b"\n")
    line = line[:-1] if line.endswith(b"\r") else line
    m = _FRAME_RE.match(line)
    if m is None:
        return None
    content = line[1 : line.rindex(b"*")]
    if f"{crc16(content):04X}".encode() != m.group(4):
        return None
    seq = int(m.group(1))
    if seq > 65535:
        return None
    fields: dict[str, str] = {}
    for part in m.group(3).decode().split(" ")[1:]:
        key, value = part.split("=", 1)
        if key in fields:
            return None
        fields[key] = value
    return seq, m.group(2).decode(), fields, content


def _f3(x: float) -> str:
    return f"{x:.3f}"


def _num(text: str | None) -> float | None:
    if text is None or not _NUMBER_RE.match(text):
        return None
    return float(text)


# ------------------------------------------------------------------------------- the log
@dataclass
class Launch:
    boot: int
    number: int  # launches over the robot's whole life, from 1
    trial_id: int
    v: float
    tl: float
    via: str  # TRIAL or LAUNCH
    reported: bool = False  # its EVT LAUNCHED went onto a live link


@dataclass
class Strike:
    boot: int
    trial_id: int  # 0: an ordinary motion, not the strike of a launch
    ts: float
    dt: float | None
    t1: float
    t2: float
    reported: bool = False  # its STRIKE_STARTED, TRIAL_DONE or RESULT went onto a live link


@dataclass
class Outcome:
    boot: int
    trial_id: int
    out: str  # hit miss aborted, or "cut" (a reboot: no TRIAL_DONE)
    why: str
    t: float
    reported: bool = False


@dataclass
class Received:
    boot: int
    seq: int
    verb: str
    fields: dict[str, str]
    answer: str  # "ACK", "ERR <CODE>", "memory" (answered from the reply memory)
    latched: bool  # the e-stop was latched when it arrived
    t: float
    wall: float = 0.0  # time.monotonic() when it arrived


@dataclass
class RobotLog:
    """What the robot physically did and heard, in order. Appended by the robot thread only."""

    launches: list[Launch] = field(default_factory=list)
    strikes: list[Strike] = field(default_factory=list)
    outcomes: list[Outcome] = field(default_factory=list)
    received: list[Received] = field(default_factory=list)
    faults: list[str] = field(default_factory=list)
    n_boots: int = 1
    n_frames_lost: int = 0  # frames made while the link was down
    n_tel_dropped: int = 0  # telemetry dropped because the host did not read
    n_tel_made: int = 0  # telemetry frames made while the link was up (sent or dropped)
    n_bytes_sent: int = 0

    def launches_of(self, trial_id: int) -> list[Launch]:
        return [x for x in self.launches if x.trial_id == trial_id]

    def strike_of(self, launch: Launch) -> Strike | None:
        return next(
            (s for s in self.strikes if s.boot == launch.boot and s.trial_id == launch.trial_id),
            None,
        )

    def outcome_of(self, launch: Launch) -> Outcome | None:
        return next(
            (o for o in self.outcomes if o.boot == launch.boot and o.trial_id == launch.trial_id),
            None,
        )

    def answers_to(self, trial_id: int) -> list[str]:
        """What the robot answered to every TRIAL/LAUNCH that carried this id."""
        return [
            f"{r.verb} seq={r.seq} boot={r.boot}: {r.answer}"
            for r in self.received
            if r.verb in ("TRIAL", "LAUNCH") and r.fields.get("id") == str(trial_id)
        ]


# ------------------------------------------------------------------------------- modes
@dataclass
class Modes:
    seed: int = 0
    transport: str = "pty"  # or "tcp"
    proto: str = "1.2"  # "1.1": no trial-id idempotency, only the 64-reply memory
    has_trial: bool = True  # `trial` in caps; without it TRIAL is UNSUPPORTED
    pad_frames: bool = False  # every frame padded to the 512-byte limit with unknown keys
    unasked_telemetry_hz: int = 0  # e.g. 2000: telemetry nobody asked for, from boot
    reboot_after_launch: dict[int, float] = field(default_factory=dict)  # launch no. -> ms
    random_reboot_rate: float = 0.0  # per launch, at a seeded instant within 0..600 ms
    drop_link_after_launch: dict[int, float] = field(default_factory=dict)  # no. -> ms
    link_down_s: float = 0.3
    estop_after_launch: dict[int, float] = field(default_factory=dict)  # button, no. -> ms
    resting_hits: bool = False  # a ball may hit a racket resting at the pose (dt=- ts=-)
    time_scale: float = 8.0  # robot ms per wall ms while something moves (1: real time)


# ------------------------------------------------------------------------------- links
class _PtyLink:
    """A pty whose slave is reached through a stable symlink; the robot keeps the slave open
    too, so nothing it writes before the host opens is an error."""

    def __init__(self) -> None:
        self._dir = tempfile.mkdtemp(prefix="foreign-robot-")
        self.path = str(Path(self._dir) / "robota")
        self.url = self.path
        self.master = self.slave = -1

    def open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo: the robot must never read its own output
        os.set_blocking(self.master, False)
        tmp = self.path + ".new"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(os.ttyname(self.slave), tmp)
        os.replace(tmp, self.path)

    @property
    def is_up(self) -> bool:
        return self.master >= 0

    def read_fds(self) -> list[int]:
        return [self.master] if self.master >= 0 else []

    def write_fd(self) -> int:
        return self.master

    def read(self, fd: int) -> bytes:
        try:
            return os.read(fd, 65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:
                return b""
            raise

    def write(self, data: bytes) -> int:
        try:
            return os.write(self.master, data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError as exc:
            if exc.errno == errno.EIO:
                return 0
            raise

    def can_deliver(self) -> bool:
        return self.master >= 0

    def close(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        for fd in (self.master, self.slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = -1

    def dispose(self) -> None:
        self.close()
        with contextlib.suppress(OSError):
            os.rmdir(self._dir)


class _TcpLink:
    """One host at a time on 127.0.0.1; a new connection replaces the old one."""

    def __init__(self) -> None:
        self.port = 0
        self.listener: socket.socket | None = None
        self.client: socket.socket | None = None
        self.url = ""

    def open(self) -> None:
        lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        lst.bind(("127.0.0.1", self.port))
        lst.listen(4)
        lst.setblocking(False)
        self.port = lst.getsockname()[1]
        self.url = f"socket://127.0.0.1:{self.port}"
        self.listener = lst

    @property
    def is_up(self) -> bool:
        return self.listener is not None

    def read_fds(self) -> list[int]:
        fds = [self.listener.fileno()] if self.listener else []
        return fds + ([self.client.fileno()] if self.client else [])

    def write_fd(self) -> int:
        return self.client.fileno() if self.client else -1

    def read(self, fd: int) -> bytes:
        if self.listener is not None and fd == self.listener.fileno():
            try:
                conn, _ = self.listener.accept()
            except BlockingIOError:
                return b""
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if self.client is not None:
                self.client.close()
            self.client = conn
            return b""
        if self.client is None:
            return b""
        try:
            data = self.client.recv(65536)
        except OSError as exc:
            if isinstance(exc, BlockingIOError | InterruptedError):
                return b""
            data = b""  # reset by the host: as good as closed
        if data:
            return data
        self.client.close()
        self.client = None
        return b""

    def write(self, data: bytes) -> int:
        if self.client is None:
            return len(data)  # nobody listens: the bytes are gone
        try:
            return self.client.send(data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:
            self.client.close()
            self.client = None
            return len(data)

    def can_deliver(self) -> bool:
        return self.client is not None

    def close(self) -> None:
        for s in (self.client, self.listener):
            if s is not None:
                s.close()
        self.client = self.listener = None

    def dispose(self) -> None:
        self.close()


# ------------------------------------------------------------------------------- the robot
@dataclass
class _Flight:
    trial_id: int
    v: float
    tl: float
    via: str
    launch: Launch
    sched: tuple[float, float, float] | None = None  # (ts, t1, t2) a TRIAL scheduled
    strike: Strike | None = None
    swing_end: float = 0.0
    arrival: float | None = None


class ForeignRobot:
    """Start with `with ForeignRobot(Modes(...)) as robot:`; connect the host to `robot.url`."""

    def __init__(self, modes: Modes | None = None) -> None:
        self.modes = modes or Modes()
        self.log = RobotLog()
        self._rng = random.Random(self.modes.seed)
        self._link = _TcpLink() if self.modes.transport == "tcp" else _PtyLink()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._outbox = bytearray()
        self._n_launches = 0
        self._reopen_at: float | None = None
        self._last_wall = time.monotonic()
        self._boot_state()

    # ---------------------------------------------------------------- life cycle
    @property
    def url(self) -> str:
        return self._link.url

    def __enter__(self) -> ForeignRobot:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        self._link.open()
        self._thread = threading.Thread(target=self._run, name="foreign-robot", daemon=True)
        self._send_event("BOOT", [("fw", "foreign-0.3")])
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        self._link.dispose()

    def _boot_state(self) -> None:
        boot = self.log.n_boots
        self.boot = boot
        self.t = 0.0
        self.evt_seq = 0
        self.sid: int | None = None
        self._sid_rng = random.Random(f"{self.modes.seed}-sid-{boot}")
        self.hello_key: bytes | None = None
        self.hello_reply = b""
        self.host_proto = "1.1"
        self.memory: OrderedDict[bytes, bytes] = OrderedDict()
        self.results: OrderedDict[int, dict[str, str]] = OrderedDict()
        self.ids: OrderedDict[int, Launch] = OrderedDict()
        self.tel_hz = 0
        self._next_tel = time.monotonic()
        self.latched = False
        self.wd_armed = False
        self.wd_tripped = False
        self.last_host_wall = time.monotonic()
        self.flight: _Flight | None = None
        self.la_idle_at = 0.0
        self.faults: list[tuple[float, str]] = []
        # The strike arm: a segment from `p0` (at `m_start`) to `p1` over `m_dur` ms.
        pose = getattr(self, "p1", (0.0, 0.0))
        self.p0 = self.p1 = pose
        self.m_start, self.m_dur = 0.0, 0.0
        self.sa = "idle"
        self.deframer = Deframer()

    # ---------------------------------------------------------------- main loop
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._step()
        except Exception:  # a robot that dies says why, in the test log
            log.exception("foreign robot crashed")
            raise

    def _step(self) -> None:
        wall = time.monotonic()
        if self._reopen_at is not None and wall >= self._reopen_at:
            self._reopen_at = None
            self._link.open()
            self.log.faults.append(f"link back at robot t={self.t:.3f}")
        self._advance(wall)
        self._watchdog(wall)
        self._telemetry(wall)
        self._flush()
        rfds = self._link.read_fds()
        wfd = self._link.write_fd() if self._outbox else -1
        timeout = 0.001 if (self.modes.unasked_telemetry_hz or self._busy()) else 0.002
        try:
            readable, _, _ = select.select(rfds, [wfd] if wfd >= 0 else [], [], timeout)
        except (OSError, ValueError):
            return
        for fd in readable:
            data = self._link.read(fd)
            if data:
                self._advance(time.monotonic())
                for frame in self.deframer.feed(data):
                    self._on_frame(*frame)

    def _busy(self) -> bool:
        return self.flight is not None or self.t < self.la_idle_at or self.sa == "striking"

    def _advance(self, wall: float) -> None:
        """Move the robot clock to `wall`, handling every timed event on the way at its own
        instant (the stamps are exact even when this thread runs late)."""
        rate = self.modes.time_scale if self._busy() else 1.0
        target = self.t + (wall - self._last_wall) * 1000.0 * rate
        self._last_wall = wall
        while True:
            when, what = self._next_event()
            if when is None or when > target:
                break
            self.t = max(self.t, round(when, 3))  # a clock of whole microseconds
            boot = self.boot
            what()
            if self.boot != boot:  # rebooted: the new clock starts at 0
                return
        self.t = max(self.t, round(target, 3))
        if self.sa in ("striking", "tracking") and self.t >= self.m_start + self.m_dur:
            self.sa = "idle"

    def _next_event(self):
        best: tuple[float | None, object] = (None, None)

        def offer(when: float | None, what) -> None:
            nonlocal best
            if when is not None and (best[0] is None or when < best[0]):
                best = (when, what)

        for when, kind in self.faults:
            offer(when, lambda w=when, k=kind: self._fault(w, k))
        f = self.flight
        if f is not None:
            when, what = self._flight_next(f)
            offer(when, what)
        return best

    # ---------------------------------------------------------------- physics
    def _pose(self, t: float) -> tuple[float, float]:
        if self.m_dur <= 0 or t >= self.m_start + self.m_dur:
            return self.p1 if t >= self.m_start else self.p0
        if t <= self.m_start:
            return self.p0
        a = (t - self.m_start) / self.m_dur
        return (
            self.p0[0] + a * (self.p1[0] - self.p0[0]),
            self.p0[1] + a * (self.p1[1] - self.p0[1]),
        )

    def _move(self, target: tuple[float, float], speed: float, latency: float, sa: str) -> None:
        here = self._pose(self.t)
        self.p0, self.p1 = here, target
        self.m_start = self.t + latency
        dist = max(abs(target[0] - here[0]), abs(target[1] - here[1]))
        self.m_dur = dist / speed * 1000.0
        self.sa = sa

    def _halt(self) -> None:
        here = self._pose(self.t)
        self.p0 = self.p1 = here
        self.m_start, self.m_dur = self.t, 0.0
        self.sa = "stopped"

    def _arrival(self, v: float, dt: float, t1: float, t2: float) -> float | None:
        """When the ball reaches the racket, ms after the launch, or None when it falls short:
        a seeded deterministic rule on (v, dt, t1, t2)."""
        if v < 0.45:
            return None
        key = f"{self.modes.seed}|{v:.3f}|{dt:.3f}|{t1:.3f}|{t2:.3f}".encode()
        jitter = int.from_bytes(hashlib.sha256(key).digest()[:2], "big") % 21 - 10
        return max(60.0, 318.0 + (0.91 - v) * 2000.0 + jitter)

    def _near_pose(self, pose: tuple[float, float], tol: float) -> bool:
        return abs(pose[0] - HIT_POSE[0]) <= tol and abs(pose[1] - HIT_POSE[1]) <= tol

    def _resting_hit_at(self, f: _Flight) -> float | None:
        if not self.modes.resting_hits or f.arrival is None:
            return None
        if self.sa in ("striking", "tracking") or not self._near_pose(self.p1, 1.0):
            return None
        return f.tl + f.arrival

    def _flight_next(self, f: _Flight):
        if f.strike is None:
            resting = self._resting_hit_at(f)
            if f.sched is not None:
                if resting is not None and resting < f.sched[0]:
                    return resting, lambda: self._decide(f, "hit", resting)
                return f.sched[0], lambda: self._strike(f.sched[1], f.sched[2], f)
            if resting is not None:
                return resting, lambda: self._decide(f, "hit", resting)
            passed = f.tl + (f.arrival + HIT_WINDOW if f.arrival is not None else SHORT_FALL_MS)
            return passed, lambda: self._decide(f, "miss", passed)
        s = f.strike
        if (
            f.arrival is not None
            and abs(f.swing_end - (f.tl + f.arrival)) <= HIT_WINDOW
            and self._near_pose((s.t1, s.t2), 3.0)
        ):
            contact = max(f.tl + f.arrival, s.ts + DRIVE_LATENCY)
            return contact, lambda: self._decide(f, "hit", contact)
        passed = f.tl + (f.arrival + HIT_WINDOW if f.arrival is not None else SHORT_FALL_MS)
        when = max(passed, f.swing_end)
        return when, lambda: self._decide(f, "miss", when)

    def _launch(self, trial_id: int, v: float, via: str, sched=None) -> _Flight:
        self._n_launches += 1
        number = self._n_launches
        launch = Launch(self.boot, number, trial_id, v, self.t, via)
        self.log.launches.append(launch)
        dt, t1, t2 = (sched[0] - self.t, sched[1], sched[2]) if sched else (-1.0, *self.p1)
        f = _Flight(trial_id, v, self.t, via, launch, sched, arrival=self._arrival(v, dt, t1, t2))
        self.flight = f
        self.la_idle_at = self.t + LAUNCH_SWING + LAUNCH_RETURN
        if trial_id > 0:
            self.results[trial_id] = {"state": "pending", "id": str(trial_id), "tl": _f3(self.t)}
            self.results.move_to_end(trial_id)
            while len(self.results) > RESULT_MEMORY:
                self.results.popitem(last=False)
            self.ids[trial_id] = launch
            self.ids.move_to_end(trial_id)
            while len(self.ids) > ID_MEMORY:
                self.ids.popitem(last=False)
        if number in self.modes.reboot_after_launch:
            self.faults.append((self.t + self.modes.reboot_after_launch[number], "reboot"))
        if self.modes.random_reboot_rate and self._rng.random() < self.modes.random_reboot_rate:
            self.faults.append((self.t + self._rng.uniform(0.0, 600.0), "reboot"))
        if number in self.modes.drop_link_after_launch:
            self.faults.append((self.t + self.modes.drop_link_after_launch[number], "drop"))
        if number in self.modes.estop_after_launch:
            self.faults.append((self.t + self.modes.estop_after_launch[number], "button"))
        fields = [("id", str(trial_id)), ("v", _f3(v))]
        launch.reported = self._send_event("LAUNCHED", fields, t=self.t)
        return f

    def _strike(self, t1: float, t2: float, f: _Flight | None) -> Strike:
        """Start a swing now; it is the strike of `f` when `f` has none yet (section 5)."""
        self._move((t1, t2), SSPD, DRIVE_LATENCY, "striking")
        own = f is not None and f.strike is None
        dt = self.t - f.tl if own else None
        s = Strike(self.boot, f.trial_id if own else 0, self.t, dt, t1, t2)
        self.log.strikes.append(s)
        fields = [("t1", _f3(t1)), ("t2", _f3(t2))]
        if own:
            f.strike = s
            f.sched = None
            f.swing_end = self.m_start + self.m_dur
            fields += [("id", str(f.trial_id)), ("dt", _f3(dt))]
        delivered = self._send_event("STRIKE_STARTED", fields, t=self.t)
        s.reported = own and delivered
        return s

    def _decide(self, f: _Flight, out: str, when: float, why: str = "") -> None:
        self.flight = None
        s = f.strike
        pose = (s.t1, s.t2) if s else self._pose(f.tl)
        done = {
            "state": "done",
            "id": str(f.trial_id),
            "out": out,
            "v": _f3(f.v),
            "dt": _f3(s.dt) if s else "-",
            "t1": _f3(pose[0]),
            "t2": _f3(pose[1]),
            "tl": _f3(f.tl),
            "ts": _f3(s.ts) if s else "-",
        }
        if why:
            done["why"] = why
        outcome = Outcome(self.boot, f.trial_id, out, why, when)
        self.log.outcomes.append(outcome)
        if f.trial_id > 0 and f.trial_id in self.results:
            self.results[f.trial_id] = done
        if out in ("hit", "miss"):
            if self.tel_hz or self.modes.unasked_telemetry_hz:
                self._send_tel()
            self._send_event(out.upper(), [("id", str(f.trial_id))], t=when)
        fields = [(k, done[k]) for k in ("id", "out", "v", "dt", "t1", "t2", "tl", "ts")]
        fields += [("why", why)] if why else []
        delivered = self._send_event("TRIAL_DONE", fields, t=when, t_first=True)
        outcome.reported = delivered
        if s is not None and delivered:
            s.reported = True

    def _fault(self, when: float, kind: str) -> None:
        self.faults.remove((when, kind))
        self.log.faults.append(f"{kind} at boot {self.boot} t={when:.3f}")
        if kind == "reboot":
            self._reboot()
        elif kind == "drop":
            self._link.close()
            self._outbox.clear()
            self._reopen_at = time.monotonic() + self.modes.link_down_s
        elif kind == "button":
            self._estop("button")

    def _reboot(self) -> None:
        f = self.flight
        if f is not None:
            # The ball flew; the robot lost its record of it: no TRIAL_DONE (section 6).
            self.log.outcomes.append(Outcome(self.boot, f.trial_id, "cut", "reboot", self.t))
        self._outbox.clear()  # the UART's FIFO is lost with the controller
        self.log.n_boots += 1
        self._boot_state()
        self._send_event("BOOT", [("fw", "foreign-0.3")])

    def _estop(self, why: str) -> None:
        if self.latched:
            return
        self.latched = True
        self._halt()
        self._send_event("ESTOP", [("why", why)], t=self.t)
        if self.flight is not None:
            self._decide(self.flight, "aborted", self.t, "estop")

    def _watchdog(self, wall: float) -> None:
        if not self.wd_armed or self.wd_tripped:
            return
        silent = (wall - self.last_host_wall) * 1000.0
        if silent <= WDOG_MS:
            return
        self.wd_tripped = True
        self.log.faults.append(f"watchdog at boot {self.boot} t={self.t:.3f}")
        self._halt()
        self._send_event("WATCHDOG", [("silent", str(int(silent)))], t=self.t)
        if self.flight is not None:
            self._decide(self.flight, "aborted", self.t, "watchdog")

    # ---------------------------------------------------------------- output
    def _limit(self) -> int:
        return 250 if self.host_proto.startswith("1.0") else 512

    def _frame(self, seq: int, verb: str, fields: list[tuple[str, str]]) -> bytes:
        return build_frame(seq, verb, fields, self._limit() if self.modes.pad_frames else 0)

    def _emit(self, data: bytes, droppable: bool = False) -> bool:
        if not self._link.can_deliver():
            self.log.n_frames_lost += 1
            return False
        if droppable and len(self._outbox) > TEL_BACKLOG_LIMIT:
            self.log.n_tel_dropped += 1
            return False
        self._outbox += data
        return True

    def _flush(self) -> None:
        while self._outbox and self._link.is_up:
            n = self._link.write(bytes(self._outbox[:65536]))
            if n <= 0:
                return
            self.log.n_bytes_sent += n
            del self._outbox[:n]

    def _send_event(
        self, ev: str, fields: list[tuple[str, str]], t: float | None = None, t_first=False
    ) -> bool:
        seq = self.evt_seq
        self.evt_seq = (self.evt_seq + 1) % 65536
        stamp = ("t", _f3(self.t if t is None else t))
        body = [("ev", ev), stamp, *fields] if t_first else [("ev", ev), *fields, stamp]
        return self._emit(self._frame(seq, "EVT", body))

    def _tel_fields(self) -> list[tuple[str, str]]:
        pose = self._pose(self.t)
        la = "idle"
        if self.t < self.la_idle_at:
            la = "launching" if self.t < self.la_idle_at - LAUNCH_RETURN else "returning"
        return [
            ("t", _f3(self.t)),
            ("t1", _f3(pose[0])),
            ("t2", _f3(pose[1])),
            ("la", la),
            ("sa", self.sa),
            ("es", "1" if self.latched else "0"),
            ("tr", "1" if self.flight is not None else "0"),
        ]

    def _send_tel(self) -> None:
        seq = self.evt_seq
        self.evt_seq = (self.evt_seq + 1) % 65536
        if self._link.can_deliver():
            self.log.n_tel_made += 1
        self._emit(self._frame(seq, "TEL", self._tel_fields()), droppable=True)

    def _telemetry(self, wall: float) -> None:
        hz = self.modes.unasked_telemetry_hz or self.tel_hz
        if hz <= 0:
            self._next_tel = wall
            return
        period = 1.0 / hz
        if wall - self._next_tel > 20 * period:  # a stalled link: skip the backlog
            self._next_tel = wall
        while self._next_tel <= wall:
            self._send_tel()
            self._next_tel += period

    # ---------------------------------------------------------------- commands
    def _on_frame(self, seq: int, verb: str, fields: dict[str, str], key: bytes) -> None:
        wall = time.monotonic()
        self.last_host_wall = wall
        self.wd_tripped = False
        rec = Received(self.boot, seq, verb, fields, "", self.latched, self.t, wall)
        self.log.received.append(rec)
        if verb == "HELLO" and key == self.hello_key and self.sid is not None:
            rec.answer = "memory"
            self._emit(self.hello_reply)
            return
        if verb != "HELLO" and key in self.memory:
            rec.answer = "memory"
            self._emit(self.memory[key])
            return
        reply = self._execute(seq, verb, fields, key)
        rec.answer = reply[1]
        if verb != "HELLO":
            self.memory[key] = reply[0]
            while len(self.memory) > REPLY_MEMORY:
                self.memory.popitem(last=False)
        self._emit(reply[0])

    def _ack(self, seq: int, verb: str, fields: list[tuple[str, str]]) -> tuple[bytes, str]:
        return self._frame(seq, "ACK", [("cmd", verb), *fields]), "ACK"

    def _err(
        self, seq: int, verb: str, code: str, extra: list[tuple[str, str]] = ()
    ) -> tuple[bytes, str]:
        return self._frame(seq, "ERR", [("cmd", verb), ("code", code), *extra]), f"ERR {code}"

    def _caps(self) -> str:
        caps = ["hit_sensor"] + (["trial"] if self.modes.has_trial else []) + ["telemetry"]
        return ",".join(caps)

    def _execute(self, seq: int, verb: str, f: dict[str, str], key: bytes):
        if verb not in KNOWN_VERBS:
            return self._err(seq, verb, "UNKNOWN_CMD")
        if verb == "MAINT" or (verb == "TRIAL" and not self.modes.has_trial):
            return self._err(seq, verb, "UNSUPPORTED")
        if verb == "HELLO":
            return self._hello(seq, f, key)
        if verb not in NEEDS_NO_SESSION and self.sid is None:
            return self._err(seq, verb, "NO_SESSION")
        if verb in ("LAUNCH", "TRIAL") and "sid" in f and f["sid"] != str(self.sid):
            return self._err(seq, verb, "NO_SESSION")
        return self._COMMANDS[verb](self, seq, verb, f)

    def _hello(self, seq: int, f: dict[str, str], key: bytes):
        self.memory.clear()
        self.tel_hz = 0
        proto = f.get("proto", "1.0")
        if proto.split(".")[0] != self.modes.proto.split(".")[0]:
            return self._err(seq, "HELLO", "VERSION", [("proto", self.modes.proto)])
        self.host_proto = proto
        self.sid = self._sid_rng.randint(1, 65535)
        self.hello_key = key
        self.wd_armed = True
        reply = self._ack(
            seq,
            "HELLO",
            [
                ("sid", str(self.sid)),
                ("model", "Robota"),
                ("serial", "FOREIGN-7"),
                ("fw", "foreign-0.3"),
                ("proto", self.modes.proto),
                ("v", "0.000:1.000"),
                ("t1", f"{T_MIN:.2f}:{T_MAX:.2f}"),
                ("t2", f"{T_MIN:.2f}:{T_MAX:.2f}"),
                ("dtmax", str(int(DT_MAX))),
                ("caps", self._caps()),
                ("wdog", str(int(WDOG_MS))),
                ("telmax", str(TELMAX)),
                ("sspd", str(int(SSPD))),
                ("t", _f3(self.t)),
            ],
        )
        self.hello_reply = reply[0]
        return reply

    def _cmd_ping(self, seq, verb, f):
        return self._ack(seq, verb, [("t", _f3(self.t))])

    def _cmd_state(self, seq, verb, f):
        return self._ack(seq, verb, self._tel_fields())

    def _cmd_telem(self, seq, verb, f):
        hz = _num(f.get("hz"))
        if hz is None or hz < 0 or hz != int(hz):
            return self._err(seq, verb, "BAD_ARG")
        self.tel_hz = min(int(hz), TELMAX)
        self._next_tel = time.monotonic()
        return self._ack(seq, verb, [("hz", str(self.tel_hz))])

    def _angles(self, f: dict[str, str]):
        t1, t2 = _num(f.get("t1")), _num(f.get("t2"))
        return (None, None) if t1 is None or t2 is None else (t1, t2)

    def _arm_busy(self) -> bool:
        swinging = self.sa == "striking" and self.t < self.m_start + self.m_dur
        return swinging or (self.flight is not None and self.flight.sched is not None)

    def _cmd_home(self, seq, verb, f):
        return self._track(seq, verb, (0.0, 0.0))

    def _cmd_set(self, seq, verb, f):
        t1, t2 = self._angles(f)
        if t1 is None:
            return self._err(seq, verb, "BAD_ARG")
        return self._track(seq, verb, (t1, t2))

    def _track(self, seq, verb, target):
        if self.latched:
            return self._err(seq, verb, "ESTOP")
        if not all(T_MIN <= a <= T_MAX for a in target):
            return self._err(seq, verb, "RANGE")
        if self._arm_busy():
            return self._err(seq, verb, "BUSY", [("retry", "50")])
        self._move(target, SET_SPEED, 0.0, "tracking")
        return self._ack(seq, verb, [("t1", _f3(target[0])), ("t2", _f3(target[1]))])

    def _cmd_stop(self, seq, verb, f):
        self._halt()
        if self.flight is not None:
            self.flight.sched = None  # a scripted strike not yet started is cancelled
        pose = self.p1
        return self._ack(seq, verb, [("t1", _f3(pose[0])), ("t2", _f3(pose[1]))])

    def _trial_id(self, f: dict[str, str], lowest: int):
        text = f.get("id", "0" if lowest == 0 else None)
        if text is None or not text.isdigit() or len(text) > 9 or int(text) < lowest:
            return None
        return int(text)

    def _repeated(self, seq: int, verb: str, trial_id: int):
        """Protocol 1.2: a remembered trial id is never launched again in this boot."""
        if self.modes.proto < "1.2" or trial_id <= 0 or trial_id not in self.ids:
            return None
        rec = self.results.get(trial_id)
        if rec is None:
            return self._err(seq, verb, "REPEATED", [("id", str(trial_id))])
        fields = [("id", str(trial_id)), ("t", rec["tl"]), ("state", rec["state"])]
        if rec["state"] == "done":
            fields += [(k, v) for k, v in rec.items() if k not in ("state", "id")]
            self._mark_reported(trial_id)
        frame, _ = self._ack(seq, verb, fields)
        return frame, "ACK repeated " + rec["state"]

    def _mark_reported(self, trial_id: int) -> None:
        if not self._link.can_deliver():
            return
        for o in self.log.outcomes:
            if o.boot == self.boot and o.trial_id == trial_id:
                o.reported = True
        for s in self.log.strikes:
            if s.boot == self.boot and s.trial_id == trial_id:
                s.reported = True

    def _launch_refusal(self, seq, verb, v, in_range: bool = True):
        """ESTOP, then RANGE, then BUSY (section 5, "Order of checks")."""
        if self.latched:
            return self._err(seq, verb, "ESTOP")
        if not (0.0 <= v <= 1.0 and in_range):
            return self._err(seq, verb, "RANGE")
        if self.flight is not None or self.t < self.la_idle_at:
            wait = self.la_idle_at - self.t
            if self.flight is not None:
                when, _ = self._flight_next(self.flight)
                wait = max(wait, when - self.t)
            return self._err(seq, verb, "BUSY", [("retry", str(max(0, int(wait))))])
        return None

    def _cmd_launch(self, seq, verb, f):
        trial_id, v = self._trial_id(f, 0), _num(f.get("v"))
        if trial_id is None or v is None:
            return self._err(seq, verb, "BAD_ARG")
        repeated = self._repeated(seq, verb, trial_id)
        if repeated is not None:
            return repeated
        refusal = self._launch_refusal(seq, verb, v)
        if refusal is not None:
            return refusal
        self._launch(trial_id, v, verb)
        return self._ack(seq, verb, [("id", str(trial_id)), ("v", _f3(v)), ("t", _f3(self.t))])

    def _cmd_trial(self, seq, verb, f):
        trial_id = self._trial_id(f, 1)
        v, dt, (t1, t2) = _num(f.get("v")), _num(f.get("dt")), self._angles(f)
        if trial_id is None or v is None or dt is None or t1 is None:
            return self._err(seq, verb, "BAD_ARG")
        repeated = self._repeated(seq, verb, trial_id)
        if repeated is not None:
            return repeated
        in_range = 0.0 <= dt <= DT_MAX and T_MIN <= t1 <= T_MAX and T_MIN <= t2 <= T_MAX
        refusal = self._launch_refusal(seq, verb, v, in_range)
        if refusal is not None:
            return refusal
        if self._arm_busy():
            return self._err(seq, verb, "BUSY", [("retry", "50")])
        self._launch(trial_id, v, verb, sched=(self.t + dt, t1, t2))
        return self._ack(seq, verb, [("id", str(trial_id)), ("t", _f3(self.t))])

    def _cmd_strike(self, seq, verb, f):
        t1, t2 = self._angles(f)
        if t1 is None:
            return self._err(seq, verb, "BAD_ARG")
        if self.latched:
            return self._err(seq, verb, "ESTOP")
        if not (T_MIN <= t1 <= T_MAX and T_MIN <= t2 <= T_MAX):
            return self._err(seq, verb, "RANGE")
        if self._arm_busy():
            left = self.m_start + self.m_dur - self.t
            return self._err(seq, verb, "BUSY", [("retry", str(max(0, int(left))))])
        self._strike(t1, t2, self.flight)
        return self._ack(seq, verb, [("t1", _f3(t1)), ("t2", _f3(t2)), ("t", _f3(self.t))])

    def _cmd_result(self, seq, verb, f):
        trial_id = self._trial_id(f, 1)
        if trial_id is None:
            return self._err(seq, verb, "BAD_ARG")
        rec = self.results.get(trial_id)
        if rec is None:
            return self._err(seq, verb, "UNKNOWN_TRIAL", [("id", str(trial_id))])
        if rec["state"] == "pending":
            return self._ack(seq, verb, [("state", "pending"), ("id", str(trial_id))])
        self._mark_reported(trial_id)
        return self._ack(
            seq, verb, [("state", "done")] + [(k, v) for k, v in rec.items() if k != "state"]
        )

    def _cmd_estop(self, seq, verb, f):
        self._estop("host")
        return self._ack(seq, verb, [])

    def _cmd_reset(self, seq, verb, f):
        if self.latched:
            self.latched = False
            self.sa = "idle"
            self._send_event("ESTOP_RESET", [], t=self.t)
        return self._ack(seq, verb, [])

    # Named, not looked up by name, so that each command's handler is visibly used.
    _COMMANDS: ClassVar[dict[str, Callable]] = {
        "PING": _cmd_ping, "STATE": _cmd_state, "TELEM": _cmd_telem, "HOME": _cmd_home,
        "SET": _cmd_set, "STOP": _cmd_stop, "LAUNCH": _cmd_launch, "TRIAL": _cmd_trial,
        "STRIKE": _cmd_strike, "RESULT": _cmd_result, "ESTOP": _cmd_estop, "RESET": _cmd_reset,
    }  # fmt: skip
