"""PygameJoystick against real SDL virtual joysticks: hotplug, mapping, loss handling."""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import replace

import pytest

from robota_gui.inputs import (
    InputError,
    InputEvent,
    InputSource,
    ProfileStore,
    PygameJoystick,
    VirtualJoystick,
)

# Plays in real time: .ci/run runs it again with the CPU saturated.
pytestmark = pytest.mark.timing


def wait_until(predicate: Callable[[], object], timeout_s: float = 2.0) -> float:
    """Poll `predicate` until true (no fixed sleeps); returns the seconds it took."""
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(0.0005)
    return time.monotonic() - t0


def collect_events(joystick: PygameJoystick, n: int, timeout_s: float = 2.0) -> list[InputEvent]:
    events: list[InputEvent] = []

    def have_enough() -> bool:
        events.extend(joystick.drain_events())
        return len(events) >= n

    wait_until(have_enough, timeout_s)
    return events


def tap(joystick: PygameJoystick, pad: VirtualJoystick, button: int) -> None:
    """Press and release, each seen by a pump: SDL keeps only a virtual pad's newest state."""
    pad.set_button(button, True)
    wait_until(lambda: joystick.latest().raw_buttons[button])
    pad.set_button(button, False)
    wait_until(lambda: not joystick.latest().raw_buttons[button])


def test_pad_attached_after_start_up_is_detected(joystick, attach):
    assert isinstance(joystick, InputSource)
    assert joystick.latest().reason == "no joystick connected"
    assert not joystick.latest().is_motion_allowed
    pad = attach(name="Lab Pad One")
    (info,) = joystick.devices()
    assert (info.name, info.instance_id, info.is_active) == ("Lab Pad One", pad.instance_id, True)
    assert len(info.guid) == 32
    assert (info.n_axes, info.n_buttons) == (4, 8)
    (event,) = collect_events(joystick, 1)
    assert event.kind == "device_added" and event.data["guid"] == info.guid
    wait_until(lambda: joystick.latest().is_motion_allowed)
    assert "Lab Pad One" in joystick.state


def test_axes_become_arm_position_after_deadzone_and_inversion(joystick, attach):
    pad = attach()
    pad.set_axis(0, 0.55)  # deadzone 0.1 rescaled: (0.55 - 0.1) / 0.9 = 0.5
    pad.set_axis(1, -1.0)  # SDL: pushed away is negative; the default profile makes it +1 (up)
    wait_until(lambda: joystick.latest().arm_y > 0.99)
    sample = joystick.latest()
    assert sample.arm_x == pytest.approx(0.5, abs=1e-3)
    assert sample.raw_axes[0] == pytest.approx(0.55, abs=1e-3)
    assert sample.is_motion_allowed and sample.source == "Robota Virtual Pad"
    pad.set_axis(0, 0.08)  # inside the deadzone
    wait_until(lambda: joystick.latest().raw_axes[0] == pytest.approx(0.08, abs=1e-3))
    assert joystick.latest().arm_x == 0.0


def test_buttons_and_hat_give_events_and_speed_steps(joystick, attach):
    pad = attach(n_hats=1)
    collect_events(joystick, 1)  # device_added
    for button in (0, 2, 3, 1):  # launch, label hit, label miss, stop (generic layout)
        tap(joystick, pad, button)
    events = collect_events(joystick, 4)
    assert [e.kind for e in events] == ["launch", "label_hit", "label_miss", "stop"]
    assert events[0].data["speed"] == pytest.approx(0.5)
    assert all(a.t_s <= b.t_s for a, b in itertools.pairwise(events))
    tap(joystick, pad, 5)  # speed up one step: 0.55
    wait_until(lambda: joystick.latest().speed == pytest.approx(0.55))
    pad.set_hat(0, 0, -1)  # d-pad down twice: 0.45
    wait_until(lambda: joystick.latest().raw_hats == ((0, -1),))
    pad.set_hat(0, 0, 0)
    wait_until(lambda: joystick.latest().raw_hats == ((0, 0),))
    pad.set_hat(0, 0, -1)
    wait_until(lambda: joystick.latest().speed == pytest.approx(0.45))
    pad.set_button(0, True)
    (launch,) = collect_events(joystick, 1)
    assert launch.kind == "launch" and launch.data["speed"] == pytest.approx(0.45)


def test_stop_button_held_stops_motion(joystick, attach):
    pad = attach()
    wait_until(lambda: joystick.latest().is_motion_allowed)
    pad.set_button(1, True)
    wait_until(lambda: joystick.latest().reason == "stop held")
    assert not joystick.latest().is_motion_allowed
    pad.set_button(1, False)
    wait_until(lambda: joystick.latest().is_motion_allowed)


def test_axis_is_ignored_until_it_really_moves(joystick, attach, profile_store):
    pad = attach()
    guid = joystick.devices()[0].guid
    # A trigger-like speed axis and a calibrated neutral: the unmoved axes read SDL's centre 0.0,
    # which would mean speed 0.5 and arm_x = -0.23 if they were believed.
    joystick.set_profile(
        replace(joystick.profile, speed_axis=2, initial_speed=0.2, neutral_arm_x=0.3)
    )
    assert joystick.profile.speed_axis == 2  # set_profile returns once the SDL thread has it
    sample = joystick.latest()
    assert (sample.arm_x, sample.speed) == (0.0, 0.5)  # speed level was set before the profile
    pad.set_axis(0, 0.01)  # one count of noise is not movement
    wait_until(lambda: joystick.latest().raw_axes[0] == pytest.approx(0.01, abs=1e-3))
    assert joystick.latest().arm_x == 0.0
    pad.set_axis(0, 0.3)  # real movement, to the calibrated neutral
    pad.set_axis(2, 0.6)
    wait_until(lambda: joystick.latest().speed == pytest.approx(0.8, abs=1e-3))
    assert joystick.latest().arm_x == pytest.approx(0.0, abs=1e-3)
    pad.set_axis(0, 1.0)
    wait_until(lambda: joystick.latest().arm_x == pytest.approx(1.0, abs=1e-3))
    assert profile_store.load(guid).neutral_arm_x == pytest.approx(0.3)


def test_unmoved_trigger_does_not_set_speed_on_a_fresh_pad(profile_store, tmp_path):
    # Xbox vendor id in the GUID -> the Xbox default; its right trigger (axis 5) sets the speed.
    with PygameJoystick(profile_store) as joystick:
        pad = VirtualJoystick.attach(
            6, 15, name="Xbox 360 Controller", vendor_id=0x045E, product_id=0x028E,
            is_gamepad=True, run_in_sdl=joystick.call_in_sdl_thread,
        )  # fmt: skip
        wait_until(lambda: joystick.profile is not None)
        assert joystick.profile.layout == "xbox-sdl"
        assert joystick.latest().speed == pytest.approx(0.5)  # trigger at rest is not believed
        pad.set_axis(5, 1.0)
        wait_until(lambda: joystick.latest().speed == pytest.approx(1.0))
        pad.set_axis(5, -1.0)
        wait_until(lambda: joystick.latest().speed == pytest.approx(0.0))
        pad.set_button(0, True)  # A launches
        events = collect_events(joystick, 2)
        assert [e.kind for e in events] == ["device_added", "launch"]
        pad.detach()


def test_detach_mid_stream_stops_motion_within_100_ms(joystick, attach):
    pad = attach()
    values = iter([0.2, 0.4, 0.6, 0.8] * 10)
    for _ in range(20):  # stream changes, as a hand on the stick would
        pad.set_axis(0, next(values))
    wait_until(lambda: joystick.latest().is_motion_allowed)
    t0 = time.monotonic()
    pad.detach()
    took_s = wait_until(lambda: not joystick.latest().is_motion_allowed, timeout_s=1.0)
    assert time.monotonic() - t0 < 0.1, f"stop after {took_s * 1000:.1f} ms"
    assert "removed" in joystick.latest().reason
    assert joystick.devices() == ()
    kinds = [e.kind for e in collect_events(joystick, 2)]
    assert kinds[-1] == "device_removed"
    # Never a repeat of the last command: it stays stopped.
    assert not joystick.latest().is_motion_allowed
    assert "removed" in joystick.state.lower()


def test_replugged_pad_gets_its_saved_profile_back(joystick, attach, profile_store):
    pad = attach(name="Volunteer Pad")
    guid = joystick.devices()[0].guid
    custom = replace(joystick.profile, invert_arm_x=True, deadzone=0.0, launch_button=7)
    joystick.set_profile(custom)
    pad.detach()
    wait_until(lambda: joystick.devices() == ())
    pad = attach(name="Volunteer Pad")
    assert joystick.devices()[0].guid == guid
    assert joystick.profile == custom
    pad.set_axis(0, 0.5)
    wait_until(lambda: joystick.latest().arm_x == pytest.approx(-0.5, abs=1e-3))
    # A new session (new PygameJoystick) reads the saved file.
    joystick.stop()
    with PygameJoystick(ProfileStore(profile_store.directory)) as again:
        VirtualJoystick.attach(4, 8, name="Volunteer Pad", run_in_sdl=again.call_in_sdl_thread)
        wait_until(lambda: again.profile is not None)
        assert again.profile == custom


def test_bad_profile_file_falls_back_to_default_and_is_kept(profile_store):
    with PygameJoystick(profile_store) as joystick:
        pad = VirtualJoystick.attach(4, 8, name="Odd Pad", run_in_sdl=joystick.call_in_sdl_thread)
        wait_until(lambda: joystick.profile is not None)
        guid = joystick.profile.guid
        pad.detach()
    path = profile_store.path_for(guid)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('{"format": "robota-joystick-profile", "version": 1, "deadzone": "big"}')
    with PygameJoystick(profile_store) as joystick:
        VirtualJoystick.attach(4, 8, name="Odd Pad", run_in_sdl=joystick.call_in_sdl_thread)
        events = collect_events(joystick, 2)
        assert [e.kind for e in events] == ["profile_error", "device_added"]
        message = str(events[0].data["message"])
        assert "deadzone must be a number" in message and str(path) in message
        assert joystick.profile.layout == "generic"
        wait_until(lambda: joystick.latest().is_motion_allowed)
    assert "big" in path.read_text()


def test_deadman_must_be_held_to_move(joystick, attach):
    pad = attach()
    joystick.set_profile(replace(joystick.profile, deadman_button=4), save=False)
    wait_until(lambda: joystick.latest().reason == "deadman released")
    sample = joystick.latest()
    assert sample.is_deadman_required and not sample.is_deadman_held
    pad.set_button(4, True)
    wait_until(lambda: joystick.latest().is_motion_allowed)
    assert joystick.latest().is_deadman_held
    pad.set_button(4, False)
    wait_until(lambda: joystick.latest().reason == "deadman released")


def test_stalled_input_older_than_100_ms_stops_motion(joystick, attach):
    attach()
    wait_until(lambda: joystick.latest().is_motion_allowed)
    # Stall the SDL thread itself: nothing fresh is read while it sleeps.
    stall = threading.Thread(target=joystick.call_in_sdl_thread, args=(lambda: time.sleep(0.25),))
    stall.start()
    wait_until(lambda: not joystick.latest().is_motion_allowed, timeout_s=0.5)
    assert joystick.latest().reason.startswith("no fresh joystick input for")
    stall.join()
    wait_until(lambda: joystick.latest().is_motion_allowed)


def test_select_by_guid_ignores_the_other_pad(joystick, attach):
    first = attach(name="Pad A")
    second = attach(name="Pad B")
    guid_b = next(d.guid for d in joystick.devices() if d.name == "Pad B")
    assert [d.is_active for d in joystick.devices()] == [True, False]
    joystick.select_device(guid_b)
    assert [d.is_active for d in joystick.devices()] == [False, True]
    joystick.drain_events()
    first.set_button(0, True)
    second.set_axis(0, 1.0)
    wait_until(lambda: joystick.latest().arm_x == 1.0)
    assert joystick.latest().source == "Pad B"
    assert joystick.drain_events() == []  # Pad A's launch button is not the operator's
    second.detach()
    wait_until(lambda: not joystick.latest().is_motion_allowed)
    assert "Waiting for the selected joystick" in joystick.state  # does not jump to Pad A


def test_reads_at_200_hz_or_more(joystick, attach):
    attach()
    wait_until(lambda: joystick.latest().is_motion_allowed)
    stamps = set()
    t_end = time.monotonic() + 0.3
    while time.monotonic() < t_end:
        stamps.add(joystick.latest().t_s)
        time.sleep(0.0002)
    assert len(stamps) / 0.3 >= 200
    assert joystick.pump_hz >= 200


def test_virtual_pad_rejects_bad_requests_clearly(joystick, attach):
    pad = attach()
    with pytest.raises(InputError, match="Axis 9 does not exist"):
        pad.set_axis(9, 0.0)
    with pytest.raises(InputError, match="Button 8 does not exist"):
        pad.set_button(8, True)
    pad.detach()
    with pytest.raises(InputError, match="detached"):
        pad.set_axis(0, 0.5)
    pad.detach()  # idempotent


def test_only_one_joystick_reader_per_process(joystick):
    with pytest.raises(InputError, match="already running"):
        PygameJoystick().start()
    assert joystick.is_running


def test_stopped_joystick_says_so_and_refuses_sdl_calls():
    joystick = PygameJoystick()
    joystick.start()
    joystick.stop()
    assert joystick.latest().reason == "joystick input stopped"
    with pytest.raises(InputError, match="not running"):
        joystick.call_in_sdl_thread(lambda: None)
