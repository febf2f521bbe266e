"""Sub-command `joystick`: list pads and watch their mapped input; cheap to import."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from typing import Any, TextIO

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    joystick = subparsers.add_parser(
        "joystick",
        help="list joysticks and show their mapped input live",
        description="Lists the joysticks SDL sees (name, GUID, instance id) with the profile "
        "each gets, then prints the mapped input ten times a second. Plug pads in and out "
        "while it runs to check hotplug.",
    )
    joystick.add_argument(
        "--seconds", type=float, default=10.0, help="how long to watch (default 10)"
    )
    joystick.add_argument("--profiles", metavar="DIR", help="profile folder (default: user config)")
    joystick.add_argument("--guid", help="watch this pad only")
    joystick.set_defaults(func=cmd_joystick)


class _StateLine:
    """The pad's state ten times a second: on a terminal one line redrawn in place, with
    events printed above it; piped or in a file, a line only when the state changes (a new
    line per refresh filled a log with 100 copies of one state in 10 s)."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream
        self._is_terminal = stream.isatty()
        self._last = ""
        self._is_drawn = False

    def show(self, line: str) -> None:
        if self._is_terminal:
            self._stream.write("\r\033[K" + line)
            self._stream.flush()
            self._is_drawn = True
        elif line != self._last:
            print(line, file=self._stream)
        self._last = line

    def say(self, line: str) -> None:
        """An event: its own line, above the state line."""
        if self._is_drawn:
            self._stream.write("\r\033[K")
        print(line, file=self._stream)
        if self._is_drawn:
            self._stream.write(self._last)
            self._stream.flush()

    def end(self) -> None:
        if self._is_drawn:
            self._stream.write("\n")
            self._stream.flush()
            self._is_drawn = False


def cmd_joystick(args: argparse.Namespace) -> int:
    from robota_gui.inputs.interface import InputError
    from robota_gui.inputs.mapping import ProfileStore, default_profile_dir
    from robota_gui.inputs.pygame_joystick import PygameJoystick

    store = ProfileStore(args.profiles or default_profile_dir())
    joystick = PygameJoystick(store, guid=args.guid)
    try:
        joystick.start()
    except InputError as exc:
        log.error("joystick: %s", exc)
        return 1
    screen = _StateLine(sys.stdout)
    try:
        print(f"Profiles in {store.directory}")
        t_end = time.monotonic() + max(args.seconds, 0.0)
        next_print = time.monotonic()
        while True:
            for event in joystick.drain_events():
                details = ", ".join(f"{k}={v}" for k, v in event.data.items())
                screen.say(f"  event {event.kind}: {details}")
                if event.kind == "device_added" and event.data.get("is_active"):
                    profile = joystick.profile
                    if profile is not None:
                        screen.say(f"  profile: {profile.layout} ({store.path_for(profile.guid)})")
            now = time.monotonic()
            if now >= next_print:
                s = joystick.latest()
                motion = "move" if s.is_motion_allowed else f"STOP ({s.reason})"
                screen.show(
                    f"{joystick.state} | x {s.arm_x:+.2f} y {s.arm_y:+.2f} "
                    f"speed {s.speed:.2f} | {motion}"
                )
                next_print = now + 0.1
            if now >= t_end:
                break
            time.sleep(0.01)
    except KeyboardInterrupt:
        pass
    finally:
        screen.end()
        joystick.stop()
    return 0
