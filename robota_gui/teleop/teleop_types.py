"""The data a human session's loop shares with its callers: `TeleopSettings`, the published
`TeleopSnapshot`, `SwingStop`, `SessionEndCause`, the `RobotSlot` the loop finds its robot in,
and the words the loop says (no threads, no robot I/O here).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from robota_gui.robot.interface import Robot, RobotEvent, RobotState
from robota_gui.storage import TrialRecord
from robota_gui.storage.records import AbortCause
from robota_gui.teleop.trial_machine import TRIAL_STATES, Transition, TrialState

#: The arbiter name of a human session (shown to another controller that is refused).
TELEOP_OWNER = "Human session"

#: What the trial panel says while the robot link is down.
LINK_LOST_MESSAGE = "The robot link is lost; reconnect it (device bar)."

#: The reason of a trial saved as aborted because no strike came before ΔT reached the limit.
NO_STRIKE_REASON = "no strike: the ball passed before the strike began"


class SessionEndCause(enum.StrEnum):
    """Why a session ended early; the words become an aborted trial's reason."""

    OPERATOR = "the operator ended the session"
    WINDOW_CLOSED = "the window was closed"
    WINDOW_LOST = "the window went away (crashed or killed) during the trial"


END_CAUSES = {
    SessionEndCause.OPERATOR: AbortCause.SESSION_ENDED,
    SessionEndCause.WINDOW_CLOSED: AbortCause.WINDOW_CLOSED,
    SessionEndCause.WINDOW_LOST: AbortCause.WINDOW_LOST,
}
#: Session ends nobody chose: the control core's own decision.
SYSTEM_END_CAUSES = (AbortCause.APP_CLOSED, AbortCause.WINDOW_LOST)

#: Trial states, in the order a trial passes through them.
STATES = tuple(state.value for state in TrialState)


class RequestKind(enum.StrEnum):
    """What another thread asks of the loop (queued, carried out on the loop thread)."""

    START_SESSION = "start_session"
    END_SESSION = "end_session"
    LABEL = "label"
    HOLD_REVIEW = "hold_review"
    ACCEPT = "accept"
    DISCARD = "discard"
    ESTOP = "estop"
    RESET_STOP = "reset_stop"
    RESET_DONE = "reset_done"
    SET_INPUT = "set_input"
    SETTINGS = "settings"
    ERROR = "error"
    SHUTDOWN = "shutdown"


class RobotSlot(Protocol):
    """Where the loop finds the robot: `RobotConnection` (robot may change on reconnect)."""

    @property
    def robot(self) -> Robot | None: ...

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]: ...


class FixedRobot:
    """A `RobotSlot` for one already-connected robot (headless use, tests)."""

    def __init__(self, robot: Robot) -> None:
        self._robot = robot

    @property
    def robot(self) -> Robot:
        return self._robot

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        return self._robot.subscribe(callback)


@dataclass(frozen=True)
class TeleopSettings:
    """How a human trial plays. Times in ms unless named otherwise.

    `strike_trigger`: "deflection" starts the strike when the stick leaves its centre by
    `strike_threshold` (and has settled or reached its rim), towards the angles it then points
    at; "button" starts it on a second launch press towards the held aim (the keyboard way);
    "auto" takes the active input's `preferred_trigger`.
    `speed_mode`: "direct" (the input's speed level) or "sweep" (the arcade mode: the level
    sweeps 0 -> 1 -> 0 every `sweep_period_s` and the launch press freezes it).
    Input staleness (the 100 ms timeout) is judged by each `InputSource` itself; a ball in
    flight survives an input gap up to `input_loss_abort_ms` (the arm is held meanwhile).
    `review_ms`: after a sensor outcome, the time the operator has to override it before the
    trial is saved (0 saves at once). Without a hit sensor (or with `use_hit_sensor` off) the
    operator labels every trial.
    """

    control_hz: float = 200.0
    strike_trigger: str = "auto"
    strike_threshold: float = 0.35
    settle_ms: float = 30.0
    speed_mode: str = "direct"
    sweep_period_s: float = 2.0
    review_ms: float = 1500.0
    result_timeout_ms: float = 4000.0
    reset_timeout_ms: float = 3000.0
    home_after_trial: bool = True
    use_hit_sensor: bool = True  # False: the operator labels every trial (sensor not trusted)
    # Longer than any window stall seen on a loaded 2-core machine (100-185 ms, issue 15) by
    # five times; and the ball has passed (≤ ~1 s) before it runs out for most trials, so a
    # long gap usually ends the trial through "ball passed" first.
    input_loss_abort_ms: float = 1000.0
    # A silence of the process feeding a heartbeat input (the window, for the keyboard) up to
    # this long is that process's stall, not a lost input: it only holds the arm, and neither
    # stops a swing nor gives a ball up (the keyboard steers no swing; the core, not the
    # window, feeds the robot's watchdog). 2.7 times the longest window stall measured under
    # load (185 ms, issue 15; 100-168 ms with the core apart, docs/busy-machine.md). Past it
    # the gap is handled as a lost input, recorded as `window_stalled`. 0: every lapse is lost.
    stall_allowance_ms: float = 500.0

    def __post_init__(self) -> None:
        if self.strike_trigger not in ("auto", "deflection", "button"):
            raise ValueError("strike_trigger must be auto, deflection or button")
        if self.speed_mode not in ("direct", "sweep"):
            raise ValueError("speed_mode must be direct or sweep")
        if not 20.0 <= self.control_hz <= 2000.0:
            raise ValueError("control_hz must be within 20..2000")
        if not 0.05 <= self.strike_threshold <= 0.95:
            raise ValueError("strike_threshold must be within 0.05..0.95")
        if not 100.0 <= self.input_loss_abort_ms <= 10_000.0:
            raise ValueError("input_loss_abort_ms must be within 100..10000")
        if not 0.0 <= self.stall_allowance_ms <= 10_000.0:
            raise ValueError("stall_allowance_ms must be within 0..10000")


@dataclass(frozen=True)
class SwingStop:
    """A swing stopped because the input was lost: the control ticks (`TeleopLoop.n_ticks`
    numbering) at which the loss was seen and the STOP was sent, and what the loss was."""

    tick_loss_seen: int
    tick_stop_sent: int
    cause: AbortCause
    reason: str
    n_attempts: int = 1  # > 1 when the robot did not acknowledge the first STOP


@dataclass(frozen=True)
class TeleopSnapshot:
    """Everything the GUI shows, as of `t_s` (host monotonic). Immutable: safe across threads."""

    t_s: float
    state: str
    message: str
    speed: float
    arm_x: float
    arm_y: float
    aim_theta1_deg: float
    aim_theta2_deg: float
    input_name: str
    input_state: str
    is_input_ok: bool
    input_reason: str
    input_age_ms: float
    robot_state: RobotState | None
    is_robot_connected: bool
    has_hit_sensor: bool
    is_stop_latched: bool
    stop_reason: str
    strike_trigger: str
    countdown_s: float | None
    pending_outcome: str | None
    is_label_needed: bool
    session_id: str | None
    is_practice: bool
    quota: int
    n_valid: int
    trials: tuple[TrialRecord, ...]
    loop_hz: float
    command_latency_p99_ms: float | None
    last_error: str
    owner: str | None
    transitions: tuple[Transition, ...] = ()
    since_launch_s: float | None = None  # host time since the launch, during the trial
    is_ball_passed: bool = False  # the ball passed unstruck; a late strike still ends the trial
    # p99 of how late control ticks started against their schedule (None: no loop thread).
    loop_jitter_p99_ms: float | None = None
    input_gap_ms: float = 0.0  # how long the input has been lost (0 while it is fresh)
    is_arm_held: bool = False  # an input gap holds the arm: no new motion until it returns
    n_swing_stops: int = 0  # swings stopped because the input was lost (since the start)

    @property
    def is_session_active(self) -> bool:
        return self.session_id is not None or self.is_practice

    @property
    def is_mid_trial(self) -> bool:
        return self.state in TRIAL_STATES
