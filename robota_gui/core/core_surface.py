"""The one declaration of what crosses between the window and the control core.

Each target of the core has a `Protocol` class here. Every public name of the in-process
objects it stands for (`mirrors`) carries one marker:
- `@remote(...)`: the window may call it over the channel. Its signature here is the call's
  declared signature: the window's proxies are generated from it (`proxy_class`), the core
  accepts exactly these calls (`ALLOWED_CALLS`), and both sides check every argument and every
  return value against its annotations (`core_codec`);
- `@local(why)`: the window's facade answers it without asking the core (from the pushed state,
  or in the window itself);
- `@core_only(why)`: it stays in the core; the window's facade does not offer it.
`surface_problems` says where a surface, its facade and the core's handlers disagree; the
surface test runs it on every target, so a method added to a mirrored class fails a test until
it is declared.

Over 800 lines on purpose: it is the declaration itself, every target's calls with their
types in one place, so that a reviewer sees all that may cross in one file.
"""

from __future__ import annotations

import enum
import functools
import inspect
import logging
import typing
from collections.abc import Callable, Iterable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal, Protocol, TypeAlias, TypeVar

from robota_gui.core.control_core import WriterTable
from robota_gui.core.core_codec import check_crosses, converter
from robota_gui.core.core_wire import Target
from robota_gui.inputs.keyboard_input import KeyBindings, KeyboardInput
from robota_gui.inputs.mapping import MappingProfile
from robota_gui.inputs.pygame_joystick import PygameJoystick
from robota_gui.inputs.virtual_joystick import VirtualJoystick
from robota_gui.robot.connection import RobotConnection
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.robot.interface import LinkStats, Robot, RobotIdentity, RobotState
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import SimFaults, SimulatorHandle
from robota_gui.storage import SessionMeta, SessionWriter, TrialRecord
from robota_gui.teleop import SessionEndCause, TeleopLoop

log = logging.getLogger(__name__)

F = TypeVar("F", bound=Callable[..., Any])
#: A remote call declared by assignment (`exported(...)`): annotated, as a Protocol's members
#: must be.
Exported: TypeAlias = Callable[..., Any]


class Lane(enum.Enum):
    """Where the core carries a call out."""

    IMMEDIATE = "reader"  # on the reader thread at once: never blocks (keys, the STOP, ping)
    ORDERED = "ordered"  # one worker, in the order sent: what a tab asks of a session
    POOL = "pool"  # a pool: calls that may wait on the robot (a handshake, a trial)


class Mode(enum.Enum):
    """How the window's proxy waits."""

    CALL = "call"  # blocks until the core answered; returns the value or raises its error
    REQUEST = "request"  # returns a Future at once; a failure is logged if nobody looks
    CAST = "cast"  # sends and forgets (no answer comes back)


@dataclass(frozen=True)
class Remote:
    mode: Mode = Mode.CALL
    lane: Lane | None = None  # None: the surface's `lane`
    wait_s: float = 30.0  # how long a CALL waits for the answer ...
    wait_arg: str = ""  # ... plus the value of this argument (a call with its own timeout)
    differs: str = ""  # why the call's signature is not the mirrored method's


#: The marker of each marked function: (kind, marker), kind "remote", "local" or "core_only".
#: Kept here rather than on the functions, so that a name marked twice is refused at once.
_MARKS: dict[Callable[..., Any], tuple[str, Any]] = {}


def _mark(fn: F, kind: str, marker: Any) -> F:
    if fn in _MARKS:
        raise TypeError(f"{fn.__qualname__} is marked more than once")
    _MARKS[fn] = (kind, marker)
    return fn


def remote(
    *,
    mode: Mode = Mode.CALL,
    lane: Lane | None = None,
    wait_s: float = 30.0,
    wait_arg: str = "",
    differs: str = "",
) -> Callable[[F], F]:
    """Mark a method the window may call over the channel."""
    return lambda fn: _mark(fn, "remote", Remote(mode, lane, wait_s, wait_arg, differs))


def local(why: str) -> Callable[[F], F]:
    """Mark a name the window's facade answers itself (it must have it)."""
    return lambda fn: _mark(fn, "local", why)


def core_only(why: str) -> Callable[[F], F]:
    """Mark a name of a mirrored class that stays in the core (the facade need not have it)."""
    return lambda fn: _mark(fn, "core_only", why)


def exported(
    fn: Callable[..., Any],
    *,
    mode: Mode = Mode.CALL,
    lane: Lane | None = None,
    wait_s: float = 30.0,
    wait_arg: str = "",
) -> Callable[..., Any]:
    """A remote call declared by the mirrored method itself (`exported(Robot.launch)`): its
    signature and annotations are that method's, so the two cannot drift apart."""

    @functools.wraps(fn)
    def stub(*args: Any, **kwargs: Any) -> Any:
        raise NotImplementedError("a declaration, never called")

    return remote(mode=mode, lane=lane, wait_s=wait_s, wait_arg=wait_arg)(stub)


# ----- the surfaces ------------------------------------------------------------------------------
# The stubs' bodies are never run: a surface is a declaration. Local and core-only names are
# declared as stubs too, so that each public name has one line that says where it lives.


class CoreCalls(Protocol):
    """The core process itself."""

    target: ClassVar[Target | None] = Target.CORE
    lane: ClassVar[Lane] = Lane.IMMEDIATE
    mirrors: ClassVar[tuple[type, ...]] = ()

    @remote()
    def ping(self) -> str: ...

    @remote()
    def problems(self) -> list[str]:
        """Start-up problems in words (a joystick layer that could not start...)."""

    @remote(wait_s=5.0)
    def shutdown(self) -> None:
        """End the work as the operator would (a trial in flight is saved), then exit."""


class ConnectionCalls(Protocol):
    """The core's `RobotConnection`."""

    target: ClassVar[Target | None] = Target.CONNECTION
    lane: ClassVar[Lane] = Lane.POOL
    mirrors: ClassVar[tuple[type, ...]] = (RobotConnection,)

    # A handshake may take several retries (docs/protocol.md section 4).
    connect: Exported = exported(RobotConnection.connect, wait_s=60.0)
    disconnect: Exported = exported(RobotConnection.disconnect)

    @local("the same as disconnect")
    def close(self) -> None: ...

    @local("from the pushed state (RobotConnection's attribute)")
    def port(self) -> str: ...

    @local("from the pushed state")
    def is_connected(self) -> bool: ...

    @local("the core link's: a restarted core is being connected back to the robot")
    def is_reconnecting(self) -> bool: ...

    @local("the core link's: why a restarted core could not connect back (empty: it did)")
    def reconnect_error(self) -> str: ...

    @local("from the pushed state: the facade's robot while the core has one")
    def robot(self) -> Any: ...

    @local("from the pushed state: the facade's simulator while the core has one")
    def simulator(self) -> Any: ...

    @local("the robot events the core pushes")
    def subscribe(self, callback: Callable[..., None]) -> Callable[[], None]: ...


class RobotCalls(Protocol):
    """The core's robot (`SerialRobot`, the `Robot` protocol)."""

    target: ClassVar[Target | None] = Target.ROBOT
    lane: ClassVar[Lane] = Lane.POOL
    mirrors: ClassVar[tuple[type, ...]] = (Robot, SerialRobot)

    home: Exported = exported(Robot.home)
    stream_setpoint: Exported = exported(Robot.stream_setpoint)
    stop_motion: Exported = exported(Robot.stop_motion)
    launch: Exported = exported(Robot.launch)
    start_strike: Exported = exported(Robot.start_strike)
    # The core's driver has its own timeout and reconciliation; the window's wait only guards
    # against a core that went away in the middle (then CoreGone, a RobotError, is raised).
    run_trial: Exported = exported(Robot.run_trial, wait_s=30.0, wait_arg="timeout_s")
    # A trial an earlier core sent (it died mid-trial): the robot's record of it, by its id.
    reconcile_trial: Exported = exported(
        SerialRobot.reconcile_trial, wait_s=30.0, wait_arg="timeout_s"
    )
    emergency_stop: Exported = exported(Robot.emergency_stop)
    reset_stop: Exported = exported(Robot.reset_stop)
    query_state: Exported = exported(Robot.query_state)
    set_telemetry_rate: Exported = exported(Robot.set_telemetry_rate)
    maintenance: Exported = exported(Robot.maintenance)

    @local("from the pushed state")
    def identity(self) -> RobotIdentity | None: ...

    @local("from the pushed state")
    def is_connected(self) -> bool: ...

    @local("from the pushed state (never blocks)")
    def latest_state(self) -> RobotState | None: ...

    @local("from the pushed state (never blocks)")
    def stats(self) -> LinkStats: ...

    @local("the robot events the core pushes")
    def subscribe(self, callback: Callable[..., None]) -> Callable[[], None]: ...

    @local("through the core's connection (connection.connect)")
    def connect(self) -> RobotIdentity: ...

    @local("through the core's connection (connection.disconnect)")
    def disconnect(self) -> None: ...

    @core_only("the driver's own latch; the window reads is_estopped from the pushed state")
    def is_estop_latched(self) -> bool: ...

    @core_only("the core announces it before each run_trial (PushKind.IN_FLIGHT)")
    def next_trial_id(self) -> int: ...

    @core_only("the teleop loop's telemetry history, in the core")
    def recent_states(self, after_t_robot_ms: float | None = None) -> list[RobotState]: ...


class SimulatorCalls(Protocol):
    """The built-in simulator in the core: its fault-injection buttons."""

    target: ClassVar[Target | None] = Target.SIMULATOR
    lane: ClassVar[Lane] = Lane.POOL
    mirrors: ClassVar[tuple[type, ...]] = (SimulatorHandle,)

    reboot: Exported = exported(SimulatorHandle.reboot)
    trip_watchdog: Exported = exported(SimulatorHandle.trip_watchdog)
    press_estop_button: Exported = exported(SimulatorHandle.press_estop_button)
    maintenance: Exported = exported(SimulatorHandle.maintenance)
    disconnect: Exported = exported(SimulatorHandle.disconnect)
    restore: Exported = exported(SimulatorHandle.restore)
    set_faults: Exported = exported(SimulatorHandle.set_faults)
    stats: Exported = exported(SimulatorHandle.stats)

    # Sent as it is given (no function crosses): the core replays it on its simulator.
    @remote(wait_s=120.0, differs="the trials cross as a tuple of plain values")
    def replay_launches(
        self, trials: tuple[tuple[float, tuple[float, float, float] | None], ...]
    ) -> None: ...

    @core_only("ground truth of the physics, for evaluation in the core's process only")
    def physics(self) -> Any: ...

    @core_only("read back from set_faults")
    def faults(self) -> SimFaults: ...

    @core_only("runs a function on the firmware: code, which never crosses")
    def call(self, fn: Callable[..., Any]) -> Any: ...

    @core_only("the core closes its simulator with its connection")
    def close(self) -> None: ...


class TeleopCalls(Protocol):
    """The core's `TeleopLoop`: the same requests; `snapshot()` from the pushed state."""

    target: ClassVar[Target | None] = Target.TELEOP
    lane: ClassVar[Lane] = Lane.ORDERED
    mirrors: ClassVar[tuple[type, ...]] = (TeleopLoop,)

    @remote(differs="a session writer crosses as its handle (RemoteSessionWriter.handle)")
    def start_session(
        self, handle: int | None, quota: int = 20, previous: tuple[TrialRecord, ...] = ()
    ) -> None: ...

    @remote(mode=Mode.REQUEST, differs="waiting is the window's; the answer says if it ended")
    def end_session(
        self, timeout_s: float = 5.0, cause: SessionEndCause = SessionEndCause.OPERATOR
    ) -> bool: ...

    @remote(mode=Mode.REQUEST)
    def label(self, outcome: Literal["hit", "miss"], reason: str = "") -> None: ...

    hold_review: Exported = exported(TeleopLoop.hold_review, mode=Mode.REQUEST)
    accept_outcome: Exported = exported(TeleopLoop.accept_outcome, mode=Mode.REQUEST)

    @remote(mode=Mode.REQUEST)
    def discard(self, trial_index: int, reason: str) -> None: ...

    # The STOP must not wait behind a handshake or a trial.
    @remote(mode=Mode.REQUEST, lane=Lane.IMMEDIATE)
    def emergency_stop(self, reason: str = "STOP pressed") -> None: ...

    @remote(mode=Mode.REQUEST)
    def reset_stop(self) -> None: ...

    @remote(mode=Mode.REQUEST, differs="the input crosses by its kind")
    def set_active_input(self, kind: Literal["keyboard", "joystick"]) -> None: ...

    set_settings: Exported = exported(TeleopLoop.set_settings, mode=Mode.REQUEST)

    @local("from the pushed state")
    def snapshot(self) -> Any: ...

    @local("from the pushed state, or the input just chosen")
    def active_input(self) -> Any: ...

    @local("the window's keyboard and joystick facades")
    def inputs(self) -> tuple[Any, ...]: ...

    @local("the loop runs as long as the core does")
    def is_running(self) -> bool: ...

    @local("the loop runs as long as the core does (nothing to start)")
    def start(self) -> None: ...

    @local("the loop runs as long as the core does (nothing to stop)")
    def stop(self) -> None: ...

    @core_only("one tick of the loop, for tests of the loop itself")
    def step(self) -> Any: ...

    @core_only("scripted trials, for tests and benchmarks of the loop itself")
    def run_trials(self, n: int, timeout_s: float = 60.0) -> list[TrialRecord]: ...

    @core_only("the loop's figures; the snapshot carries their summary")
    def command_latencies_ms(self) -> list[float]: ...

    @core_only("the loop's figures; the snapshot carries their count")
    def swing_stops(self) -> list[Any]: ...

    @core_only("the loop's figures")
    def n_ticks(self) -> int: ...


class KeyboardCalls(Protocol):
    """The core's keyboard, which the control loop reads: the window sends it every key and
    heartbeat, and keeps its own copy of the key state for its drawing."""

    target: ClassVar[Target | None] = Target.KEYBOARD
    lane: ClassVar[Lane] = Lane.IMMEDIATE
    mirrors: ClassVar[tuple[type, ...]] = (KeyboardInput,)

    # Whether the key state changed (KeyboardInput's answer; a cast's answer goes nowhere).
    @remote(mode=Mode.CAST)
    def press(self, key: str) -> bool: ...

    @remote(mode=Mode.CAST)
    def release(self, key: str) -> bool: ...

    @remote(mode=Mode.CAST)
    def release_all(self) -> None: ...

    @remote(mode=Mode.CAST)
    def heartbeat(self) -> None: ...

    @remote(mode=Mode.CAST, differs="the setter of the bindings property")
    def set_bindings(self, bindings: KeyBindings) -> None: ...

    @local("the window's copy (set_bindings sends it to the core)")
    def bindings(self) -> KeyBindings: ...

    @local("the window's copy of the key state")
    def latest(self) -> Any: ...

    @local("the window's copy of the key state")
    def held_keys(self) -> tuple[str, ...]: ...

    @local("the window's copy of the key state")
    def drain_events(self) -> list[Any]: ...

    @local("the window's copy")
    def name(self) -> str: ...

    @local("the window's copy")
    def state(self) -> str: ...

    @local("the window's copy")
    def preferred_trigger(self) -> Any: ...

    @local("the window's copy")
    def start(self) -> None: ...

    @local("the window's copy")
    def stop(self) -> None: ...


class JoystickCalls(Protocol):
    """The core's joystick layer (pygame runs in the core, so a stalled window cannot hide an
    unplug from the control loop)."""

    target: ClassVar[Target | None] = Target.JOYSTICK
    lane: ClassVar[Lane] = Lane.ORDERED
    mirrors: ClassVar[tuple[type, ...]] = (PygameJoystick,)

    select_device: Exported = exported(PygameJoystick.select_device)
    set_profile: Exported = exported(PygameJoystick.set_profile)
    calibrate_neutral: Exported = exported(PygameJoystick.calibrate_neutral)

    @local("from the pushed state")
    def name(self) -> str: ...

    @local("from the pushed state")
    def state(self) -> str: ...

    @local("from the pushed state")
    def is_running(self) -> bool: ...

    @local("from the pushed state")
    def profile(self) -> MappingProfile | None: ...

    @local("from the pushed state")
    def pump_hz(self) -> float: ...

    @local("from the pushed state")
    def devices(self) -> tuple[Any, ...]: ...

    @local("from the pushed state")
    def latest(self) -> Any: ...

    @local("from the pushed state")
    def preferred_trigger(self) -> Any: ...

    @local("events are the control loop's, in the core: none in the window")
    def drain_events(self) -> list[Any]: ...

    @local("the layer runs as long as the core does")
    def start(self) -> None: ...

    @local("the layer runs as long as the core does")
    def stop(self) -> None: ...

    @local("a RemoteVirtualPad, through the virtual_pad target")
    def attach_virtual_pad(self, n_axes: int = 6, n_buttons: int = 12, **kwargs: Any) -> Any: ...

    @core_only("runs a function on the SDL thread: code, which never crosses")
    def call_in_sdl_thread(self, fn: Callable[..., Any], timeout_s: float = 5.0) -> Any: ...


class VirtualPadCalls(Protocol):
    """An SDL virtual pad plugged into the core's joystick layer (tests, demos, benchmarks);
    the window names it by the handle `attach` gave."""

    target: ClassVar[Target | None] = Target.VIRTUAL_PAD
    lane: ClassVar[Lane] = Lane.ORDERED
    mirrors: ClassVar[tuple[type, ...]] = (VirtualJoystick,)

    @remote(differs="returns (handle, SDL instance id); the SDL thread is the core's")
    def attach(
        self,
        n_axes: int = 6,
        n_buttons: int = 12,
        *,
        name: str = "Robota Virtual Pad",
        n_hats: int = 0,
        vendor_id: int = 0,
        product_id: int = 0,
        is_gamepad: bool = False,
    ) -> tuple[int, int]: ...

    @remote(differs="the pad crosses as its handle")
    def set_axis(self, handle: int, axis: int, value: float) -> None: ...

    @remote(differs="the pad crosses as its handle")
    def set_button(self, handle: int, button: int, is_pressed: bool) -> None: ...

    @remote(differs="the pad crosses as its handle")
    def set_hat(self, handle: int, hat: int, x: int, y: int) -> None: ...

    @remote(differs="the pad crosses as its handle")
    def detach(self, handle: int) -> None: ...

    @local("the facade knows whether it detached")
    def is_attached(self) -> bool: ...


class ArbiterCalls(Protocol):
    """The core's `ControlArbiter`: who drives the robot is decided in one place, there."""

    target: ClassVar[Target | None] = Target.ARBITER
    lane: ClassVar[Lane] = Lane.ORDERED
    mirrors: ClassVar[tuple[type, ...]] = (ControlArbiter,)

    acquire: Exported = exported(ControlArbiter.acquire)
    release: Exported = exported(ControlArbiter.release)

    @local("from the pushed state")
    def owner(self) -> str | None: ...

    @local("acquire and release, around a block")
    def lease(self, who: str) -> Any: ...


class WritersCalls(Protocol):
    """The human-session writers the core holds (`WriterTable`); the window names each by its
    handle (`RemoteSessionWriter`)."""

    target: ClassVar[Target | None] = Target.WRITERS
    lane: ClassVar[Lane] = Lane.ORDERED
    mirrors: ClassVar[tuple[type, ...]] = (WriterTable,)

    # The trial a dead core had in flight, recorded by the next core (CoreProcess._restore).
    record_lost_trial: Exported = exported(WriterTable.record_lost_trial)
    create: Exported = exported(WriterTable.create)
    resume: Exported = exported(WriterTable.resume)
    finish: Exported = exported(WriterTable.finish)

    @core_only("the core's own use: the teleop loop takes a writer by its handle")
    def get(self, handle: int) -> Any: ...

    @core_only("the core lets go of every writer when its window is gone")
    def release_all(self) -> None: ...


class SessionWriterView(Protocol):
    """A session writer held by the core, as the window sees it (`RemoteSessionWriter`): it
    has no calls of its own, `close` and `release` are `writers.finish`."""

    target: ClassVar[Target | None] = None
    lane: ClassVar[Lane] = Lane.ORDERED
    mirrors: ClassVar[tuple[type, ...]] = (SessionWriter,)

    @local("the core's name of the writer, from the create/resume answer")
    def handle(self) -> int: ...

    @local("from the create/resume answer")
    def meta(self) -> SessionMeta: ...

    @local("from the create/resume answer")
    def path(self) -> Path: ...

    @local("from the create/resume answer")
    def session_id(self) -> str: ...

    @local("the facade knows whether it finished")
    def is_closed(self) -> bool: ...

    @local("writers.finish(handle, keep_open=False)")
    def close(self) -> None: ...

    @local("writers.finish(handle, keep_open=True)")
    def release(self) -> None: ...

    @local("the core that held it was started again: the handle names nothing now")
    def is_orphaned(self) -> bool: ...

    @core_only("the control loop in the core writes the trials")
    def append_trial(self, **fields: Any) -> TrialRecord: ...

    @core_only("teleop.discard asks the core to")
    def discard(self, trial_index: int, reason: str) -> None: ...

    @core_only("the control loop in the core writes the samples")
    def write_samples(self, trial_index: int, **arrays: Any) -> str: ...

    @core_only("the core's writer counts")
    def next_trial_index(self) -> int: ...


#: Every surface, the ones with a target first.
SURFACES: tuple[type[Any], ...] = (
    CoreCalls,
    ConnectionCalls,
    RobotCalls,
    SimulatorCalls,
    TeleopCalls,
    KeyboardCalls,
    JoystickCalls,
    VirtualPadCalls,
    ArbiterCalls,
    WritersCalls,
    SessionWriterView,
)


# ----- what the declaration gives ----------------------------------------------------------------


class CallSpec:
    """One remote call: its declared signature, converters and options."""

    def __init__(self, surface: type[Any], stub: Callable[..., Any], options: Remote) -> None:
        self.surface = surface
        self.target: Target = surface.target
        self.name: str = stub.__name__
        self.stub = stub
        self.options = options
        self.mode = options.mode
        self.lane = options.lane or surface.lane
        signature = inspect.signature(stub)
        params = list(signature.parameters.values())[1:]  # without self
        self.signature = signature.replace(parameters=params)
        hints = typing.get_type_hints(stub)
        self.params: dict[str, tuple[inspect.Parameter, Any]] = {}
        for param in params:
            if param.name not in hints:
                raise TypeError(f"{self}: parameter {param.name} has no annotation")
            self.params[param.name] = (param, converter(hints[param.name]))
        self.returns = converter(hints.get("return", type(None)))
        self._hints = hints
        # The leading plain parameters (positional, or keyword by name), for the fast path of a
        # call made with positional arguments only: (name, (encode, decode)).
        self._positional: list[tuple[str, tuple[Callable[[Any], Any], Callable[[Any], Any]]]] = []
        self._n_required = 0
        for param in params:
            if param.kind not in (param.POSITIONAL_ONLY, param.POSITIONAL_OR_KEYWORD):
                break
            conv = self.params[param.name][1]
            self._positional.append((param.name, (conv.encode, conv.decode)))
            if param.default is param.empty:
                self._n_required = len(self._positional)
        if any(p.kind is p.KEYWORD_ONLY and p.default is p.empty for p in params):
            self._n_required = len(params) + 1  # a required keyword: never the fast path

    def __repr__(self) -> str:
        return f"{self.target}.{self.name}"

    def check_types(self) -> None:
        """Compile every converter deeply (raises TypeError for a type that cannot cross)."""
        for name, hint in self._hints.items():
            try:
                check_crosses(hint)
            except TypeError as exc:
                raise TypeError(f"{self} {name}: {exc}") from None

    def encode_args(self, args: tuple, kwargs: dict[str, Any]) -> tuple[list, dict[str, Any]]:
        """The arguments as plain values, checked against the declared signature (TypeError,
        in words, for a missing, extra or wrongly typed one)."""
        if not kwargs and self._n_required <= len(args) <= len(self._positional):
            return self._convert_positional(args, 0), {}  # the common case, without bind()
        return self._convert(self._bind(args, kwargs), "encode")

    def decode_args(self, args: Any, kwargs: Any) -> tuple[list, dict[str, Any]]:
        """The arguments a message carried, rebuilt as their declared types (TypeError)."""
        if type(args) is not list or type(kwargs) is not dict:
            raise TypeError(f"{self}: arguments must be a list and an object")
        if not kwargs and self._n_required <= len(args) <= len(self._positional):
            return self._convert_positional(args, 1), {}
        return self._convert(self._bind(args, kwargs), "decode")

    def _bind(self, args: Any, kwargs: dict[str, Any]) -> inspect.BoundArguments:
        try:
            return self.signature.bind(*args, **kwargs)
        except TypeError as exc:
            raise TypeError(f"{self}: {exc}") from None

    def _convert_positional(self, args: Any, how: int) -> list[Any]:
        out = []
        for (name, convert), value in zip(self._positional, args, strict=False):
            try:
                out.append(convert[how](value))
            except TypeError as exc:
                raise TypeError(f"{self} argument {name}: {exc}") from None
        return out

    def _convert(self, bound: inspect.BoundArguments, how: str) -> tuple[list, dict[str, Any]]:
        out_args: list[Any] = []
        out_kwargs: dict[str, Any] = {}
        for name, value in bound.arguments.items():
            param, conv = self.params[name]
            convert = getattr(conv, how)
            try:
                if param.kind is param.VAR_POSITIONAL:
                    out_args.extend(convert(v) for v in value)
                elif param.kind is param.VAR_KEYWORD:
                    out_kwargs.update({k: convert(v) for k, v in value.items()})
                elif param.kind is param.KEYWORD_ONLY:
                    out_kwargs[name] = convert(value)
                else:
                    out_args.append(convert(value))
            except TypeError as exc:
                raise TypeError(f"{self} argument {name}: {exc}") from None
        return out_args, out_kwargs

    def wait_s(self, args: tuple, kwargs: dict[str, Any]) -> float:
        """How long a CALL waits for its answer."""
        wait = self.options.wait_s
        if self.options.wait_arg:
            try:
                bound = self.signature.bind(*args, **kwargs)
                bound.apply_defaults()
                wait += float(bound.arguments[self.options.wait_arg])
            except (TypeError, ValueError, KeyError):
                pass
        return wait


def _markers(surface: type[Any]) -> Iterable[tuple[str, str, Any, Callable[..., Any]]]:
    """(name, kind, marker, stub) of each marked name, kind "remote", "local" or "core_only"
    (a surface derived from another has its marks, and may mark a name again)."""
    found: dict[str, tuple[str, str, Any, Callable[..., Any]]] = {}
    for klass in reversed(surface.__mro__):
        for name, stub in vars(klass).items():
            mark = _MARKS.get(stub) if callable(stub) else None
            if mark is not None:
                found[name] = (name, mark[0], mark[1], stub)
    return found.values()


@functools.cache
def calls_of(surface: type) -> dict[str, CallSpec]:
    """The remote calls a surface declares, by name."""
    return {
        name: CallSpec(surface, stub, marker)
        for name, kind, marker, stub in _markers(surface)
        if kind == "remote"
    }


def names_of(surface: type[Any], kind: str) -> dict[str, str]:
    """The names a surface marks `kind` ("local" or "core_only"), with their reasons."""
    return {name: marker for name, k, marker, _stub in _markers(surface) if k == kind}


#: The surface of each target.
SURFACE_OF: dict[Target, type] = {s.target: s for s in SURFACES if s.target is not None}
#: The calls the core accepts, by target and name (nothing else is accepted).
CALLS: dict[Target, dict[str, CallSpec]] = {t: calls_of(s) for t, s in SURFACE_OF.items()}
#: The same, as names: the allow-list docs/architecture.md shows.
ALLOWED_CALLS: dict[Target, frozenset[str]] = {t: frozenset(c) for t, c in CALLS.items()}


_CALLS_BY_TEXT: dict[str, dict[str, CallSpec]] = {str(t): c for t, c in CALLS.items()}


def spec_for(target: Any, method: Any) -> CallSpec:
    """The declared call `target.method`, or PermissionError in words."""
    calls = _CALLS_BY_TEXT.get(target) if isinstance(target, str) else None
    if calls is None:
        raise PermissionError(f"the control core has no target {str(target)[:40]!r}")
    spec = calls.get(method) if isinstance(method, str) else None
    if spec is None:
        raise PermissionError(f"the control core does not accept {target}.{str(method)[:40]}")
    return spec


# ----- proxies -----------------------------------------------------------------------------------


def _log_failure(spec: CallSpec) -> Callable[[Future[Any]], None]:
    def done(future: Future[Any]) -> None:
        exc = future.exception()
        if exc is not None:
            log.warning("%s failed in the control core: %s", spec, exc)

    return done


def _proxy_method(spec: CallSpec) -> Callable[..., Any]:
    def cast(self: Any, *args: Any, **kwargs: Any) -> None:
        self._link.cast_spec(spec, args, kwargs)

    def request(self: Any, *args: Any, **kwargs: Any) -> Future[Any]:
        future = self._link.request(spec, args, kwargs)
        future.add_done_callback(_log_failure(spec))
        return future

    def call(self: Any, *args: Any, **kwargs: Any) -> Any:
        future = self._link.request(spec, args, kwargs)
        return self._link.wait(future, spec, spec.wait_s(args, kwargs))

    method: Callable[..., Any] = {Mode.CAST: cast, Mode.REQUEST: request}.get(spec.mode, call)
    functools.update_wrapper(method, spec.stub)
    return method


@functools.cache
def proxy_class(surface: type) -> type:
    """A class with one method per remote call of `surface`, each calling the core through
    `self._link` (a `CoreProcess`): the window's facades derive from these."""
    namespace: dict[str, Any] = {
        name: _proxy_method(spec) for name, spec in calls_of(surface).items()
    }
    namespace["__doc__"] = f"The remote calls of {surface.__name__}, generated from it."
    namespace["__robota_surface__"] = surface
    return type(f"{surface.__name__.removesuffix('Calls')}Proxy", (), namespace)


# ----- checking ----------------------------------------------------------------------------------


def public_names(cls: type) -> set[str]:
    """The public methods and properties a class has (its own and inherited ones), and the
    public attributes its class body annotates (a facade's, set in `__init__`)."""
    names = {
        name
        for klass in cls.__mro__
        if klass.__module__.startswith("robota_gui.core")
        for name in vars(klass).get("__annotations__", {})
        if not name.startswith("_")
    }
    for name in dir(cls):
        if name.startswith("_"):
            continue
        member = inspect.getattr_static(cls, name)
        if callable(member) or isinstance(member, (property, classmethod, staticmethod)):
            names.add(name)
    return names


def _parameter_names(fn: Any) -> list[str] | None:
    if isinstance(fn, (classmethod, staticmethod)):
        fn = fn.__func__
    try:
        params = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):
        return None
    if params and params[0].name in ("self", "cls"):
        params = params[1:]
    return [p.name for p in params if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def surface_problems(
    surface: type[Any], facade: type | None, served: Callable[[str], bool] | None = None
) -> list[str]:
    """Where `surface`, the window's `facade` class and the core disagree, in words (empty
    when they agree). `served(name)` says whether the core has a handler of its own for a call;
    without one, the core calls the mirrored object's method of that name."""
    problems: list[str] = []
    declared_by: type = surface  # the cache's key (mypy: type[Any] might not be hashable)
    remote_calls = calls_of(declared_by)
    local_names = names_of(surface, "local")
    kept = names_of(surface, "core_only")
    declared = set(remote_calls) | set(local_names) | set(kept)
    where = surface.__name__
    for mirrored in surface.mirrors:
        for name in sorted(public_names(mirrored) - declared):
            problems.append(
                f"{mirrored.__name__}.{name} is neither exported nor declared local in {where}"
            )
    for name, spec in remote_calls.items():
        try:
            spec.check_types()
        except TypeError as exc:
            problems.append(str(exc))
        has_handler = served is not None and served(name)
        owners = [m for m in surface.mirrors if name in public_names(m)]
        if surface.mirrors and not owners and not has_handler:
            problems.append(f"{spec} is exported but the core has nothing that answers it")
        if spec.options.differs:
            continue
        wire = [
            name
            for name, (param, _conv) in spec.params.items()
            if param.kind not in (param.VAR_POSITIONAL, param.VAR_KEYWORD)
        ]
        for owner in owners:
            names = _parameter_names(getattr(owner, name))
            if names is not None and names != wire:
                problems.append(
                    f"{spec} takes ({', '.join(wire)}) but {owner.__name__}.{name} takes "
                    f"({', '.join(names)}): declare the difference (differs=) or align them"
                )
    if facade is not None:
        facade_names = public_names(facade)
        for name in sorted(set(remote_calls) | set(local_names)):
            if name not in facade_names:
                problems.append(f"{facade.__name__} lacks {name} (declared in {where})")
        for name in sorted(facade_names - declared):
            problems.append(f"{facade.__name__}.{name} is not declared in {where}")
    return problems
