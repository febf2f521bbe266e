"""Mapping profiles: axis shaping, default pads, the profile files and their errors."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robota_gui.inputs.mapping import (
    MappingProfile,
    ProfileError,
    ProfileStore,
    calibrate_neutral,
    default_profile,
    guid_vendor_product,
    shape_axis,
    speed_from_axis,
)

XBOX_LINUX_GUID = "030000005e0400008e02000014010000"  # xpad driver, Xbox 360 pad
XBOX_VIRTUAL_GUID = "ff0003f05e0400008e02000000007601"  # SDL virtual with the same ids
PS4_HIDAPI_GUID = "050000004c050000cc09000000016800"
GENERIC_GUID = "03000000790000000600000010010000"  # a cheap USB pad (DragonRise)


def test_deadzone_cuts_the_centre_and_keeps_output_continuous():
    assert shape_axis(0.09, deadzone=0.1) == 0.0
    assert shape_axis(-0.1, deadzone=0.1) == 0.0
    assert shape_axis(0.1001, deadzone=0.1) == pytest.approx(0.0, abs=1e-3)
    assert shape_axis(0.55, deadzone=0.1) == pytest.approx(0.5)
    assert shape_axis(1.0, deadzone=0.1) == 1.0
    assert shape_axis(-1.0, deadzone=0.1) == -1.0


def test_inversion_and_neutral_calibration():
    assert shape_axis(0.5, invert=True) == -0.5
    # A stick resting at +0.2: rest reads 0, both ends are still reachable.
    assert shape_axis(0.2, neutral=0.2) == 0.0
    assert shape_axis(1.0, neutral=0.2) == 1.0
    assert shape_axis(-1.0, neutral=0.2) == -1.0
    assert shape_axis(0.6, neutral=0.2) == pytest.approx(0.5)
    assert shape_axis(-1.00003) == -1.0  # pygame's -32768/32767


@settings(max_examples=200, derandomize=True)
@given(
    raw=st.floats(-1.0, 1.0),
    other=st.floats(-1.0, 1.0),
    neutral=st.floats(-0.89, 0.89),
    deadzone=st.floats(0.0, 0.89),
)
def test_shaped_axis_stays_in_range_and_is_monotonic(raw, other, neutral, deadzone):
    a = shape_axis(raw, neutral=neutral, deadzone=deadzone)
    b = shape_axis(other, neutral=neutral, deadzone=deadzone)
    assert -1.0 <= a <= 1.0
    if raw <= other:
        assert a <= b + 1e-12


def test_speed_axis_maps_its_range_to_zero_one():
    trigger = MappingProfile(speed_axis=5)
    assert speed_from_axis(-1.0, trigger) == 0.0
    assert speed_from_axis(0.0, trigger) == 0.5
    assert speed_from_axis(1.0, trigger) == 1.0
    assert speed_from_axis(1.0, replace(trigger, invert_speed=True)) == 0.0
    half = replace(trigger, speed_axis_min=0.0, speed_axis_max=1.0)
    assert speed_from_axis(-0.5, half) == 0.0


def test_calibrate_neutral_takes_current_arm_axes():
    profile = calibrate_neutral(MappingProfile(), (0.12, -0.07, 0.9))
    assert (profile.neutral_arm_x, profile.neutral_arm_y) == (0.12, -0.07)


def test_defaults_for_common_pads():
    assert guid_vendor_product(XBOX_LINUX_GUID) == (0x045E, 0x028E)
    xbox = default_profile(XBOX_LINUX_GUID, "Microsoft X-Box 360 pad")
    assert (xbox.layout, xbox.speed_axis, xbox.launch_button, xbox.speed_hat) == (
        "xbox-linux", 5, 0, 0,
    )  # fmt: skip
    assert default_profile(XBOX_VIRTUAL_GUID, "Xbox 360 Controller").layout == "xbox-sdl"
    ps4 = default_profile(PS4_HIDAPI_GUID, "PS4 Controller")
    assert ps4.layout == "playstation-sdl" and ps4.label_hit_button == 3  # triangle
    ps_linux = default_profile("", "Sony Interactive Entertainment Wireless Controller")
    assert ps_linux.layout == "playstation-linux" and ps_linux.label_hit_button == 2
    generic = default_profile(GENERIC_GUID, "USB Gamepad")
    assert generic.layout == "generic" and generic.speed_axis is None
    assert (generic.speed_down_button, generic.speed_up_button) == (4, 5)
    for profile in (xbox, ps4, ps_linux, generic):
        assert profile.invert_arm_y and not profile.is_deadman_required
        profile.validated()


def test_profiles_round_trip_through_files(tmp_path):
    store = ProfileStore(tmp_path / "cfg")
    assert store.load(GENERIC_GUID) is None
    profile = replace(default_profile(GENERIC_GUID, "USB Gamepad"), deadzone=0.2, deadman_button=6)
    path = store.save(profile)
    assert path.parent == tmp_path / "cfg" and GENERIC_GUID in path.name
    assert store.load(GENERIC_GUID) == profile
    assert store.profile_for(GENERIC_GUID, "USB Gamepad") == (profile, None)
    assert json.loads(path.read_text())["format"] == "robota-joystick-profile"


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("{not json", "is not valid JSON"),
        ("[1, 2]", "must hold a JSON object"),
        ('{"format": "something else"}', "is not a Robota joystick profile"),
        ('{"format": "robota-joystick-profile", "version": 7}', "has version 7"),
        ('{"format": "robota-joystick-profile", "version": 1, "colour": 1}', "unknown field"),
        ('{"format": "robota-joystick-profile", "version": 1, "deadzone": 2}', "deadzone must"),
        ('{"format": "robota-joystick-profile", "version": 1, "launch_button": -1}', "≥ 0"),
        ('{"format": "robota-joystick-profile", "version": 1, "invert_arm_x": 1}', "true or"),
    ],
)
def test_bad_file_gives_clear_error_default_and_is_not_lost(tmp_path, content, words):
    store = ProfileStore(tmp_path)
    path = store.path_for(GENERIC_GUID)
    path.write_text(content)
    with pytest.raises(ProfileError, match=words) as info:
        store.load(GENERIC_GUID)
    assert str(path) in str(info.value)
    profile, error = store.profile_for(GENERIC_GUID, "USB Gamepad")
    assert profile == default_profile(GENERIC_GUID, "USB Gamepad")
    assert error is not None and "using the default profile" in error
    assert path.read_text() == content


def test_saving_over_a_bad_file_keeps_it_aside(tmp_path):
    store = ProfileStore(tmp_path)
    path = store.path_for(GENERIC_GUID)
    path.write_text("{broken")
    store.save(default_profile(GENERIC_GUID, "USB Gamepad"))
    backups = sorted(tmp_path.glob("*.bad-*.json"))
    assert [b.read_text() for b in backups] == ["{broken"]
    assert store.load(GENERIC_GUID) is not None


def test_invalid_profile_is_refused_before_writing(tmp_path):
    store = ProfileStore(tmp_path)
    with pytest.raises(ProfileError, match="speed_step"):
        store.save(MappingProfile(guid=GENERIC_GUID, speed_step=0.0))
    assert list(tmp_path.iterdir()) == []
