"""Owns operator input: the `InputSource` protocol, pygame joysticks, keyboard, scripted input.
May import user_dirs only (and pygame) (docs/architecture.md, Package map).

Importing this package does not import pygame; `PygameJoystick.start()` does.
"""

from robota_gui.inputs.interface import (
    DEFAULT_TIMEOUT_MS,
    EVENT_KINDS,
    InputError,
    InputEvent,
    InputSample,
    InputSource,
    StrikeTrigger,
)
from robota_gui.inputs.keyboard_input import KeyBindings, KeyboardInput
from robota_gui.inputs.mapping import MappingProfile, ProfileError, ProfileStore, default_profile
from robota_gui.inputs.pygame_joystick import JoystickInfo, PygameJoystick
from robota_gui.inputs.scripted_input import ManualClock, ScriptedFrame, ScriptedInput
from robota_gui.inputs.virtual_joystick import VirtualJoystick

__all__ = [
    "DEFAULT_TIMEOUT_MS",
    "EVENT_KINDS",
    "InputError",
    "InputEvent",
    "InputSample",
    "InputSource",
    "JoystickInfo",
    "KeyBindings",
    "KeyboardInput",
    "ManualClock",
    "MappingProfile",
    "ProfileError",
    "ProfileStore",
    "PygameJoystick",
    "ScriptedFrame",
    "ScriptedInput",
    "StrikeTrigger",
    "VirtualJoystick",
    "default_profile",
]
