"""What crosses between the window and the control core: the message shapes, the closed set of
targets and the pushes (the calls each target accepts are declared in `core_surface`).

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


class CoreGone(RobotError):
    """The control core process is not there (it died, or the window lost its link to it)."""

    def __init__(self, message: str = "The control core is not running (restarting).") -> None:
        super().__init__("link_lost", message)

    def __reduce__(self) -> tuple:
        return (CoreGone, (self.message,))
