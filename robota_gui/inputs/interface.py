"""The `InputSource` protocol and the values that cross it: `InputSample`, `InputEvent`.

No device code here; joystick, keyboard and scripted sources all implement this protocol, so the
teleop loop polls any of them the same way.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

#: Kinds of `InputEvent`. Edges that must not be lost between two polls of `latest()`.
EVENT_KINDS = (
    "launch",  # launch pressed; data: speed (the level at the moment of the press)
    "stop",  # stop pressed (abort the trial, hold the arm)
    "label_hit",  # operator says the last trial hit
    "label_miss",  # operator says the last trial missed
    "device_added",  # data: name, guid, instance_id, is_active
    "device_removed",  # data: name, guid, instance_id, was_active
    "profile_error",  # a mapping profile file could not be used; data: message
)


class StrikeTrigger(enum.StrEnum):
    """How a source's volunteer starts the strike best (`InputSource.preferred_trigger`)."""

    DEFLECTION = "deflection"  # push the stick: the strike starts towards where it points
    BUTTON = "button"  # aim, then press launch again (keys cannot push a stick smoothly)


#: Default age after which input counts as lost (the issue's 100 ms; TeleopConfig.input_timeout_ms).
DEFAULT_TIMEOUT_MS = 100.0


class InputError(RuntimeError):
    """An input device problem explained in words an operator can act on."""


@dataclass(frozen=True)
class InputSample:
    """What an input source says the operator wants, right now.

    Contract for the teleop loop:

    - Move the arm only while `is_motion_allowed` is True. When it is False (input older than the
      timeout, device removed, deadman released, stop held, not started) the loop must send
      "stop motion" and must never repeat an earlier command. `reason` says why in words.
    - `arm_x`, `arm_y` are stick *positions* in [-1, 1] after neutral calibration, deadzone and
      inversion (+x = right, +y = up/away from the operator). Teleop maps them linearly onto the
      theta1/theta2 ranges. A keyboard integrates arrow presses into a position that holds when
      the keys are released. They keep their last values while motion is not allowed (for the live
      view only).
    - `speed` is the launch-speed level in [0, 1] (the paper's colour bar, "Learning from Failed
      Demonstrations in Unreliable Systems", section I-A). It is always a number: sources that
      change it by increments (keys, buttons) integrate the increments themselves.
    - `t_s` is host monotonic time (`time.monotonic()` unless a clock was injected) at which the
      device state was last read: for a joystick the latest SDL pump that saw the device, for a
      keyboard the latest key event or GUI heartbeat. Staleness is judged against it.
    """

    t_s: float
    arm_x: float
    arm_y: float
    speed: float
    is_motion_allowed: bool
    reason: str = ""
    is_deadman_held: bool = False
    is_deadman_required: bool = False
    source: str = ""
    raw_axes: tuple[float, ...] = ()
    raw_buttons: tuple[bool, ...] = ()
    raw_hats: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class InputEvent:
    """An edge: `kind` is one of EVENT_KINDS; `t_s` host monotonic time it happened."""

    kind: str
    t_s: float
    source: str = ""
    data: Mapping[str, object] = field(default_factory=dict)


@runtime_checkable
class InputSource(Protocol):
    """A source of operator input polled by the teleop loop (at 200 Hz).

    Threads: `latest()` and `drain_events()` may be called from any thread and never block on
    I/O; the source gathers input on its own thread (joystick) or from the thread that feeds it
    (keyboard: the Qt GUI thread). Errors: `start()` raises `InputError` with a plain-language
    message when the device layer cannot be used; after that, device trouble is reported through
    `latest().reason`, `state` and events, never by raising.
    """

    @property
    def name(self) -> str:
        """Short human name, e.g. "Keyboard" or the joystick's product name."""

    @property
    def state(self) -> str:
        """One line for the status bar: what is connected, what is wrong."""

    @property
    def preferred_trigger(self) -> StrikeTrigger:
        """How the strike starts when the teleop setting is "auto" (a constant per source)."""

    def start(self) -> None:
        """Begin gathering input. Idempotent."""

    def stop(self) -> None:
        """Stop gathering input and release the device. Idempotent."""

    def latest(self) -> InputSample:
        """The newest sample, with `is_motion_allowed` judged against the clock *now*."""

    def drain_events(self) -> list[InputEvent]:
        """Every event since the previous call, oldest first (each is returned once)."""
