"""The simulated Robota firmware: the protocol state machine of docs/protocol.md, driven by an
injectable clock, with `RobotaPhysics` deciding ball flights and hits. No I/O here: bytes in,
bytes out (the pty/TCP transport and link faults live in `sim_link.py`).

Over 800 lines on purpose: one command handler per verb of docs/protocol.md beside the state
they share (session, trial memory, latch, watchdog), so that the robot side of the protocol
reads as one transcription of the document; the physics and wear are modules of their own.
"""

from __future__ import annotations

import math
import re
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from robota_gui.robot.interface import JointLimits
from robota_gui.robot.physics import BallFlight, RobotaPhysics, WearModel
from robota_gui.robot.protocol import PROTOCOL_VERSION, ROBOT_MODEL, limits_fields
from robota_gui.robot.wire import (
    MAX_FRAME_BYTES,
    MAX_FRAME_BYTES_1_0,
    MAX_SEQ,
    Frame,
    FrameParser,
    encode,
    frame_body,
)

#: Strike-arm speed when tracking teleoperation setpoints (degrees per millisecond).
TRACK_DEG_PER_MS = 0.5
HOME_DEG = (0.0, 0.0)
#: The right arm swings into the catapult, then returns; launches are refused until it is back.
LAUNCH_SWING_MS = 60.0
LAUNCH_RETURN_MS = 240.0
#: How many recent (seq -> reply) pairs the firmware remembers to answer retries idempotently.
N_REMEMBERED_REPLIES = 64
N_REMEMBERED_RESULTS = 32
#: How many launch ids (TRIAL, or LAUNCH with id>0) of this boot a repeat is checked against
#: (docs/protocol.md section 4, "Trial ids"): far more than the replies, so a copy of a TRIAL
#: that arrives hundreds of frames late still finds its id.
N_REMEMBERED_LAUNCH_IDS = 256
MAX_TRIAL_ID = 999_999_999


#: A ball that never reaches the racket has landed on the table by then (ms after launch).
FALL_SHORT_MS = 900.0
# docs/protocol.md section 2, "Number formats": no exponent, no sign but "-", no inf or nan.
_NUMBER_RE = re.compile(r"-?[0-9]+(\.[0-9]+)?\Z")
_INTEGER_RE = re.compile(r"-?[0-9]+\Z")


class Capability(StrEnum):
    """What a Robota may offer in the `caps` of its handshake (docs/protocol.md section 7)."""

    HIT_SENSOR = "hit_sensor"
    TRIAL = "trial"
    TELEMETRY = "telemetry"
    MAINTENANCE = "maintenance"


class ErrorCode(StrEnum):
    """`ERR code=` values (docs/protocol.md section 9). Defined here as well as in the host's
    `protocol.ERROR_CODES` text table so that the firmware's refusals form a closed set."""

    UNKNOWN_CMD = "UNKNOWN_CMD"
    UNSUPPORTED = "UNSUPPORTED"
    NO_SESSION = "NO_SESSION"
    BAD_ARG = "BAD_ARG"
    ESTOP = "ESTOP"
    RANGE = "RANGE"
    BUSY = "BUSY"
    VERSION = "VERSION"
    UNKNOWN_TRIAL = "UNKNOWN_TRIAL"
    REPEATED = "REPEATED"


ALL_CAPABILITIES = frozenset(Capability)
#: Verbs that exist only with a capability: without it they get UNSUPPORTED (section 5).
VERB_CAPABILITY = {
    "TRIAL": Capability.TRIAL,
    "TELEM": Capability.TELEMETRY,
    "MAINT": Capability.MAINTENANCE,
}
#: Verbs a robot without a session still executes (section 4).
SESSIONLESS_VERBS = frozenset({"HELLO", "PING", "STATE", "ESTOP"})


class _Refused(Exception):
    """A command refused with `ERR code=...` (raised inside a handler)."""

    def __init__(self, code: ErrorCode, **fields: object) -> None:
        super().__init__(code)
        self.code = code
        self.fields = fields


def _pass_ms(flight: BallFlight) -> float:
    """Time after launch by which the ball has passed the racket or fallen short."""
    end = flight.arrival_ms + flight.window_ms
    if not flight.reaches_racket or not math.isfinite(end):
        return FALL_SHORT_MS
    return end


@dataclass
class _Flight:
    """The ball in the air and, for a scripted trial, the strike still to come."""

    trial_id: int
    speed: float
    flight: BallFlight
    t_launch_ms: float
    delay_ms: float | None  # scripted trials only
    theta1_deg: float
    theta2_deg: float
    t_strike_ms: float | None = None
    is_hit: bool | None = None
    t_decide_ms: float = math.inf


class SimulatedRobota:
    """Firmware model. Not thread-safe: one transport thread calls `receive`, `advance` and
    `take_output`. `instant=True` jumps the robot clock over the dead time of a launch, so a
    scripted trial completes as soon as it is received (telemetry and the watchdog still run
    on wall-clock time in between)."""

    def __init__(
        self,
        seed: int = 0,
        wear_per_launch: float | None = None,
        instant: bool = False,
        clock_ms: Callable[[], float] | None = None,
        *,
        serial_number: str = "SIM-0001",
        firmware_version: str = "sim-1.2.0",
        protocol_version: str = PROTOCOL_VERSION,
        model: str = ROBOT_MODEL,
        limits: JointLimits | None = None,
        watchdog_ms: int = 250,
        max_telemetry_hz: int = 1000,
        has_hit_sensor: bool = True,
        caps: Iterable[str] | None = None,
        wear_model: WearModel | str = WearModel.SLOWER_LAUNCHES,
    ) -> None:
        kwargs: dict[str, Any] = (
            {} if wear_per_launch is None else {"wear_per_launch": wear_per_launch}
        )
        self.physics = RobotaPhysics(seed=seed, wear_model=wear_model, **kwargs)
        self.instant = instant
        self._clock = clock_ms or (lambda: time.monotonic() * 1000.0)
        self.serial_number = serial_number
        self.firmware_version = firmware_version
        self.protocol_version = protocol_version
        self.model = model
        self.limits = limits or JointLimits()
        self.watchdog_ms = watchdog_ms
        self.max_telemetry_hz = max_telemetry_hz
        # Without a racket sensor the robot cannot tell a hit: it reports `out=unknown` and the
        # operator labels the trial (as on a Robota with no sensor fitted). A robot built
        # without `trial`, `telemetry` or `maintenance` answers those verbs UNSUPPORTED, as
        # a minimal firmware would (tests and the conformance checker need one).
        chosen = ALL_CAPABILITIES if caps is None else frozenset(Capability(c) for c in caps)
        if not has_hit_sensor:
            chosen -= {Capability.HIT_SENSOR}
        self.caps: frozenset[Capability] = chosen
        self.has_hit_sensor = Capability.HIT_SENSOR in chosen
        self.n_launches = 0
        self.n_watchdog_trips = 0
        self.n_boots = 0
        #: How late (robot ms) each scheduled strike was processed by this thread: the
        #: simulator's real-time lag, not an error in ΔT (see `_step`). Benchmarks read it.
        self.strike_lags_ms: deque[float] = deque(maxlen=1000)
        self._boot()

    # ----- clock and boot

    def now_ms(self) -> float:
        """Robot clock: milliseconds since the last boot."""
        return self._clock() - self._boot_wall_ms + self._skip_ms

    def _boot(self) -> None:
        self._boot_wall_ms = self._clock()
        self._skip_ms = 0.0
        self._parser = FrameParser()
        self._out: list[bytes] = []
        self._event_seq = 0
        self._has_session = False
        self._n_hellos = 0
        self.session_id = 0
        self._replies: OrderedDict[int, tuple[bytes, bytes]] = OrderedDict()
        # The HELLO that opened the current session and its reply: a retry of it (same seq
        # and body) is answered from here, any other HELLO opens a new session (section 4).
        self._session_hello: tuple[bytes, bytes] | None = None
        self._results: OrderedDict[int, dict[str, object]] = OrderedDict()
        # Ids launched in this boot, oldest first: the idempotency key of a trial (1.2).
        self._launch_ids: OrderedDict[int, None] = OrderedDict()
        self._last_rx_ms = 0.0
        self._watchdog_fired = True  # unarmed until the host says HELLO
        self._is_watchdog_held = False
        self.theta1_deg, self.theta2_deg = HOME_DEG
        self.strike_arm = "idle"
        self._target = HOME_DEG
        self._strike_from = HOME_DEG
        self._strike_t0_ms = 0.0
        self._strike_duration_ms = 0.0
        self._motion_ms = 0.0
        self.launch_arm = "idle"
        self._launch_arm_until_ms = 0.0
        self.is_estopped = False
        self._flight: _Flight | None = None
        self.telemetry_hz = 0
        self._next_tel_ms = 0.0
        self._last_tel_ms = -math.inf  # stamp of the latest TEL sent
        self.n_boots += 1
        # At 0 on its own clock by definition: on a busy machine the real-time clock can tick
        # between the boot's first line and this one (a capture once said t=1.000).
        self._event("BOOT", fw=self.firmware_version, t=0.0)

    def reboot(self) -> None:
        """Power-cycle: everything volatile is lost, including a trial in progress."""
        self._boot()

    # ----- transport side

    def receive(self, data: bytes) -> None:
        """Bytes from the host."""
        for frame in self._parser.feed(data):
            self._on_frame(frame)

    def link_changed(self) -> None:
        """A new host is on the link (a TCP client came or went), without a reboot: forget a
        partial frame, the remembered replies and the session's HELLO, and stop telemetry,
        as the HELLO the next host sends would. Trial records and the session stay."""
        self._parser.reset()
        self._replies.clear()
        self._session_hello = None
        self.telemetry_hz = 0

    def take_output(self) -> bytes:
        out = b"".join(self._out)
        self._out.clear()
        return out

    @property
    def is_busy(self) -> bool:
        """A ball is in flight or an arm is still moving from a launch."""
        return self._flight is not None or self.launch_arm != "idle"

    @property
    def n_bad_frames(self) -> int:
        return self._parser.n_bad_frames

    def next_deadline_ms(self) -> float:
        """Robot-clock time of the next scheduled action (for a precise sleep)."""
        deadlines = [self._busy_deadline()]
        if self.telemetry_hz > 0:
            deadlines.append(self._next_tel_ms)
        if not self._watchdog_fired:
            deadlines.append(self._last_rx_ms + self.watchdog_ms)
        return min(deadlines)

    def advance(self, is_host_data_pending: bool = False) -> None:
        """Run everything due by now: scripted strike, hit decision, watchdog, telemetry.

        `is_host_data_pending`: bytes from the host are waiting to be received (the transport
        thread was starved). The watchdog then waits for them, as an MCU's UART interrupt
        would have seen them arrive; everything else runs."""
        self._is_watchdog_held = is_host_data_pending
        try:
            self._advance()
        finally:
            self._is_watchdog_held = False

    def _advance(self) -> None:
        now = self.now_ms()
        if self.instant:
            # Jump over the dead time of a launch so the trial completes now.
            while (
                self._flight is not None
                or self.launch_arm != "idle"
                or self.strike_arm == "striking"
            ):
                deadline = self._busy_deadline()
                if deadline > now:
                    # Skipped time is not host silence: the watchdog counts wall time.
                    self._skip_ms += deadline - now
                    self._last_rx_ms += deadline - now
                    now = deadline
                self._step(now)
            self._next_tel_ms = max(self._next_tel_ms, now)
        self._step(now)
        self._telemetry(now)

    def _busy_deadline(self) -> float:
        f = self._flight
        deadlines = [math.inf]
        if f is not None:
            if f.t_strike_ms is None and f.delay_ms is not None:
                deadlines.append(f.t_launch_ms + f.delay_ms)
            deadlines.append(f.t_decide_ms)
        if self.launch_arm != "idle":
            deadlines.append(self._launch_arm_until_ms)
        if self.strike_arm == "striking":
            deadlines.append(self._strike_t0_ms + self._strike_duration_ms)
        return min(deadlines)

    def _step(self, now: float) -> None:
        """Everything due by `now`, in robot-time order, each at its own scheduled time.

        The simulated controller's timer is exact, as on the real MCU: if the host OS wakes
        this thread late, the strike still starts (and is stamped) at launch + ΔT and only
        the frames reporting it leave late. This also keeps outcomes for a seed independent
        of host scheduling."""
        while True:
            due = self._next_due(now)
            if due is None:
                break
            t, kind = due
            t = max(t, self._motion_ms)  # never move the arm backwards in time
            self._move_arm(t)  # the state at the event's own time
            f = self._flight
            if kind == "watchdog":
                self._trip_watchdog_at(t)
            elif kind == "strike" and f is not None:
                self._start_strike(f.theta1_deg, f.theta2_deg, t)
                self.strike_lags_ms.append(now - t)
            elif kind == "decide" and f is not None:
                self._decide(f, t)
            elif kind == "launch_arm":
                if self.launch_arm == "launching":
                    self.launch_arm = "returning"
                    self._launch_arm_until_ms += LAUNCH_RETURN_MS
                else:
                    self.launch_arm = "idle"
            else:  # end of a swing
                self._move_arm(t)
        self._move_arm(now)

    def _next_due(self, now: float) -> tuple[float, str] | None:
        candidates: list[tuple[float, str]] = []
        if (
            not self._watchdog_fired
            and not self._is_watchdog_held
            and now - self._last_rx_ms > self.watchdog_ms
        ):
            candidates.append((self._last_rx_ms + self.watchdog_ms, "watchdog"))
        f = self._flight
        if f is not None:
            if f.delay_ms is not None and f.t_strike_ms is None:
                candidates.append((f.t_launch_ms + f.delay_ms, "strike"))
            candidates.append((f.t_decide_ms, "decide"))
        if self.launch_arm != "idle":
            candidates.append((self._launch_arm_until_ms, "launch_arm"))
        if self.strike_arm == "striking":
            candidates.append((self._strike_t0_ms + self._strike_duration_ms, "swing_end"))
        due = [c for c in candidates if c[0] <= now or c[1] == "watchdog"]
        return min(due) if due else None

    def _move_arm(self, now: float) -> None:
        if self.strike_arm == "striking":
            done = now >= self._strike_t0_ms + self._strike_duration_ms
            u = 1.0 if done else (now - self._strike_t0_ms) / self._strike_duration_ms
            u = min(max(u, 0.0), 1.0)
            (a1, a2), (b1, b2) = self._strike_from, self._target
            self.theta1_deg = a1 + (b1 - a1) * u
            self.theta2_deg = a2 + (b2 - a2) * u
            if u >= 1.0:
                self.strike_arm = "idle"
        elif self.strike_arm == "tracking":
            step = TRACK_DEG_PER_MS * max(now - self._motion_ms, 0.0)
            d1 = self._target[0] - self.theta1_deg
            d2 = self._target[1] - self.theta2_deg
            dist = math.hypot(d1, d2)
            if dist <= step:
                self.theta1_deg, self.theta2_deg = self._target
            else:
                self.theta1_deg += d1 * step / dist
                self.theta2_deg += d2 * step / dist
        self._motion_ms = now

    def _telemetry(self, now: float) -> None:
        if self.telemetry_hz <= 0 or now < self._next_tel_ms:
            return
        period = 1000.0 / self.telemetry_hz
        while self._next_tel_ms <= self._last_tel_ms:
            # A late thread already sent the sample of a decided outcome, of a later instant:
            # the stream stays in time order, each instant once.
            self._next_tel_ms += period
        if now < self._next_tel_ms:
            return
        # Stamped with its scheduled instant, as an MCU timer would (section 6: a sample every
        # 1000/hz ms of robot time): a late thread delays the frame, not its stamp. The pose
        # is the latest one, as late as the thread is (under a millisecond unless starved).
        self._emit_tel(self._next_tel_ms)
        self._next_tel_ms += period
        # Briefly late (host scheduling): keep the schedule, catching up one sample per step.
        # Far behind (a stall): drop the backlog rather than burst.
        if now - self._next_tel_ms > max(20.0 * period, 20.0):
            self._next_tel_ms = now + period

    # ----- faults

    def trip_watchdog(self) -> None:
        """Fault injection: trip the watchdog now, as if the host had gone silent."""
        self._trip_watchdog_at(self.now_ms())

    def _trip_watchdog_at(self, t: float) -> None:
        """What the firmware does when the host goes silent: stop both arms, abort the trial."""
        self._watchdog_fired = True
        self.n_watchdog_trips += 1
        self._halt_arms(t)
        self._event("WATCHDOG", silent=f"{t - self._last_rx_ms:.0f}", t=t)
        if self._flight is not None:
            self._abort(self._flight, t, "watchdog")

    # ----- frames from the host

    def _on_frame(self, frame: Frame) -> None:
        now = self.now_ms()
        self._last_rx_ms = now
        if self._has_session:
            self._watchdog_fired = False
        body = frame_body(frame)
        if frame.verb == "HELLO":
            opening = self._session_hello
            if frame.seq and opening is not None and opening[0] == body:
                self._out.append(opening[1])  # a retry of the session's own HELLO
                return
            # A new host (or a new connection): nothing it sends may be answered from an
            # older session's memory, and it starts with telemetry off (section 4).
            self._replies.clear()
            self._session_hello = None
            self.telemetry_hz = 0
        else:
            remembered = self._replies.get(frame.seq)
            if frame.seq and remembered is not None and remembered[0] == body:
                # A retry of a command already executed: answer again, never act twice.
                self._out.append(remembered[1])
                return
        n_sessions = self._n_hellos
        reply = self._execute(frame, now)
        self._out.append(reply)
        if self._n_hellos != n_sessions:  # this HELLO opened a session
            self._session_hello = (body, reply)
        elif frame.seq:
            self._replies[frame.seq] = (body, reply)
            while len(self._replies) > N_REMEMBERED_REPLIES:
                self._replies.popitem(last=False)

    def _execute(self, frame: Frame, now: float) -> bytes:
        """The reply to one new command, refusals checked in the order of section 5."""
        handler = getattr(self, f"_cmd_{frame.verb.lower()}", None)
        if handler is None:
            return self._err(frame, ErrorCode.UNKNOWN_CMD)
        needed = VERB_CAPABILITY.get(frame.verb)
        if needed is not None and needed not in self.caps:
            return self._err(frame, ErrorCode.UNSUPPORTED)
        if not self._has_session and frame.verb not in SESSIONLESS_VERBS:
            return self._err(frame, ErrorCode.NO_SESSION)
        sid = frame.get("sid")
        if frame.verb in ("LAUNCH", "TRIAL") and sid is not None and sid != str(self.session_id):
            return self._err(frame, ErrorCode.NO_SESSION)
        try:
            return handler(frame, now)
        except _Refused as refusal:
            return self._err(frame, refusal.code, **refusal.fields)
        except (ValueError, TypeError):
            return self._err(frame, ErrorCode.BAD_ARG)

    def _ack(self, frame: Frame, **fields: object) -> bytes:
        return encode(frame.seq, "ACK", {"cmd": frame.verb, **fields})

    def _err(self, frame: Frame, code: ErrorCode, **fields: object) -> bytes:
        return encode(frame.seq, "ERR", {"cmd": frame.verb, "code": code.value, **fields})

    def _float(self, frame: Frame, key: str) -> float:
        text = frame.get(key)
        if text is None or not _NUMBER_RE.match(text):
            raise ValueError(key)
        return float(text)

    def _int(self, frame: Frame, key: str, default: str | None = None) -> int:
        text = frame.get(key, default)
        if text is None or not _INTEGER_RE.match(text):
            raise ValueError(key)
        return int(text)

    def _angle_args(self, frame: Frame) -> tuple[float, float]:
        return self._float(frame, "t1"), self._float(frame, "t2")

    def _check_angles(self, angles: tuple[float, float]) -> None:
        t1, t2 = angles
        lim = self.limits
        if not (lim.theta1_min_deg <= t1 <= lim.theta1_max_deg) or not (
            lim.theta2_min_deg <= t2 <= lim.theta2_max_deg
        ):
            raise _Refused(ErrorCode.RANGE)

    def _check_speed(self, v: float) -> None:
        if not self.limits.speed_min <= v <= self.limits.speed_max:
            raise _Refused(ErrorCode.RANGE)

    def _check_estop(self) -> None:
        """Motion commands (HOME SET LAUNCH STRIKE TRIAL) are refused while latched."""
        if self.is_estopped:
            raise _Refused(ErrorCode.ESTOP)

    def _busy(self, until_ms: float, now: float) -> _Refused:
        # `retry` (section 5): when the command could succeed, as the robot sees it now.
        wait_ms = until_ms - now if math.isfinite(until_ms) else 0.0
        return _Refused(ErrorCode.BUSY, retry=max(math.ceil(wait_ms), 0))

    def _launcher_free_ms(self) -> float:
        """Robot time when a LAUNCH or TRIAL could go: ball decided, launch arm back."""
        times = [0.0]
        if self._flight is not None:
            times.append(self._flight.t_decide_ms)
        if self.launch_arm == "launching":
            times.append(self._launch_arm_until_ms + LAUNCH_RETURN_MS)
        elif self.launch_arm == "returning":
            times.append(self._launch_arm_until_ms)
        return max(times)

    def _check_arm_free(self, now: float) -> None:
        """STRIKE, SET and HOME wait for a swing and for a scripted trial's own strike."""
        if not self._is_arm_owned():
            return
        times = [0.0]
        if self.strike_arm == "striking":
            times.append(self._strike_t0_ms + self._strike_duration_ms)
        f = self._flight
        if f is not None and f.delay_ms is not None:
            t_strike = f.t_strike_ms if f.t_strike_ms is not None else f.t_launch_ms + f.delay_ms
            swing = self.physics.strike_duration_ms(f.theta1_deg, f.theta2_deg)
            times += [f.t_decide_ms, t_strike + swing]
        raise self._busy(max(times), now)

    def _cmd_hello(self, frame: Frame, now: float) -> bytes:
        host_proto = frame.get("proto") or ""
        if host_proto.partition(".")[0] != self.protocol_version.partition(".")[0]:
            return self._err(frame, ErrorCode.VERSION, proto=self.protocol_version)
        limit = MAX_FRAME_BYTES_1_0 if host_proto == "1.0" else MAX_FRAME_BYTES
        if host_proto == "1.0":
            # A 1.0 host counts its trial ids from 1 on every connection: its ids name
            # launches of its own session only (section 13, compatibility).
            self._launch_ids.clear()
        self._has_session = True
        self._watchdog_fired = False
        # A new id per session (and per boot): a launch tagged with an old one is refused.
        self._n_hellos += 1
        self.session_id = (self.n_boots * 7919 + self._n_hellos) % MAX_SEQ + 1
        fields: dict[str, object] = {
            "sid": self.session_id,
            "model": self.model,
            "serial": self.serial_number,
            "fw": self.firmware_version,
            "proto": self.protocol_version,
            **limits_fields(self.limits),
            "caps": ",".join(c.value for c in Capability if c in self.caps) or "-",
            "wdog": self.watchdog_ms,
            "telmax": self.max_telemetry_hz,
            "sspd": f"{self.physics.params.strike_speed_deg_per_s:.0f}",
            "t": now,
        }
        reply = self._ack(frame, **fields)
        # A 1.0 host drops frames over 250 bytes (section 2): leave out the 1.1 field first,
        # then shorten the free-text identity fields rather than be unreachable.
        if len(reply) > limit:
            fields.pop("sspd")
            reply = self._ack(frame, **fields)
        for key in ("serial", "fw"):
            excess = len(reply) - limit
            if excess > 0:
                text = str(fields[key])
                fields[key] = text[: max(len(text) - excess, 1)]
                reply = self._ack(frame, **fields)
        return reply

    def _cmd_ping(self, frame: Frame, now: float) -> bytes:
        return self._ack(frame, t=now)

    def _cmd_state(self, frame: Frame, now: float) -> bytes:
        self._move_arm(now)
        return self._ack(frame, **self._state_fields(now))

    def _cmd_telem(self, frame: Frame, now: float) -> bytes:
        hz = self._int(frame, "hz")
        self.telemetry_hz = min(max(hz, 0), self.max_telemetry_hz)
        self._next_tel_ms = now
        return self._ack(frame, hz=self.telemetry_hz)

    def _cmd_estop(self, frame: Frame, now: float) -> bytes:
        self._latch_estop(now, "host")
        return self._ack(frame)

    def press_estop_button(self) -> None:
        """The red button on the robot itself."""
        self._latch_estop(self.now_ms(), "button")

    def _latch_estop(self, now: float, why: str) -> None:
        if self.is_estopped:
            return  # already latched: acknowledged, nothing changes (section 8)
        self._halt_arms(now)
        self.is_estopped = True
        self._event("ESTOP", why=why)
        if self._flight is not None:
            self._abort(self._flight, now, "estop")

    def _cmd_reset(self, frame: Frame, now: float) -> bytes:
        if self.is_estopped:
            self.is_estopped = False
            self.strike_arm = "idle"
            self._event("ESTOP_RESET")
        return self._ack(frame)

    def _is_arm_owned(self) -> bool:
        """A swing is in progress, or a scripted trial will swing the arm itself."""
        f = self._flight
        return self.strike_arm == "striking" or (f is not None and f.delay_ms is not None)

    def _cmd_home(self, frame: Frame, now: float) -> bytes:
        self._check_estop()
        self._check_arm_free(now)
        self._move_arm(now)
        self._target = HOME_DEG
        self.strike_arm = "tracking"
        return self._ack(frame, t1=HOME_DEG[0], t2=HOME_DEG[1])

    def _cmd_set(self, frame: Frame, now: float) -> bytes:
        angles = self._angle_args(frame)
        self._check_estop()
        self._check_angles(angles)
        self._check_arm_free(now)
        self._move_arm(now)
        self._target = angles
        self.strike_arm = "tracking"
        return self._ack(frame, t1=angles[0], t2=angles[1])

    def _cmd_stop(self, frame: Frame, now: float) -> bytes:
        self._move_arm(now)
        f = self._flight
        if f is not None and f.delay_ms is not None and f.t_strike_ms is None:
            # STOP holds the arm, also against a scripted strike still to come (section 5):
            # the trial then ends without a strike.
            f.delay_ms = None
        if self.strike_arm in ("tracking", "striking"):
            self._target = (self.theta1_deg, self.theta2_deg)
            self.strike_arm = "idle"
        return self._ack(frame, t1=self.theta1_deg, t2=self.theta2_deg)

    def _cmd_maint(self, frame: Frame, now: float) -> bytes:
        if self._flight is not None:
            raise self._busy(self._flight.t_decide_ms, now)
        self.physics.maintenance()
        return self._ack(frame)

    def _check_launcher_free(self, now: float) -> None:
        if self._flight is not None or self.launch_arm != "idle":
            raise self._busy(self._launcher_free_ms(), now)

    def _cmd_launch(self, frame: Frame, now: float) -> bytes:
        v = self._float(frame, "v")
        trial_id = self._int(frame, "id", "0")
        if not 0 <= trial_id <= MAX_TRIAL_ID:
            raise ValueError("id")
        repeated = self._repeated(frame, trial_id)
        if repeated is not None:
            return repeated
        self._check_estop()
        self._check_speed(v)
        self._check_launcher_free(now)
        self._launch(trial_id, v, None, self.theta1_deg, self.theta2_deg, now)
        return self._ack(frame, id=trial_id, v=v, t=now)

    def _cmd_trial(self, frame: Frame, now: float) -> bytes:
        trial_id = self._int(frame, "id")
        v = self._float(frame, "v")
        dt = self._float(frame, "dt")
        angles = self._angle_args(frame)
        if not 0 < trial_id <= MAX_TRIAL_ID:
            raise ValueError("id")
        repeated = self._repeated(frame, trial_id)
        if repeated is not None:
            return repeated
        self._check_estop()
        self._check_speed(v)
        self._check_angles(angles)
        if not 0.0 <= dt <= self.limits.delay_max_ms:
            raise _Refused(ErrorCode.RANGE)
        self._check_launcher_free(now)
        if self.strike_arm == "striking":
            raise self._busy(self._strike_t0_ms + self._strike_duration_ms, now)
        self._launch(trial_id, v, dt, angles[0], angles[1], now)
        return self._ack(frame, id=trial_id, t=now)

    def _repeated(self, frame: Frame, trial_id: int) -> bytes | None:
        """The answer to a LAUNCH or TRIAL whose id already launched in this boot, or None.

        Section 4, "Trial ids": the id is the idempotency key. A copy that arrives after its
        reply left the 64-reply memory (a host that fell behind reading and resent) does
        nothing; it is told the trial's state, or REPEATED when the record is gone."""
        if trial_id == 0 or trial_id not in self._launch_ids:
            return None
        f = self._flight
        if f is not None and f.trial_id == trial_id:
            return self._ack(frame, id=trial_id, t=f.t_launch_ms, state="pending")
        record = self._results.get(trial_id)
        if record is None:
            return self._err(frame, ErrorCode.REPEATED, id=trial_id)
        fields = {k: record[k] for k in ("out", "v", "dt", "t1", "t2", "tl", "ts", "why")}
        return self._ack(frame, id=trial_id, t=record["tl"], state="done", **fields)

    def _cmd_strike(self, frame: Frame, now: float) -> bytes:
        angles = self._angle_args(frame)
        self._check_estop()
        self._check_angles(angles)
        self._check_arm_free(now)
        self._start_strike(angles[0], angles[1], now)
        return self._ack(frame, t1=angles[0], t2=angles[1], t=now)

    def _cmd_result(self, frame: Frame, now: float) -> bytes:
        trial_id = self._int(frame, "id")
        if not 0 < trial_id <= MAX_TRIAL_ID:
            raise ValueError("id")  # id=0 is a teleoperated launch, never kept (section 5)
        if self._flight is not None and self._flight.trial_id == trial_id:
            return self._ack(frame, state="pending", id=trial_id)
        if trial_id in self._results:
            return self._ack(frame, state="done", **self._results[trial_id])
        return self._err(frame, ErrorCode.UNKNOWN_TRIAL, id=trial_id)

    # ----- trial mechanics

    def _launch(
        self,
        trial_id: int,
        speed: float,
        delay_ms: float | None,
        theta1_deg: float,
        theta2_deg: float,
        now: float,
    ) -> None:
        flight = self.physics.launch(speed)
        self.n_launches += 1
        # A host that reuses an id (a 1.0 host counts from 1 on every connection) asks about
        # this launch from now on, never about the older one of that id.
        self._results.pop(trial_id, None)
        if trial_id:
            self._launch_ids[trial_id] = None
            while len(self._launch_ids) > N_REMEMBERED_LAUNCH_IDS:
                self._launch_ids.popitem(last=False)
        f = _Flight(trial_id, speed, flight, now, delay_ms, theta1_deg, theta2_deg)
        # With no strike, the ball has passed (or fallen short) once its window is over.
        f.t_decide_ms = now + _pass_ms(flight)
        self._flight = f
        self.launch_arm = "launching"
        self._launch_arm_until_ms = now + LAUNCH_SWING_MS
        self._event("LAUNCHED", id=trial_id, v=speed, t=now)

    def _start_strike(self, theta1_deg: float, theta2_deg: float, now: float) -> None:
        self._move_arm(now)
        self._strike_from = (self.theta1_deg, self.theta2_deg)
        self._target = (theta1_deg, theta2_deg)
        self._strike_t0_ms = now
        self._strike_duration_ms = self.physics.strike_duration_ms(theta1_deg, theta2_deg)
        self.strike_arm = "striking"
        f = self._flight
        fields: dict[str, object] = {"t1": theta1_deg, "t2": theta2_deg}
        if f is not None and f.t_strike_ms is None and now < f.t_decide_ms:
            f.t_strike_ms = now
            f.theta1_deg, f.theta2_deg = theta1_deg, theta2_deg
            onset = now - f.t_launch_ms
            f.is_hit = bool(self.physics.is_hit(f.flight, onset, theta1_deg, theta2_deg))
            meet = onset + self._strike_duration_ms
            if f.is_hit:
                f.t_decide_ms = f.t_launch_ms + meet
            else:
                f.t_decide_ms = f.t_launch_ms + max(_pass_ms(f.flight), meet)
            fields.update(id=f.trial_id, dt=onset)
        self._event("STRIKE_STARTED", t=now, **fields)

    def _decide(self, f: _Flight, now: float) -> None:
        outcome = "hit" if f.is_hit else "miss"
        if self.telemetry_hz > 0:
            # The pose at contact (or at the pass) matters to the host: sample it exactly.
            self._emit_tel(f.t_decide_ms)
        if not self.has_hit_sensor:
            outcome = "unknown"
        else:
            self._event(outcome.upper(), id=f.trial_id, t=f.t_decide_ms)
        self._finish(f, outcome, "", f.t_decide_ms)

    def _abort(self, f: _Flight, now: float, why: str) -> None:
        self._finish(f, "aborted", why, now)

    def _finish(self, f: _Flight, outcome: str, why: str, t: float) -> None:
        self._flight = None
        result: dict[str, object] = {
            "id": f.trial_id,
            "out": outcome,
            "why": why or None,
            "v": f.speed,
            "dt": "-" if f.t_strike_ms is None else f.t_strike_ms - f.t_launch_ms,
            "t1": f.theta1_deg,
            "t2": f.theta2_deg,
            "tl": f.t_launch_ms,
            "ts": "-" if f.t_strike_ms is None else f.t_strike_ms,
        }
        if f.trial_id:
            self._results[f.trial_id] = result
            while len(self._results) > N_REMEMBERED_RESULTS:
                self._results.popitem(last=False)
        self._event("TRIAL_DONE", t=t, **result)

    def _halt_arms(self, now: float) -> None:
        self._move_arm(now)
        self._target = (self.theta1_deg, self.theta2_deg)
        self.strike_arm = "stopped"
        if self.launch_arm == "launching":
            self.launch_arm = "returning"
            self._launch_arm_until_ms = now + LAUNCH_RETURN_MS

    # ----- outgoing frames

    def _state_fields(self, now: float) -> dict[str, object]:
        fields: dict[str, object] = {
            "t": now,
            "t1": round(self.theta1_deg, 2),
            "t2": round(self.theta2_deg, 2),
            "la": self.launch_arm,
            "sa": self.strike_arm,
            "es": self.is_estopped,
            "tr": self._flight is not None,
        }
        f = self._flight
        if f is not None:
            since = now - f.t_launch_ms
            if 0.0 <= since <= _pass_ms(f.flight):
                x, y = self.physics.ball_position(f.flight, since)
                if math.isfinite(x) and math.isfinite(y):
                    fields.update(bx=float(x), by=float(y))
        return fields

    def _emit_tel(self, t_ms: float) -> None:
        self._emit_unsolicited("TEL", self._state_fields(t_ms))
        self._last_tel_ms = t_ms

    def _event(self, name: str, **fields: object) -> None:
        fields.setdefault("t", self.now_ms())
        self._emit_unsolicited("EVT", {"ev": name, **fields})

    def _emit_unsolicited(self, verb: str, fields: dict[str, object]) -> None:
        # TEL and EVT share one counter so the host can count every lost frame.
        self._out.append(encode(self._event_seq, verb, fields))
        self._event_seq = (self._event_seq + 1) % (MAX_SEQ + 1)
