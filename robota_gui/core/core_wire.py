"""What crosses between the window and the control core: the message shapes, the closed set of
targets, and the calls each target accepts (anything else is refused, by name).

Messages are pickled tuples over an authenticated local `multiprocessing.connection`:
- window -> core: `("call", call_id, target, method, args, kwargs)`, answered by
  `("reply", call_id, ok, value_or_error)`; `("cast", 0, target, method, args, kwargs)` is a
  call nobody waits for (key events, heartbeats);
- core -> window: `("push", kind, payload)`, the state the window shows, at `PUSH_HZ`.
docs/architecture.md describes the process map and these messages in words.
"""

from __future__ import annotations

import enum

from robota_gui.robot.interface import RobotError

#: How often the core pushes its state to the window (the window paints at 30 Hz at most).
PUSH_HZ = 50.0


class Target(enum.StrEnum):
    """The core objects a window may call."""

    CORE = "core"
    CONNECTION = "connection"
    ROBOT = "robot"
    SIMULATOR = "simulator"
    TELEOP = "teleop"
    KEYBOARD = "keyboard"
    JOYSTICK = "joystick"
    ARBITER = "arbiter"
    WRITERS = "writers"
    VIRTUAL_PAD = "virtual_pad"  # an SDL virtual pad plugged into the core's joystick layer


class PushKind(enum.StrEnum):
    """What the core pushes: `STATUS` every tick, the others when they change."""

    STATUS = "status"  # CoreStatus
    TELEOP = "teleop"  # TeleopSnapshot with trials=() (they come as TRIALS)
    TRIALS = "trials"  # tuple[TrialRecord, ...] of the running session
    EVENTS = "events"  # list[RobotEvent] since the last push
    PROBLEM = "problem"  # str: a fault in the core, in words


#: The calls each target accepts. A name not listed here is refused with an error.
ALLOWED_CALLS: dict[Target, frozenset[str]] = {
    Target.CORE: frozenset({"ping", "problems", "shutdown"}),
    Target.CONNECTION: frozenset({"connect", "disconnect"}),
    Target.ROBOT: frozenset(
        {
            "home",
            "stream_setpoint",
            "stop_motion",
            "launch",
            "start_strike",
            "run_trial",
            "emergency_stop",
            "reset_stop",
            "query_state",
            "set_telemetry_rate",
            "stats",
            "maintenance",
        }
    ),
    Target.SIMULATOR: frozenset(
        {
            "reboot",
            "trip_watchdog",
            "press_estop_button",
            "maintenance",
            "set_faults",
            "stats",
            "replay_launches",
            "disconnect",
            "restore",
        }
    ),
    Target.TELEOP: frozenset(
        {
            "start_session",
            "end_session",
            "label",
            "hold_review",
            "accept_outcome",
            "discard",
            "emergency_stop",
            "reset_stop",
            "set_active_input",
            "set_settings",
        }
    ),
    Target.KEYBOARD: frozenset({"press", "release", "release_all", "heartbeat", "set_bindings"}),
    Target.JOYSTICK: frozenset({"select_device", "set_profile", "calibrate_neutral"}),
    Target.ARBITER: frozenset({"acquire", "release"}),
    Target.WRITERS: frozenset({"create", "resume", "finish"}),
    Target.VIRTUAL_PAD: frozenset({"attach", "set_axis", "set_button", "set_hat", "detach"}),
}


class CoreGone(RobotError):
    """The control core process is not there (it died, or the window lost its link to it)."""

    def __init__(self, message: str = "The control core is not running (restarting).") -> None:
        super().__init__("link_lost", message)

    def __reduce__(self) -> tuple:
        return (CoreGone, (self.message,))
