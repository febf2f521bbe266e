"""Owns the control core: robot link, teleop loop and trial writers in their own process.
May import teleop, robot, inputs, storage, config (docs/architecture.md, Package map).

They run in a process of their own that a stalled window cannot starve.

`ControlCore` builds them; `CoreProcess` runs them in their own process and `remote_devices`
gives the window facades with the same surface as the in-process objects. No Qt here.
"""

from robota_gui.core.control_core import ControlCore, CoreOptions
from robota_gui.core.core_wire import CoreGone

__all__ = ["ControlCore", "CoreGone", "CoreOptions"]
