"""What crosses between the window and the control core: the message shapes, the closed set of
targets, the state the core pushes, and how errors cross.

Every message is one JSON array (`core_codec`: plain values, each rebuilt as its declared type;
nothing is ever unpickled), sent as one message on the private channel (`core_channel`):
- window -> core, first: `["start", CoreOptions]`, answered by `["ready", pid]`;
- window -> core: `["call", id, target, method, [args], {kwargs}]`, answered by
  `["reply", id, true, value]` or `["reply", id, false, error]`; `["cast", 0, ...]` is a call
  nobody waits for (key events, heartbeats);
- core -> window: `["push", kind, payload]`, the state the window shows, at `PUSH_HZ`.
The calls each target accepts, with their argument and return types, are declared once in
`core_surface`. docs/architecture.md describes the process map and these messages in words.
"""

from __future__ import annotations

import enum
import json
from dataclasses import dataclass
from typing import Any

from robota_gui.core.core_codec import WireTypeError, converter
from robota_gui.inputs.interface import InputError, InputSample
from robota_gui.inputs.mapping import MappingProfile
from robota_gui.inputs.pygame_joystick import JoystickInfo
from robota_gui.robot.interface import (
    LinkStats,
    RobotError,
    RobotEvent,
    RobotIdentity,
    RobotState,
)
from robota_gui.storage import StorageError, TrialRecord
from robota_gui.teleop import TeleopSnapshot

#: How often the core pushes its state to the window (the window paints at 30 Hz at most).
PUSH_HZ = 50.0
#: The longest message either side reads. A session's trials are far below it; a peer that
#: sends more is cut off (its channel is then closed, as if it had gone).
MAX_MESSAGE_BYTES = 64 * 1024 * 1024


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


class Kind(enum.StrEnum):
    """The first item of every message."""

    START = "start"
    READY = "ready"
    CALL = "call"
    CAST = "cast"
    REPLY = "reply"
    PUSH = "push"


_KINDS = frozenset(kind.value for kind in Kind)


class PushKind(enum.StrEnum):
    """What the core pushes: `STATUS` every tick, the others when they change."""

    STATUS = "status"  # CoreStatus
    TELEOP = "teleop"  # TeleopSnapshot with trials=() (they come as TRIALS)
    TRIALS = "trials"  # tuple[TrialRecord, ...] of the running session
    EVENTS = "events"  # tuple[RobotEvent, ...] since the last push
    PROBLEM = "problem"  # str: a fault in the core, in words
    #: (trial id, speed, delay ms, θ1, θ2): a scripted trial about to go out, sent before it
    #: does, so that a core that dies mid-trial leaves its window the id to reconcile by.
    IN_FLIGHT = "in_flight"


class CoreGone(RobotError):
    """The control core process is not there (it died, or the window lost its link to it)."""

    def __init__(self, message: str = "The control core is not running (restarting).") -> None:
        super().__init__("link_lost", message)

    def __reduce__(self) -> tuple:
        return (CoreGone, (self.message,))


class MessageError(ValueError):
    """A message that is not one of the shapes above (not JSON, a pickle, a wrong shape)."""


@dataclass(frozen=True)
class JoystickStatus:
    name: str
    state: str
    devices: tuple[JoystickInfo, ...]
    latest: InputSample
    profile: MappingProfile | None
    pump_hz: float


@dataclass(frozen=True)
class CoreStatus:
    """What the window shows of the core's devices, as of `t_s` (core's monotonic clock)."""

    t_s: float
    port: str
    is_connected: bool
    identity: RobotIdentity | None
    latest_state: RobotState | None
    stats: LinkStats | None
    has_robot: bool
    has_simulator: bool
    owner: str | None
    active_input: str  # "keyboard" or "joystick"
    joystick: JoystickStatus | None
    pid: int


#: The declared type of each push's payload.
PUSH_TYPES: dict[PushKind, Any] = {
    PushKind.STATUS: CoreStatus,
    PushKind.TELEOP: TeleopSnapshot,
    PushKind.TRIALS: tuple[TrialRecord, ...],
    PushKind.EVENTS: tuple[RobotEvent, ...],
    PushKind.PROBLEM: str,
    PushKind.IN_FLIGHT: tuple[int, float, float, float, float],
}
_PUSH_CONVERTERS = {kind: converter(tp) for kind, tp in PUSH_TYPES.items()}


_ENCODER = json.JSONEncoder(separators=(",", ":"))  # one encoder: json.dumps makes one a call


def dumps(message: list[Any]) -> bytes:
    """One message (already plain values) as the bytes sent."""
    return _ENCODER.encode(message).encode("utf-8")


def loads(data: bytes) -> list[Any]:
    """The bytes received as a message: a JSON array led by a known kind, or MessageError."""
    try:
        message = json.loads(data)
    except (ValueError, RecursionError) as exc:  # not JSON (a pickle is not), or too deep
        raise MessageError(f"not a JSON message ({len(data)} bytes: {data[:16]!r}...)") from exc
    if not isinstance(message, list) or not message or message[0] not in _KINDS:
        raise MessageError(f"not a message of the control core's: {str(message)[:80]}")
    return message


def encode_push(kind: PushKind, payload: Any) -> bytes:
    return dumps([Kind.PUSH, kind, _PUSH_CONVERTERS[kind].encode(payload)])


def decode_push(kind: Any, payload: Any) -> tuple[PushKind, Any]:
    try:
        push = PushKind(kind)
    except ValueError:
        raise MessageError(f"an unknown push {kind!r}") from None
    return push, _PUSH_CONVERTERS[push].decode(payload)


# ----- errors ------------------------------------------------------------------------------------
#: The exceptions that cross as themselves; any other crosses as the nearest of these it
#: derives from (a ConfigError as a ValueError), with its own words.
_ERRORS: dict[str, type[BaseException]] = {
    cls.__name__: cls
    for cls in (
        CoreGone,
        RobotError,
        StorageError,
        InputError,
        WireTypeError,
        PermissionError,
        TimeoutError,
        FileNotFoundError,
        OSError,
        KeyError,
        IndexError,
        LookupError,
        NotImplementedError,
        ValueError,
        TypeError,
        AttributeError,
        RuntimeError,
    )
}


def encode_error(exc: BaseException) -> dict[str, Any]:
    """`exc` as plain data: its kind, its words, and a RobotError's code and refusal."""
    name = next(
        (c.__name__ for c in type(exc).__mro__ if _ERRORS.get(c.__name__) is c), "RuntimeError"
    )
    if isinstance(exc, RobotError):
        words = exc.message
    elif isinstance(exc, KeyError) and len(exc.args) == 1:
        words = str(exc.args[0])
    else:
        words = str(exc)
    if name == "RuntimeError" and type(exc) is not RuntimeError:
        words = f"{type(exc).__name__}: {words}"
    plain: dict[str, Any] = {"type": name, "message": words}
    if isinstance(exc, RobotError):
        plain.update(code=str(exc.code), refusal=str(exc.refusal))
    return plain


def decode_error(plain: Any) -> BaseException:
    """The exception `encode_error` described (a RuntimeError for anything unreadable)."""
    if not isinstance(plain, dict) or not isinstance(plain.get("message"), str):
        return RuntimeError(f"the control core sent an unreadable error: {str(plain)[:200]}")
    words = plain["message"]
    cls = _ERRORS.get(str(plain.get("type")), RuntimeError)
    if cls is CoreGone:
        return CoreGone(words)
    if cls is RobotError:
        return RobotError(
            str(plain.get("code", "rejected")), words, refusal=str(plain.get("refusal", ""))
        )
    return cls(words)
