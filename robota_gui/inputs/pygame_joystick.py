"""`PygameJoystick`: joysticks through pygame/SDL on a thread of their own, with hotplug.

The thread initialises SDL's joystick subsystem (and pygame's video on the dummy driver only),
pumps SDL events at `pump_hz` (≥ 200 Hz), tracks devices by SDL instance id, maps the active
pad through its `MappingProfile` and publishes an immutable `InputSample` after every pump.
"""

from __future__ import annotations

import collections
import os
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, replace
from typing import Any, TypeVar

from robota_gui.inputs.interface import (
    DEFAULT_TIMEOUT_MS,
    InputError,
    InputEvent,
    InputSample,
    StrikeTrigger,
)
from robota_gui.inputs.mapping import (
    MOVED_THRESHOLD,
    MappingProfile,
    ProfileStore,
    calibrate_neutral,
    default_profile,
    shape_axis,
    speed_from_axis,
)

T = TypeVar("T")

_MAX_EVENTS = 10_000  # a teleop loop that never drains must not grow memory without bound


@dataclass(frozen=True)
class JoystickInfo:
    """A connected device. `instance_id` is SDL's id for this plug-in (never reused)."""

    instance_id: int
    name: str
    guid: str
    n_axes: int
    n_buttons: int
    n_hats: int
    is_active: bool = False


class _Device:
    """Mutable state of one opened device; touched only on the SDL thread."""

    def __init__(self, joystick: Any, info: JoystickInfo, profile: MappingProfile) -> None:
        self.joystick = joystick
        self.info = info
        self.profile = profile
        self.axes = [_clamp(joystick.get_axis(i)) for i in range(info.n_axes)]
        # SDL reports centre values until the device first reports an axis: remember what we
        # saw at plug-in and ignore each axis until it has moved away from that.
        self.initial_axes = list(self.axes)
        self.is_moved = [False] * info.n_axes
        self.buttons = [bool(joystick.get_button(i)) for i in range(info.n_buttons)]
        self.hats = [tuple(joystick.get_hat(i)) for i in range(info.n_hats)]


class PygameJoystick:
    """A joystick `InputSource` (see `robota_gui.inputs.interface.InputSource`).

    `profiles` stores mapping profiles per GUID (None: built-in defaults, kept in memory).
    `guid` selects the pad to use; None takes the first one plugged in. Only one may run per
    process, because SDL's joystick state is process-wide.
    """

    _running_instance: PygameJoystick | None = None
    _class_lock = threading.Lock()

    def __init__(
        self,
        profiles: ProfileStore | None = None,
        *,
        guid: str | None = None,
        pump_hz: float = 500.0,
        timeout_ms: float = DEFAULT_TIMEOUT_MS,
    ) -> None:
        if pump_hz < 200:
            raise InputError("The joystick must be read at 200 Hz or more")
        self._store = profiles
        self._preferred_guid = guid
        self._period_s = 1.0 / pump_hz
        self._timeout_ms = timeout_ms
        self._calls: queue.Queue[tuple[Callable[[], Any], Future[Any]]] = queue.Queue()
        self._events: collections.deque[InputEvent] = collections.deque(maxlen=_MAX_EVENTS)
        self._events_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop_flag = threading.Event()
        self._ready = threading.Event()
        self._start_error: str | None = None
        # SDL-thread state
        self._devices: dict[int, _Device] = {}
        self._active_id: int | None = None
        self._profiles: dict[str, MappingProfile] = {}
        self._speed: float | None = None
        self._lost_reason = "no joystick connected"
        self._pump_times: collections.deque[float] = collections.deque(maxlen=200)
        self._thread_error = ""
        # published (immutable values, replaced whole: safe to read from any thread)
        self._sample = InputSample(
            t_s=time.monotonic(),
            arm_x=0.0,
            arm_y=0.0,
            speed=0.5,
            is_motion_allowed=False,
            reason="joystick not started",
            source="Joystick",
        )
        self._device_list: tuple[JoystickInfo, ...] = ()
        self._active_profile: MappingProfile | None = None

    # --- InputSource -------------------------------------------------------------------------
    @property
    def name(self) -> str:
        active = next((d for d in self._device_list if d.is_active), None)
        return active.name if active else "Joystick"

    @property
    def preferred_trigger(self) -> StrikeTrigger:
        return StrikeTrigger.DEFLECTION

    @property
    def state(self) -> str:
        if self._start_error:
            return self._start_error
        if not self.is_running:
            return "Joystick input stopped"
        if self._thread_error:
            return f"Joystick thread problem: {self._thread_error}"
        active = next((d for d in self._device_list if d.is_active), None)
        if active is None:
            others = len(self._device_list)
            if self._preferred_guid and others:
                return f"Waiting for the selected joystick ({others} other connected)"
            return f"{self._lost_reason[:1].upper()}{self._lost_reason[1:]}"
        return f"{active.name}: connected, read at {self.pump_hz:.0f} Hz"

    @property
    def is_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and not self._stop_flag.is_set()

    def start(self) -> None:
        """Start the SDL thread; raises InputError when SDL cannot be initialised."""
        if self.is_running:
            return
        with PygameJoystick._class_lock:
            other = PygameJoystick._running_instance
            if other is not None and other is not self and other.is_running:
                raise InputError("Another PygameJoystick is already running in this process")
            PygameJoystick._running_instance = self
        self._stop_flag.clear()
        self._ready.clear()
        self._start_error = None
        self._thread = threading.Thread(target=self._run, name="sdl-joystick", daemon=True)
        self._thread.start()
        if not self._ready.wait(10.0):
            self.stop()
            raise InputError("The joystick thread did not start within 10 s")
        if self._start_error:
            message = self._start_error
            self.stop()
            self._start_error = message
            raise InputError(message)

    def stop(self) -> None:
        thread = self._thread
        self._stop_flag.set()
        if thread is not None and thread is not threading.current_thread():
            thread.join(5.0)
        self._thread = None
        with PygameJoystick._class_lock:
            if PygameJoystick._running_instance is self:
                PygameJoystick._running_instance = None
        self._sample = replace(
            self._sample, is_motion_allowed=False, reason="joystick input stopped"
        )

    def latest(self) -> InputSample:
        sample = self._sample
        if not sample.is_motion_allowed:
            return sample
        if not self.is_running:
            return replace(sample, is_motion_allowed=False, reason="joystick input stopped")
        age_ms = (time.monotonic() - sample.t_s) * 1000.0
        if age_ms > self._timeout_ms:
            return replace(
                sample,
                is_motion_allowed=False,
                reason=f"no fresh joystick input for {age_ms:.0f} ms",
            )
        return sample

    def drain_events(self) -> list[InputEvent]:
        with self._events_lock:
            events = list(self._events)
            self._events.clear()
        return events

    # --- devices and profiles ------------------------------------------------------------------
    def devices(self) -> tuple[JoystickInfo, ...]:
        """Connected devices, in plug-in order."""
        return self._device_list

    @property
    def profile(self) -> MappingProfile | None:
        """The active device's profile, None while no device is active."""
        return self._active_profile

    @property
    def pump_hz(self) -> float:
        """Measured SDL pump rate over the last 200 pumps."""
        times = list(self._pump_times)
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def select_device(self, guid: str | None) -> None:
        """Use the pad with this GUID (now, or when it is plugged in); None = first available."""

        def do() -> None:
            self._preferred_guid = guid
            self._active_id = None
            self._lost_reason = "no joystick connected"
            self._choose_active(time.monotonic())
            self._publish(time.monotonic())

        self.call_in_sdl_thread(do)

    def set_profile(self, profile: MappingProfile, *, save: bool = True) -> MappingProfile:
        """Use `profile` for every pad with its GUID, now and on re-plug; save it when a store
        was given. Raises ProfileError for an invalid profile (nothing is changed then)."""
        profile.validated()
        if save and self._store is not None:
            self._store.save(profile)

        def do() -> None:
            self._profiles[profile.guid] = profile
            for device in self._devices.values():
                if device.info.guid == profile.guid:
                    device.profile = profile
            self._publish(time.monotonic())

        if self.is_running:
            self.call_in_sdl_thread(do)
        else:
            self._profiles[profile.guid] = profile
        return profile

    def calibrate_neutral(self, *, save: bool = True) -> MappingProfile:
        """Take the active pad's current stick position as its neutral; returns the profile."""

        def do() -> MappingProfile:
            device = self._devices.get(self._active_id) if self._active_id is not None else None
            if device is None:
                raise InputError("No joystick is connected to calibrate")
            return calibrate_neutral(device.profile, tuple(device.axes))

        return self.set_profile(self.call_in_sdl_thread(do), save=save)

    def attach_virtual_pad(self, n_axes: int = 6, n_buttons: int = 12, **kwargs: Any) -> Any:
        """Plug an SDL virtual pad into this layer (tests, demos; see `VirtualJoystick`)."""
        from robota_gui.inputs.virtual_joystick import VirtualJoystick

        return VirtualJoystick.attach(
            n_axes, n_buttons, run_in_sdl=self.call_in_sdl_thread, **kwargs
        )

    def call_in_sdl_thread(self, fn: Callable[[], T], timeout_s: float = 5.0) -> T:
        """Run `fn` on the thread that owns SDL and return its result (or raise its error).

        SDL's joystick calls (e.g. a `VirtualJoystick`) belong on that thread.
        """
        if threading.current_thread() is self._thread:
            return fn()
        if not self.is_running:
            raise InputError("The joystick thread is not running")
        future: Future[T] = Future()
        self._calls.put((fn, future))
        try:
            return future.result(timeout_s)
        except TimeoutError:
            raise InputError("The joystick thread did not answer in time") from None

    # --- the SDL thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            pygame = _init_pygame()
        except Exception as exc:  # any SDL/pygame failure becomes words for start()
            self._start_error = f"Cannot start joystick input (pygame/SDL): {exc}"
            self._ready.set()
            return
        self._devices.clear()
        self._active_id = None
        self._lost_reason = "no joystick connected"
        self._pump_times.clear()
        self._publish(time.monotonic())
        self._ready.set()
        next_pump = time.monotonic()
        try:
            while not self._stop_flag.is_set():
                # Run queued calls while waiting for the next pump, but never pump early
                # because of them: a pad's input is only seen at a pump, virtual or real.
                while (remaining := next_pump - time.monotonic()) > 0:
                    try:
                        fn, future = self._calls.get(timeout=remaining)
                    except queue.Empty:
                        break
                    _run_call(fn, future)
                now = time.monotonic()
                try:
                    self._pump(pygame, now)
                    self._thread_error = ""
                except Exception as exc:  # keep pumping; say so instead of dying silently
                    self._thread_error = str(exc) or type(exc).__name__
                    self._sample = replace(
                        self._sample,
                        t_s=now,
                        is_motion_allowed=False,
                        reason=f"joystick error: {self._thread_error}",
                    )
                next_pump += self._period_s
                if next_pump < now:  # fell behind (machine busy): do not burst to catch up
                    next_pump = now + self._period_s
        finally:
            self._shutdown(pygame)

    def _shutdown(self, pygame: Any) -> None:
        while True:
            try:
                _fn, future = self._calls.get_nowait()
            except queue.Empty:
                break
            future.set_exception(InputError("The joystick thread stopped"))
        for device in self._devices.values():
            _quietly(device.joystick.quit)
        self._devices.clear()
        self._active_id = None
        self._device_list = ()
        self._active_profile = None
        _quietly(pygame.joystick.quit)
        _quietly(pygame.display.quit)

    def _pump(self, pygame: Any, now: float) -> None:
        for event in pygame.event.get():
            kind = event.type
            if kind == pygame.JOYDEVICEADDED:
                self._on_added(pygame, event.device_index, now)
            elif kind == pygame.JOYDEVICEREMOVED:
                self._on_removed(event.instance_id, now)
            elif kind == pygame.JOYAXISMOTION:
                self._on_axis(event.instance_id, event.axis, event.value)
            elif kind in (pygame.JOYBUTTONDOWN, pygame.JOYBUTTONUP):
                self._on_button(event.instance_id, event.button, kind == pygame.JOYBUTTONDOWN, now)
            elif kind == pygame.JOYHATMOTION:
                self._on_hat(event.instance_id, event.hat, tuple(event.value), now)
        self._pump_times.append(now)
        self._publish(now)

    def _on_added(self, pygame: Any, device_index: int, now: float) -> None:
        joystick = pygame.joystick.Joystick(device_index)
        instance_id = joystick.get_instance_id()
        if instance_id in self._devices:
            return
        info = JoystickInfo(
            instance_id=instance_id,
            name=joystick.get_name(),
            guid=joystick.get_guid(),
            n_axes=joystick.get_numaxes(),
            n_buttons=joystick.get_numbuttons(),
            n_hats=joystick.get_numhats(),
        )
        device = _Device(joystick, info, self._profile_for(info, now))
        self._devices[instance_id] = device
        self._choose_active(now)
        self._emit(
            "device_added",
            now,
            info.name,
            name=info.name,
            guid=info.guid,
            instance_id=instance_id,
            is_active=self._active_id == instance_id,
        )

    def _on_removed(self, instance_id: int, now: float) -> None:
        device = self._devices.pop(instance_id, None)
        if device is None:
            return
        _quietly(device.joystick.quit)
        was_active = self._active_id == instance_id
        if was_active:
            self._active_id = None
            self._lost_reason = f"joystick removed ({device.info.name})"
            self._choose_active(now)
        self._emit(
            "device_removed",
            now,
            device.info.name,
            name=device.info.name,
            guid=device.info.guid,
            instance_id=instance_id,
            was_active=was_active,
        )

    def _profile_for(self, info: JoystickInfo, now: float) -> MappingProfile:
        cached = self._profiles.get(info.guid)
        if cached is not None:
            return cached
        if self._store is None:
            profile, error = default_profile(info.guid, info.name), None
        else:
            profile, error = self._store.profile_for(info.guid, info.name)
        if error:
            self._emit("profile_error", now, info.name, message=error, guid=info.guid)
        self._profiles[info.guid] = profile
        return profile

    def _choose_active(self, now: float) -> None:
        if self._active_id is not None:
            return
        for instance_id, device in self._devices.items():
            if self._preferred_guid in (None, device.info.guid):
                self._active_id = instance_id
                self._preferred_guid = device.info.guid
                if self._speed is None:
                    self._speed = device.profile.initial_speed
                return

    def _on_axis(self, instance_id: int, axis: int, value: float) -> None:
        device = self._devices.get(instance_id)
        if device is None or axis >= len(device.axes):
            return
        value = _clamp(value)
        device.axes[axis] = value
        if not device.is_moved[axis] and abs(value - device.initial_axes[axis]) > MOVED_THRESHOLD:
            device.is_moved[axis] = True
        profile = device.profile
        if instance_id == self._active_id and axis == profile.speed_axis and device.is_moved[axis]:
            self._speed = speed_from_axis(value, profile)

    def _on_button(self, instance_id: int, button: int, is_down: bool, now: float) -> None:
        device = self._devices.get(instance_id)
        if device is None or button >= len(device.buttons):
            return
        device.buttons[button] = is_down
        if instance_id != self._active_id or not is_down:
            return
        profile = device.profile
        if button == profile.launch_button:
            self._emit("launch", now, speed=self._current_speed(profile))
        if button == profile.stop_button:
            self._emit("stop", now)
        if button == profile.label_hit_button:
            self._emit("label_hit", now)
        if button == profile.label_miss_button:
            self._emit("label_miss", now)
        if button == profile.speed_up_button:
            self._step_speed(profile, +1)
        if button == profile.speed_down_button:
            self._step_speed(profile, -1)

    def _on_hat(self, instance_id: int, hat: int, value: tuple[int, int], now: float) -> None:
        device = self._devices.get(instance_id)
        if device is None or hat >= len(device.hats):
            return
        previous = device.hats[hat]
        device.hats[hat] = value
        is_speed_hat = instance_id == self._active_id and hat == device.profile.speed_hat
        if is_speed_hat and value[1] != previous[1] and value[1] != 0:
            self._step_speed(device.profile, value[1])

    def _current_speed(self, profile: MappingProfile) -> float:
        return profile.initial_speed if self._speed is None else self._speed

    def _step_speed(self, profile: MappingProfile, direction: int) -> None:
        level = self._current_speed(profile) + direction * profile.speed_step
        self._speed = round(min(max(level, 0.0), 1.0), 6)

    def _emit(self, kind: str, t_s: float, source: str | None = None, **data: object) -> None:
        event = InputEvent(kind=kind, t_s=t_s, source=source or self.name, data=data)
        with self._events_lock:
            self._events.append(event)

    def _publish(self, now: float) -> None:
        device = self._devices.get(self._active_id) if self._active_id is not None else None
        self._device_list = tuple(
            replace(d.info, is_active=(i == self._active_id)) for i, d in self._devices.items()
        )
        self._active_profile = device.profile if device else None
        previous = self._sample
        if device is None:
            self._sample = replace(
                previous,
                t_s=now,
                is_motion_allowed=False,
                reason=self._lost_reason,
                is_deadman_held=False,
                raw_axes=(),
                raw_buttons=(),
                raw_hats=(),
            )
            return
        profile = device.profile
        arm_x = self._arm_value(
            device, profile.arm_x_axis, profile.neutral_arm_x, profile.invert_arm_x
        )
        arm_y = self._arm_value(
            device, profile.arm_y_axis, profile.neutral_arm_y, profile.invert_arm_y
        )
        deadman = _button(device, profile.deadman_button)
        is_stop_held = _button(device, profile.stop_button)
        reason = ""
        if profile.is_deadman_required and not deadman:
            reason = "deadman released"
        elif is_stop_held:
            reason = "stop held"
        self._sample = InputSample(
            t_s=now,
            arm_x=arm_x,
            arm_y=arm_y,
            speed=self._current_speed(profile),
            is_motion_allowed=not reason,
            reason=reason,
            is_deadman_held=deadman,
            is_deadman_required=profile.is_deadman_required,
            source=device.info.name,
            raw_axes=tuple(device.axes),
            raw_buttons=tuple(device.buttons),
            raw_hats=tuple(device.hats),  # type: ignore[arg-type]
        )

    @staticmethod
    def _arm_value(device: _Device, axis: int | None, neutral: float, invert: bool) -> float:
        if axis is None or axis >= len(device.axes) or not device.is_moved[axis]:
            return 0.0
        return shape_axis(
            device.axes[axis], neutral=neutral, deadzone=device.profile.deadzone, invert=invert
        )

    def __enter__(self) -> PygameJoystick:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _init_pygame() -> Any:
    # Set before SDL reads them at init. Background events: keep reading the pad while the Qt
    # window (not SDL) has focus. Dummy video: pygame's event queue needs its video subsystem,
    # but it must never open a window or grab a display. No signal handlers: Ctrl-C stays Python's.
    os.environ["SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS"] = "1"
    os.environ["SDL_VIDEODRIVER"] = "dummy"
    os.environ.setdefault("SDL_NO_SIGNAL_HANDLERS", "1")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    pygame.display.init()
    pygame.joystick.init()
    pygame.event.set_blocked(None)
    pygame.event.set_allowed(
        [
            pygame.JOYDEVICEADDED,
            pygame.JOYDEVICEREMOVED,
            pygame.JOYAXISMOTION,
            pygame.JOYBUTTONDOWN,
            pygame.JOYBUTTONUP,
            pygame.JOYHATMOTION,
        ]
    )
    return pygame


def _run_call(fn: Callable[[], Any], future: Future[Any]) -> None:
    if not future.set_running_or_notify_cancel():
        return
    try:
        future.set_result(fn())
    except BaseException as exc:  # handed to the caller's thread, which re-raises it
        future.set_exception(exc)


def _button(device: _Device, button: int | None) -> bool:
    return button is not None and button < len(device.buttons) and device.buttons[button]


def _clamp(value: float) -> float:
    # pygame divides by 32767, so the negative end reads -1.00003.
    return min(max(float(value), -1.0), 1.0)


def _quietly(fn: Callable[[], object]) -> None:
    try:
        fn()
    except Exception:  # shutting down: a device already gone is not an error
        return
