"""Sub-command `joystick`: list pads and watch their mapped input; cheap to import."""

from __future__ import annotations

import argparse
import logging
import time
from typing import Any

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
    try:
        print(f"Profiles in {store.directory}")
        t_end = time.monotonic() + max(args.seconds, 0.0)
        next_print = time.monotonic()
        while True:
            for event in joystick.drain_events():
                details = ", ".join(f"{k}={v}" for k, v in event.data.items())
                print(f"  event {event.kind}: {details}")
                if event.kind == "device_added" and event.data.get("is_active"):
                    profile = joystick.profile
                    if profile is not None:
                        print(f"  profile: {profile.layout} ({store.path_for(profile.guid)})")
            now = time.monotonic()
            if now >= next_print:
                s = joystick.latest()
                motion = "move" if s.is_motion_allowed else f"STOP ({s.reason})"
                print(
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
        joystick.stop()
    return 0
