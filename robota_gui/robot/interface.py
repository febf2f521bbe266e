"""The `Robot` protocol and the value types that cross it (no serial code here).

Everything the rest of the app knows about a robot goes through these names, so a real
Robota on a serial port and the simulated one are interchangeable.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

# "unknown": the trial ran but the robot has no hit sensor; the operator must label it.
Outcome = Literal["hit", "miss", "aborted", "unknown"]

#: Names of events a robot reports (see docs/protocol.md for the wire form).
EVENT_KINDS = (
    "launched",  # right arm hit the catapult; data: speed
    "strike_started",  # left arm began its swing; data: theta1_deg, theta2_deg
    "hit",  # hit sensor fired
    "miss",  # ball passed with no hit
    "trial_done",  # scripted or teleop trial finished; data: TrialResult fields
    "estop",  # emergency stop latched (by host, button or firmware)
    "estop_reset",
    "watchdog",  # firmware stopped the arms because the host went silent
    "link_lost",  # host side: the port vanished or stopped answering
    "link_restored",
    "error",  # any other problem, in words: data["message"]
)


@dataclass(frozen=True)
class JointLimits:
    """Ranges the robot accepts; commands outside are clamped by the host driver."""

    speed_min: float = 0.0
    speed_max: float = 1.0
    theta1_min_deg: float = -105.0
    theta1_max_deg: float = 21.27
    theta2_min_deg: float = -105.0
    theta2_max_deg: float = 21.27
    delay_max_ms: float = 2000.0

    def clamp(
        self, speed: float, theta1_deg: float, theta2_deg: float
    ) -> tuple[float, float, float]:
        return (
            min(max(speed, self.speed_min), self.speed_max),
            min(max(theta1_deg, self.theta1_min_deg), self.theta1_max_deg),
            min(max(theta2_deg, self.theta2_min_deg), self.theta2_max_deg),
        )


@dataclass(frozen=True)
class RobotIdentity:
    """What the handshake tells about the robot."""

    model: str
    serial_number: str
    firmware_version: str
    protocol_version: str
    limits: JointLimits
    has_hit_sensor: bool
    watchdog_ms: int
    max_telemetry_hz: int


@dataclass(frozen=True)
class RobotState:
    """One telemetry sample. `t_robot_ms` is the robot clock; `t_host_s` is host monotonic."""

    t_robot_ms: float
    t_host_s: float
    theta1_deg: float
    theta2_deg: float
    launch_arm: str  # "idle" | "launching" | "returning"
    strike_arm: str  # "idle" | "tracking" | "striking" | "stopped"
    is_estopped: bool
    trial_active: bool = False
    ball_x_m: float | None = None  # ball position for the live drawing, when in flight
    ball_y_m: float | None = None


@dataclass(frozen=True)
class RobotEvent:
    kind: str
    t_robot_ms: float | None
    t_host_s: float
    trial_id: int | None = None
    data: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class TrialResult:
    """What a trial physically did, as the robot reported it; `math.nan` for a value of an
    event that did not happen (no strike, or not launched). The host's command is kept beside
    it under `commanded_*`. `delay_ms` is measured on the robot clock.

    `is_started` is False only when the trial is proven never to have run: the robot refused
    it (BUSY, RANGE, ESTOP, UNSUPPORTED, or NO_SESSION before any ACK or LAUNCHED), the host
    refused it locally (the e-stop is latched, the robot is not connected), or a RESULT after
    the last try answered UNKNOWN_TRIAL with no LAUNCHED or ACK seen. `refusal` is then the
    robot's ERR code (or "ESTOP" for the local e-stop refusal; empty for other local ones)."""

    trial_id: int
    speed: float  # the v the robot launched at; nan when not launched
    delay_ms: float  # the robot's dt of the strike; nan when no strike
    theta1_deg: float  # the strike's end angles as the robot reported them; nan when no strike
    theta2_deg: float
    outcome: Outcome
    outcome_source: Literal["sensor", "operator", "fitness", "none"]
    reason: str = ""
    t_launch_ms: float | None = None  # robot clock: TRIAL_DONE tl, else LAUNCHED t, else ACK t
    t_strike_ms: float | None = None  # robot clock; None when no strike
    commanded_speed: float = math.nan  # what the host sent (clamped and rounded)
    commanded_delay_ms: float = math.nan
    commanded_theta1_deg: float = math.nan
    commanded_theta2_deg: float = math.nan
    is_started: bool = True
    refusal: str = ""


@dataclass(frozen=True)
class LinkStats:
    round_trip_ms: float | None
    telemetry_hz: float
    n_bad_frames: int
    n_timeouts: int
    last_error: str
    n_telemetry: int = 0  # telemetry frames received since connect
    n_unsolicited_lost: int = 0  # TEL/EVT frames missing from the robot's sequence
    n_reconnects: int = 0


class RobotError(Exception):
    """A robot problem in words an operator can act on. `code` is a short stable key
    ("port_busy", "permission", "no_reply", "not_robota", "version", "link_lost", "estop",
    "rejected", "timeout")."""

    def __init__(self, code: str, message: str, *, refusal: str = "") -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        #: The robot's ERR code when the robot answered with a refusal (it then did nothing).
        self.refusal = refusal

    def __reduce__(self) -> tuple:
        # Crosses to the window from the control core process: keep the code and the refusal.
        return (_robot_error, (self.code, self.message, self.refusal))


def _robot_error(code: str, message: str, refusal: str) -> RobotError:
    return RobotError(code, message, refusal=refusal)


@runtime_checkable
class Robot(Protocol):
    """A Robota, real or simulated.

    Threads: every method may be called from any thread; commands are serialised by the
    driver. Subscribers are called on the driver's reader thread and must not block.
    Errors: commands raise `RobotError` with a plain-language message.
    """

    @property
    def identity(self) -> RobotIdentity | None: ...

    def connect(self) -> RobotIdentity:
        """Open the link and handshake; refuses an incompatible robot with RobotError."""

    def disconnect(self) -> None: ...

    @property
    def is_connected(self) -> bool: ...

    def latest_state(self) -> RobotState | None:
        """Newest telemetry sample (thread-safe, never blocks)."""

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        """Deliver events to `callback`; returns a function that unsubscribes."""

    def home(self) -> None: ...

    def stream_setpoint(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        """Teleoperation: move the strike arm towards these angles; returns what was sent."""

    def stop_motion(self) -> None:
        """Hold the strike arm where it is (input lost, deadman released)."""

    def launch(self, speed: float) -> float:
        """Right arm hits the catapult at `speed` (0..1); returns the speed sent."""

    def start_strike(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        """Start the constant-speed swing to these end angles; returns what was sent."""

    def run_trial(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        timeout_s: float = 5.0,
    ) -> TrialResult:
        """Scripted trial timed by the robot; blocks until done. A fault gives
        outcome="aborted" with a reason, never an exception and never a second launch.
        `is_started` is False only for a trial proven never to have run (see TrialResult);
        while the e-stop is latched nothing is sent (refusal "ESTOP")."""

    def emergency_stop(self) -> None: ...

    def reset_stop(self) -> None: ...

    def query_state(self) -> RobotState: ...

    def set_telemetry_rate(self, hz: int) -> int: ...

    def stats(self) -> LinkStats: ...

    def maintenance(self) -> None:
        """Re-tighten the catapult remotely (resets wear; protocol `MAINT`). Raises RobotError
        ("rejected") on a robot without the `maintenance` capability: a real one is serviced
        by hand."""
        ...
