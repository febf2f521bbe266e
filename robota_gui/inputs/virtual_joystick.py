"""`VirtualJoystick`: a real SDL virtual joystick, made through ctypes on pygame's own SDL2.

For tests and demos: SDL treats it exactly like a plugged-in pad (hotplug events, GUID, axes,
buttons), so the whole `PygameJoystick` path is exercised. Shipped code, not a test double.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
import threading
from collections.abc import Callable
from typing import TypeVar

from robota_gui.inputs.interface import InputError

T = TypeVar("T")

_SDL_INIT_JOYSTICK = 0x00000200
_SDL_JOYSTICK_TYPE_UNKNOWN = 0
_SDL_JOYSTICK_TYPE_GAMECONTROLLER = 1
_SDL_VIRTUAL_JOYSTICK_DESC_VERSION = 1
_HAT_VALUES = {  # SDL_HAT_* bit masks for (x, y) with y = +1 up, as pygame reports hats
    (0, 0): 0x00,
    (0, 1): 0x01,
    (1, 0): 0x02,
    (0, -1): 0x04,
    (-1, 0): 0x08,
    (1, 1): 0x03,
    (1, -1): 0x06,
    (-1, 1): 0x09,
    (-1, -1): 0x0C,
}


class _VirtualDesc(ctypes.Structure):
    # SDL_VirtualJoystickDesc of SDL 2.24+ (version 1).
    _fields_ = [
        ("version", ctypes.c_uint16),
        ("type", ctypes.c_uint16),
        ("naxes", ctypes.c_uint16),
        ("nbuttons", ctypes.c_uint16),
        ("nhats", ctypes.c_uint16),
        ("vendor_id", ctypes.c_uint16),
        ("product_id", ctypes.c_uint16),
        ("padding", ctypes.c_uint16),
        ("button_mask", ctypes.c_uint32),
        ("axis_mask", ctypes.c_uint32),
        ("name", ctypes.c_char_p),
        ("userdata", ctypes.c_void_p),
        ("Update", ctypes.c_void_p),
        ("SetPlayerIndex", ctypes.c_void_p),
        ("Rumble", ctypes.c_void_p),
        ("RumbleTriggers", ctypes.c_void_p),
        ("SetLED", ctypes.c_void_p),
        ("SendEffect", ctypes.c_void_p),
    ]


_sdl_lock = threading.Lock()
_sdl: ctypes.CDLL | None = None


def sdl_library() -> ctypes.CDLL:
    """pygame's bundled SDL2, the very library pygame's joystick module is linked against
    (a second, system SDL would have its own, separate device list)."""
    global _sdl
    with _sdl_lock:
        if _sdl is not None:
            return _sdl
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        package_dir = os.path.dirname(pygame.__file__)
        candidates = sorted(
            glob.glob(os.path.join(package_dir, "..", "pygame.libs", "libSDL2-2*.so*"))
            + glob.glob(os.path.join(package_dir, ".dylibs", "libSDL2*.dylib"))
            + glob.glob(os.path.join(package_dir, "SDL2.dll"))
        )
        if not candidates:
            raise InputError(
                "Cannot find the SDL2 library bundled with pygame; virtual joysticks need "
                "a pygame wheel that ships SDL2 (pip install pygame)."
            )
        lib = ctypes.CDLL(candidates[0])
        lib.SDL_WasInit.argtypes = [ctypes.c_uint32]
        lib.SDL_WasInit.restype = ctypes.c_uint32
        lib.SDL_JoystickAttachVirtualEx.argtypes = [ctypes.POINTER(_VirtualDesc)]
        lib.SDL_JoystickAttachVirtualEx.restype = ctypes.c_int
        lib.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
        lib.SDL_JoystickDetachVirtual.restype = ctypes.c_int
        lib.SDL_JoystickOpen.argtypes = [ctypes.c_int]
        lib.SDL_JoystickOpen.restype = ctypes.c_void_p
        lib.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
        lib.SDL_JoystickClose.restype = None
        lib.SDL_JoystickInstanceID.argtypes = [ctypes.c_void_p]
        lib.SDL_JoystickInstanceID.restype = ctypes.c_int32
        lib.SDL_NumJoysticks.argtypes = []
        lib.SDL_NumJoysticks.restype = ctypes.c_int
        lib.SDL_JoystickGetDeviceInstanceID.argtypes = [ctypes.c_int]
        lib.SDL_JoystickGetDeviceInstanceID.restype = ctypes.c_int32
        lib.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
        lib.SDL_JoystickSetVirtualAxis.restype = ctypes.c_int
        lib.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
        lib.SDL_JoystickSetVirtualButton.restype = ctypes.c_int
        lib.SDL_JoystickSetVirtualHat.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
        lib.SDL_JoystickSetVirtualHat.restype = ctypes.c_int
        lib.SDL_GetError.argtypes = []
        lib.SDL_GetError.restype = ctypes.c_char_p
        _sdl = lib
        return lib


def _direct(fn: Callable[[], T]) -> T:
    return fn()


class VirtualJoystick:
    """One attached virtual pad. Make it with `VirtualJoystick.attach(...)`.

    `run_in_sdl` runs a function on the thread that owns SDL and returns its result; pass
    `PygameJoystick.call_in_sdl_thread` when a `PygameJoystick` is running (SDL's joystick state
    belongs to the thread that pumps its events). Without it, calls run on the caller's thread,
    which must have initialised pygame's joystick subsystem.

    SDL keeps only a virtual pad's newest state and reports it at its next pump, so a press and
    release between two pumps is never seen: wait until `latest().raw_buttons` shows the press
    before releasing.
    """

    def __init__(self, *, _token: object, run_in_sdl: Callable[[Callable[[], T]], T]) -> None:
        if _token is not _ATTACH_TOKEN:
            raise TypeError("use VirtualJoystick.attach(...)")
        self._run = run_in_sdl
        self._handle: int | None = None  # SDL_Joystick* of our own open reference
        self.instance_id = -1
        self.name = ""
        self.n_axes = 0
        self.n_buttons = 0
        self.n_hats = 0

    @classmethod
    def attach(
        cls,
        n_axes: int = 6,
        n_buttons: int = 12,
        *,
        name: str = "Robota Virtual Pad",
        n_hats: int = 0,
        vendor_id: int = 0,
        product_id: int = 0,
        is_gamepad: bool = False,
        run_in_sdl: Callable[[Callable[[], T]], T] | None = None,
    ) -> VirtualJoystick:
        """Plug a new virtual pad in; SDL announces it like a real hotplug.

        `vendor_id`/`product_id` go into its GUID (e.g. 0x045E/0x028E looks like an Xbox 360
        pad to the default profiles). Raises InputError when SDL refuses.
        """
        if not (0 <= n_axes <= 16 and 0 <= n_buttons <= 32 and 0 <= n_hats <= 4):
            raise InputError("A virtual joystick has 0-16 axes, 0-32 buttons and 0-4 hats")
        self = cls(_token=_ATTACH_TOKEN, run_in_sdl=run_in_sdl or _direct)
        self.name, self.n_axes, self.n_buttons, self.n_hats = name, n_axes, n_buttons, n_hats
        encoded = name.encode("utf-8")
        desc = _VirtualDesc(
            version=_SDL_VIRTUAL_JOYSTICK_DESC_VERSION,
            type=_SDL_JOYSTICK_TYPE_GAMECONTROLLER if is_gamepad else _SDL_JOYSTICK_TYPE_UNKNOWN,
            naxes=n_axes,
            nbuttons=n_buttons,
            nhats=n_hats,
            vendor_id=vendor_id,
            product_id=product_id,
            name=encoded,
        )

        def do_attach() -> tuple[int, int]:
            sdl = sdl_library()
            if not sdl.SDL_WasInit(_SDL_INIT_JOYSTICK):
                raise InputError(
                    "SDL's joystick subsystem is not running on this thread: start a "
                    "PygameJoystick and pass run_in_sdl=joystick.call_in_sdl_thread"
                )
            index = sdl.SDL_JoystickAttachVirtualEx(ctypes.byref(desc))
            if index < 0:
                raise InputError(f"SDL refused a virtual joystick: {_sdl_error(sdl)}")
            handle = sdl.SDL_JoystickOpen(index)
            if not handle:
                sdl.SDL_JoystickDetachVirtual(index)
                raise InputError(f"SDL could not open the virtual joystick: {_sdl_error(sdl)}")
            return handle, sdl.SDL_JoystickInstanceID(handle)

        self._handle, self.instance_id = self._run(do_attach)
        return self

    @property
    def is_attached(self) -> bool:
        return self._handle is not None

    def set_axis(self, axis: int, value: float) -> None:
        """Move `axis` to `value` in [-1, 1] (clamped); SDL reports it at its next pump."""
        if not 0 <= axis < self.n_axes:
            raise InputError(f"Axis {axis} does not exist (this pad has {self.n_axes})")
        raw = round(min(max(value, -1.0), 1.0) * 32767)
        self._call(lambda sdl, h: sdl.SDL_JoystickSetVirtualAxis(h, axis, raw))

    def set_button(self, button: int, is_pressed: bool) -> None:
        if not 0 <= button < self.n_buttons:
            raise InputError(f"Button {button} does not exist (this pad has {self.n_buttons})")
        self._call(lambda sdl, h: sdl.SDL_JoystickSetVirtualButton(h, button, int(is_pressed)))

    def set_hat(self, hat: int, x: int, y: int) -> None:
        """Set a hat (d-pad) to (x, y), each -1, 0 or 1, y = +1 up."""
        if not 0 <= hat < self.n_hats:
            raise InputError(f"Hat {hat} does not exist (this pad has {self.n_hats})")
        mask = _HAT_VALUES.get((x, y))
        if mask is None:
            raise InputError(f"Hat position must be -1, 0 or 1 on each axis, not ({x}, {y})")
        self._call(lambda sdl, h: sdl.SDL_JoystickSetVirtualHat(h, hat, mask))

    def detach(self) -> None:
        """Unplug: SDL sends the device-removed event. Idempotent; safe after SDL shut down."""
        if self._handle is None:
            return
        handle, instance_id = self._handle, self.instance_id
        self._handle = None

        def do_detach() -> None:
            sdl = sdl_library()
            index = _device_index(sdl, instance_id)
            if index is None:
                return  # SDL already dropped it (joystick subsystem shut down)
            sdl.SDL_JoystickClose(handle)
            sdl.SDL_JoystickDetachVirtual(index)

        # If the SDL thread has stopped, its shutdown already removed every virtual pad.
        with contextlib.suppress(InputError):
            self._run(do_detach)

    def _call(self, action: Callable[[ctypes.CDLL, int], int]) -> None:
        handle, instance_id = self._handle, self.instance_id
        if handle is None:
            raise InputError(f"Virtual joystick '{self.name}' is detached")

        def do() -> None:
            sdl = sdl_library()
            # After SDL's joystick shutdown the handle is freed memory: check it is still there.
            if _device_index(sdl, instance_id) is None:
                raise InputError(f"Virtual joystick '{self.name}' is gone (SDL shut down)")
            if action(sdl, handle) < 0:
                raise InputError(f"SDL rejected the virtual joystick change: {_sdl_error(sdl)}")

        self._run(do)

    def __enter__(self) -> VirtualJoystick:
        return self

    def __exit__(self, *exc: object) -> None:
        self.detach()


_ATTACH_TOKEN = object()


def _device_index(sdl: ctypes.CDLL, instance_id: int) -> int | None:
    if not sdl.SDL_WasInit(_SDL_INIT_JOYSTICK):
        return None
    for index in range(sdl.SDL_NumJoysticks()):
        if sdl.SDL_JoystickGetDeviceInstanceID(index) == instance_id:
            return index
    return None


def _sdl_error(sdl: ctypes.CDLL) -> str:
    message = sdl.SDL_GetError()
    return message.decode("utf-8", "replace") if message else "unknown SDL error"
