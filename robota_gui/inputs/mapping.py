"""Joystick mapping profiles: which axis/button does what, per pad GUID, saved as JSON files.

Pure data and pure functions (no pygame here): `MappingProfile`, `default_profile`,
`shape_axis`, `ProfileStore` and `ProfileError`.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from robota_gui.user_dirs import migrate_once, user_config_dir

PROFILE_FORMAT = "robota-joystick-profile"
PROFILE_VERSION = 1

#: Movement (in raw units of [-1, 1]) that counts as "the axis has really moved". SDL reports
#: centre values for an axis until the device sends its first report for it, so an unmoved
#: trigger reads 0 instead of its resting -1; one count of noise must not unlock it either.
MOVED_THRESHOLD = 0.02


class ProfileError(ValueError):
    """A mapping profile that cannot be used, explained in words (names the file)."""


@dataclass(frozen=True)
class MappingProfile:
    """How one pad's axes and buttons become arm position, speed and commands.

    Axis and button numbers are SDL joystick indices (as pygame reports them); None = unused.
    `invert_arm_y` is True by default because SDL reports pushing a stick away as negative.
    Speed comes from `speed_axis` (raw `speed_axis_min`..`speed_axis_max` -> 0..1) and/or steps
    of `speed_step` from the speed buttons or the vertical of `speed_hat`; the latest change wins.
    """

    guid: str = ""
    name: str = ""
    layout: str = "generic"  # which default the profile started from, for the settings view
    arm_x_axis: int | None = 0
    arm_y_axis: int | None = 1
    speed_axis: int | None = None
    invert_arm_x: bool = False
    invert_arm_y: bool = True
    invert_speed: bool = False
    deadzone: float = 0.1
    neutral_arm_x: float = 0.0
    neutral_arm_y: float = 0.0
    speed_axis_min: float = -1.0
    speed_axis_max: float = 1.0
    speed_step: float = 0.05
    initial_speed: float = 0.5
    speed_up_button: int | None = None
    speed_down_button: int | None = None
    speed_hat: int | None = None
    launch_button: int | None = 0
    stop_button: int | None = 1
    label_hit_button: int | None = 2
    label_miss_button: int | None = 3
    deadman_button: int | None = None  # hold to move; None = no deadman

    @property
    def is_deadman_required(self) -> bool:
        return self.deadman_button is not None

    def validated(self, where: str = "profile") -> MappingProfile:
        """Return self, or raise ProfileError saying which field is wrong."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name.endswith(("_axis", "_button", "_hat")):
                if value is not None and (
                    not isinstance(value, int) or isinstance(value, bool) or value < 0
                ):
                    raise ProfileError(f"{where}: {f.name} must be a number ≥ 0 or null")
            elif f.name.startswith(("invert_",)):
                if not isinstance(value, bool):
                    raise ProfileError(f"{where}: {f.name} must be true or false")
            elif f.name in ("guid", "name", "layout"):
                if not isinstance(value, str):
                    raise ProfileError(f"{where}: {f.name} must be text")
            elif not isinstance(value, int | float) or isinstance(value, bool):
                raise ProfileError(f"{where}: {f.name} must be a number")
        if not 0.0 <= self.deadzone < 0.9:
            raise ProfileError(f"{where}: deadzone must be between 0 and 0.9, not {self.deadzone}")
        for key in ("neutral_arm_x", "neutral_arm_y"):
            if not -0.9 < getattr(self, key) < 0.9:
                raise ProfileError(f"{where}: {key} must be between -0.9 and 0.9")
        if not (-1.0 <= self.speed_axis_min <= 1.0 and -1.0 <= self.speed_axis_max <= 1.0):
            raise ProfileError(f"{where}: speed_axis_min/max must be within -1..1")
        if abs(self.speed_axis_max - self.speed_axis_min) < 0.1:
            raise ProfileError(f"{where}: speed_axis_min and speed_axis_max are too close")
        if not 0.0 < self.speed_step <= 1.0:
            raise ProfileError(f"{where}: speed_step must be in (0, 1]")
        if not 0.0 <= self.initial_speed <= 1.0:
            raise ProfileError(f"{where}: initial_speed must be in [0, 1]")
        return self

    def to_json(self) -> str:
        data = {"format": PROFILE_FORMAT, "version": PROFILE_VERSION, **asdict(self)}
        return json.dumps(data, indent=2, ensure_ascii=False) + "\n"

    @classmethod
    def from_json(cls, text: str, where: str = "profile") -> MappingProfile:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ProfileError(f"{where} is not valid JSON ({exc})") from None
        if not isinstance(data, dict):
            raise ProfileError(f"{where} must hold a JSON object")
        if data.pop("format", None) != PROFILE_FORMAT:
            raise ProfileError(f"{where} is not a Robota joystick profile (format field)")
        version = data.pop("version", None)
        if version != PROFILE_VERSION:
            raise ProfileError(f"{where} has version {version!r}; this app reads version 1")
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ProfileError(f"{where} has unknown field(s): {', '.join(sorted(unknown))}")
        values: dict[str, Any] = {}
        for key, value in data.items():
            default = getattr(cls(), key)
            if (
                isinstance(default, float)
                and isinstance(value, int)
                and not isinstance(value, bool)
            ):
                value = float(value)
            values[key] = value
        return cls(**values).validated(where)


def shape_axis(
    raw: float, *, neutral: float = 0.0, deadzone: float = 0.0, invert: bool = False
) -> float:
    """Raw axis value -> [-1, 1]: re-centre on `neutral` (each side rescaled so the ends are
    still reachable), cut a `deadzone` round the centre (rescaled so output is continuous),
    then invert."""
    raw = min(max(raw, -1.0), 1.0)
    if raw >= neutral:
        value = (raw - neutral) / (1.0 - neutral)
    else:
        value = (raw - neutral) / (1.0 + neutral)
    magnitude = abs(value)
    if magnitude <= deadzone:
        value = 0.0
    else:
        value = (magnitude - deadzone) / (1.0 - deadzone) * (1.0 if value > 0 else -1.0)
    value = min(max(value, -1.0), 1.0)
    return -value if invert else value


def speed_from_axis(raw: float, profile: MappingProfile) -> float:
    """Raw speed axis -> speed level in [0, 1]."""
    span = profile.speed_axis_max - profile.speed_axis_min
    level = (min(max(raw, -1.0), 1.0) - profile.speed_axis_min) / span
    level = min(max(level, 0.0), 1.0)
    return 1.0 - level if profile.invert_speed else level


def calibrate_neutral(profile: MappingProfile, raw_axes: tuple[float, ...]) -> MappingProfile:
    """The profile with the arm axes' current raw values as their neutral (stick at rest)."""
    changes: dict[str, float] = {}
    for axis_field, neutral_field in (
        ("arm_x_axis", "neutral_arm_x"),
        ("arm_y_axis", "neutral_arm_y"),
    ):
        axis = getattr(profile, axis_field)
        if axis is not None and axis < len(raw_axes):
            changes[neutral_field] = min(max(float(raw_axes[axis]), -0.89), 0.89)
    return replace(profile, **changes)


# --- defaults -----------------------------------------------------------------------------------
# SDL GUID (32 hex chars): bytes 0-1 bus, 4-5 vendor, 8-9 product (little endian), byte 14 the
# driver signature: 'h' HIDAPI, 'v' virtual, 'x' XInput; 0 for Linux evdev. HIDAPI, virtual and
# XInput devices use SDL's controller order (axes LX LY RX RY LT RT; buttons A B X Y Back Guide
# Start LS RS LB RB Up Down Left Right), Linux evdev pads the kernel driver's order.
_VENDOR_MICROSOFT = 0x045E
_VENDOR_SONY = 0x054C
_XBOX_NAME = re.compile(r"x-?box|xinput|microsoft x", re.IGNORECASE)
_PLAYSTATION_NAME = re.compile(
    r"playstation|dualshock|dualsense|ps[345]\b|sony.*controller|wireless controller",
    re.IGNORECASE,
)


def guid_vendor_product(guid: str) -> tuple[int, int]:
    """(vendor id, product id) from an SDL GUID string; (0, 0) when it carries none."""
    if len(guid) != 32 or not re.fullmatch(r"[0-9a-fA-F]{32}", guid):
        return 0, 0
    vendor = int(guid[10:12] + guid[8:10], 16)
    product = int(guid[18:20] + guid[16:18], 16)
    return vendor, product


def _is_sdl_controller_order(guid: str) -> bool:
    return len(guid) == 32 and guid[28:30].lower() in ("68", "76", "78")


def default_profile(guid: str, name: str) -> MappingProfile:
    """The built-in profile for a pad, chosen by vendor id in the GUID, else by name pattern."""
    vendor, _product = guid_vendor_product(guid)
    sdl_order = _is_sdl_controller_order(guid)
    common = {"guid": guid, "name": name}
    if vendor == _VENDOR_MICROSOFT or _XBOX_NAME.search(name):
        if sdl_order:
            return MappingProfile(
                **common, layout="xbox-sdl", speed_axis=5, speed_up_button=11,
                speed_down_button=12, launch_button=0, stop_button=1,
                label_miss_button=2, label_hit_button=3,
            )  # fmt: skip
        return MappingProfile(
            **common, layout="xbox-linux", speed_axis=5, speed_hat=0, launch_button=0,
            stop_button=1, label_miss_button=2, label_hit_button=3,
        )  # fmt: skip
    if vendor == _VENDOR_SONY or _PLAYSTATION_NAME.search(name):
        if sdl_order:
            # SDL order: 0 Cross, 1 Circle, 2 Square, 3 Triangle; axis 5 = R2.
            return MappingProfile(
                **common, layout="playstation-sdl", speed_axis=5, speed_up_button=11,
                speed_down_button=12, launch_button=0, stop_button=1,
                label_miss_button=2, label_hit_button=3,
            )  # fmt: skip
        # hid-playstation order: 0 Cross, 1 Circle, 2 Triangle, 3 Square; axis 5 = R2.
        return MappingProfile(
            **common, layout="playstation-linux", speed_axis=5, speed_hat=0, launch_button=0,
            stop_button=1, label_hit_button=2, label_miss_button=3,
        )  # fmt: skip
    # Generic pad or stick: left stick steers, buttons 0-3 as below, speed by hat or buttons 4/5.
    return MappingProfile(
        **common, layout="generic", speed_hat=0, speed_down_button=4, speed_up_button=5
    )


class ProfileStore:
    """Mapping profiles on disk, one JSON file per GUID in `directory` (a user config dir).

    A file that cannot be read is never overwritten: `profile_for` falls back to the default and
    says why; `save` first moves the bad file aside as `<name>.bad-N.json`.
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    def path_for(self, guid: str) -> Path:
        safe = re.sub(r"[^0-9A-Za-z_-]", "_", guid) or "unknown"
        return self.directory / f"joystick-{safe}.json"

    def load(self, guid: str) -> MappingProfile | None:
        """The saved profile, None when there is none; raises ProfileError for a bad file."""
        path = self.path_for(guid)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as exc:
            raise ProfileError(f"Cannot read joystick profile {path}: {exc}") from None
        profile = MappingProfile.from_json(text, where=f"Joystick profile {path}")
        return replace(profile, guid=guid)

    def profile_for(self, guid: str, name: str) -> tuple[MappingProfile, str | None]:
        """(profile to use, error message or None): the saved one, else the default."""
        try:
            saved = self.load(guid)
        except ProfileError as exc:
            return default_profile(guid, name), f"{exc}; using the default profile instead"
        return (saved if saved is not None else default_profile(guid, name)), None

    def save(self, profile: MappingProfile) -> Path:
        """Write atomically (temp file + rename); a bad existing file is kept aside first."""
        profile.validated()
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.path_for(profile.guid)
        if path.exists():
            try:
                self.load(profile.guid)
            except ProfileError:
                n = 1
                while (backup := path.with_name(f"{path.stem}.bad-{n}.json")).exists():
                    n += 1
                path.rename(backup)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(profile.to_json(), encoding="utf-8")
        os.replace(tmp, path)
        return path


PROFILES_FOLDER = "joysticks"


def legacy_profile_dir() -> Path:
    """Where versions before platformdirs kept profiles: ~/.config even on macOS."""
    if os.name == "nt" and os.environ.get("APPDATA"):
        base = Path(os.environ["APPDATA"])
    else:
        base = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return base / "robota-gui" / PROFILES_FOLDER


def default_profile_dir() -> Path:
    """Where joystick profiles live when the app is not told: the user's config folder
    (platformdirs). Profiles an older version saved elsewhere (macOS: ~/.config) are copied
    over the first time, when this folder does not exist yet."""
    folder = user_config_dir() / PROFILES_FOLDER
    migrate_once(legacy_profile_dir(), folder)
    return folder
