"""KeyboardInput's state without Qt: steps, held-key rates, events, heartbeat, deadman."""

from __future__ import annotations

import pytest

from robota_gui.inputs import InputSource, KeyBindings, KeyboardInput, ManualClock


@pytest.fixture
def clock() -> ManualClock:
    return ManualClock()


@pytest.fixture
def keyboard(clock) -> KeyboardInput:
    kb = KeyboardInput(clock=clock)
    kb.start()
    return kb


def test_arrow_press_steps_and_holding_moves_at_a_rate(keyboard, clock):
    assert isinstance(keyboard, InputSource)
    assert keyboard.press("Right")
    assert keyboard.latest().arm_x == pytest.approx(0.05)
    clock.advance(0.5)
    keyboard.heartbeat()
    assert keyboard.latest().arm_x == pytest.approx(0.55)
    keyboard.release("Right")
    clock.advance(0.05)
    assert keyboard.latest().arm_x == pytest.approx(0.55)  # position holds after release
    keyboard.press("up")  # names are case-insensitive
    clock.advance(5.0)
    keyboard.heartbeat()
    assert keyboard.latest().arm_y == 1.0  # clamped


def test_repeated_press_of_a_held_key_is_ignored(keyboard):
    keyboard.press("Left")
    keyboard.press("Left")
    keyboard.press("Space")
    keyboard.press("Space")
    assert keyboard.latest().arm_x == pytest.approx(-0.05)
    assert [e.kind for e in keyboard.drain_events()] == ["launch"]


def test_speed_keys_and_command_events(keyboard):
    keyboard.press("W")
    keyboard.release("W")
    keyboard.press("PageUp")
    keyboard.release("PageUp")
    keyboard.press("S")
    keyboard.release("S")
    assert keyboard.latest().speed == pytest.approx(0.55)
    for key in ("Space", "H", "M", "Escape"):
        keyboard.press(key)
        keyboard.release(key)
    events = keyboard.drain_events()
    assert [e.kind for e in events] == ["launch", "label_hit", "label_miss", "stop"]
    assert events[0].data == {"speed": pytest.approx(0.55)}
    assert keyboard.drain_events() == []
    assert not keyboard.press("F7")  # unbound


def test_escape_held_stops_motion(keyboard):
    keyboard.press("Escape")
    assert keyboard.latest().reason == "stop held"
    keyboard.release("Escape")
    assert keyboard.latest().is_motion_allowed


def test_no_heartbeat_for_more_than_100_ms_stops_motion(keyboard, clock):
    keyboard.press("Right")
    clock.advance(0.099)
    assert keyboard.latest().is_motion_allowed
    clock.advance(0.012)
    sample = keyboard.latest()
    assert not sample.is_motion_allowed and "no keyboard heartbeat for 111 ms" in sample.reason
    keyboard.heartbeat()
    assert keyboard.latest().is_motion_allowed


def test_release_all_forgets_held_keys(keyboard, clock):
    keyboard.press("Right")
    keyboard.press("W")
    keyboard.release_all()
    x = keyboard.latest().arm_x
    clock.advance(0.05)
    keyboard.heartbeat()
    assert keyboard.latest().arm_x == x and keyboard.held_keys() == ()


def test_optional_deadman_key(clock):
    keyboard = KeyboardInput(KeyBindings(deadman=("Shift",)), clock=clock)
    keyboard.start()
    sample = keyboard.latest()
    assert sample.is_deadman_required and sample.reason == "deadman released"
    keyboard.press("Shift")
    assert keyboard.latest().is_motion_allowed and keyboard.latest().is_deadman_held
    keyboard.release("Shift")
    assert not keyboard.latest().is_motion_allowed


def test_stopped_keyboard_allows_no_motion(keyboard):
    keyboard.stop()
    assert keyboard.latest().reason == "keyboard input stopped"


def test_state_names_the_bound_keys(clock):
    keyboard = KeyboardInput(KeyBindings(launch=("Return",)), clock=clock)
    assert keyboard.state == "Keyboard input stopped"
    keyboard.start()
    assert "Left/Right/Up/Down steer" in keyboard.state and "Return launches" in keyboard.state
