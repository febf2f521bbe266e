"""ScriptedInput: replay on an injected clock, events once, loss and staleness, policies."""

from __future__ import annotations

import pytest

from robota_gui.inputs import (
    InputError,
    InputEvent,
    InputSample,
    InputSource,
    ManualClock,
    ScriptedFrame,
    ScriptedInput,
)


def _script(clock: ManualClock, frames, **kwargs) -> ScriptedInput:
    source = ScriptedInput(frames, clock=clock, **kwargs)
    source.start()
    return source


def test_replays_frames_in_time_faster_than_real_time():
    clock = ManualClock()
    source = _script(
        clock,
        [
            ScriptedFrame(0.0, arm_x=0.1, speed=0.3),
            ScriptedFrame(0.5, arm_x=0.6, arm_y=-0.2, speed=0.9, events=("launch",)),
            ScriptedFrame(2.0, arm_x=0.0, events=("label_hit",)),
        ],
    )
    assert isinstance(source, InputSource)
    assert source.latest().arm_x == 0.1
    clock.advance(0.49)
    assert source.latest().arm_x == 0.1 and source.drain_events() == []
    clock.advance(0.02)
    sample = source.latest()
    assert (sample.arm_x, sample.arm_y, sample.speed) == (0.6, -0.2, 0.9)
    assert sample.is_motion_allowed and sample.t_s == clock()
    (launch,) = source.drain_events()
    assert launch.kind == "launch" and launch.data == {"speed": 0.9}
    assert launch.t_s == pytest.approx(1000.5)
    assert source.drain_events() == []  # each event once
    clock.advance(10.0)  # jump past the end: skipped events still arrive
    assert [e.kind for e in source.drain_events()] == ["label_hit"]


def test_script_end_means_input_stops_being_fresh():
    clock = ManualClock()
    source = _script(clock, [ScriptedFrame(0.0, arm_x=0.5), ScriptedFrame(1.0, arm_x=0.4)])
    clock.advance(1.05)
    assert source.latest().is_motion_allowed
    clock.advance(0.06)  # 110 ms since the last real input
    sample = source.latest()
    assert not sample.is_motion_allowed and "no fresh scripted input" in sample.reason
    assert source.is_finished and "ended" in source.state


def test_stalled_and_unplugged_frames_stop_motion():
    clock = ManualClock()
    source = _script(
        clock,
        [
            ScriptedFrame(0.0, arm_x=0.5),
            ScriptedFrame(0.2, arm_x=0.5, is_fresh=False),
            ScriptedFrame(1.0, is_connected=False),
            ScriptedFrame(2.0),
        ],
    )
    clock.advance(0.25)
    assert source.latest().is_motion_allowed  # 50 ms old: still fresh
    clock.advance(0.06)
    assert source.latest().reason.startswith("no fresh scripted input for 110")
    clock.advance(0.7)
    assert source.latest().reason == "scripted device removed"
    clock.advance(1.0)
    assert source.latest().is_motion_allowed


def test_deadman_required_and_not_started():
    clock = ManualClock()
    source = ScriptedInput(
        [ScriptedFrame(0.0, is_deadman_held=False), ScriptedFrame(1.0, is_deadman_held=True)],
        clock=clock,
        is_deadman_required=True,
        is_held_at_end=True,
    )
    assert source.latest().reason == "scripted input not started"
    source.start()
    assert source.latest().reason == "deadman released"
    clock.advance(5.0)
    assert source.latest().is_motion_allowed  # held at the end: stays fresh


def test_policy_is_asked_with_elapsed_time():
    clock = ManualClock()
    asked: list[float] = []

    def volunteer(t_s: float) -> ScriptedFrame:
        asked.append(t_s)
        return ScriptedFrame(0.0, arm_x=min(t_s, 1.0), events=("launch",) if t_s >= 1.0 else ())

    source = _script(clock, volunteer)
    clock.advance(0.25)
    assert source.latest().arm_x == 0.25
    clock.advance(1.0)
    assert source.latest().arm_x == 1.0
    assert [e.kind for e in source.drain_events()] == ["launch"]  # asked once per instant
    assert asked[-1] == pytest.approx(1.25)
    source.emit("stop")
    assert [e.kind for e in source.drain_events()] == ["stop"]


def test_replays_a_recording_of_another_source():
    samples = [
        InputSample(
            t_s=50.0 + i * 0.005, arm_x=i / 10, arm_y=0.0, speed=0.7, is_motion_allowed=True
        )
        for i in range(10)
    ]
    events = [InputEvent("launch", t_s=50.02)]
    clock = ManualClock()
    source = ScriptedInput.from_recording(samples, events, clock=clock)
    source.start()
    clock.advance(0.0201)
    assert source.latest().arm_x == pytest.approx(0.4)
    (event,) = source.drain_events()
    assert event.kind == "launch" and event.t_s == pytest.approx(clock() - 0.0001)


@pytest.mark.parametrize(
    ("frames", "words"),
    [
        ([], "at least one frame"),
        ([ScriptedFrame(1.0), ScriptedFrame(0.5)], "time order"),
        ([ScriptedFrame(0.0, arm_x=1.5)], "within -1..1"),
        ([ScriptedFrame(0.0, speed=-0.1)], "speed must be within"),
        ([ScriptedFrame(0.0, events=("fire",))], "Unknown input event"),
    ],
)
def test_bad_scripts_are_refused_in_words(frames, words):
    with pytest.raises(InputError, match=words):
        ScriptedInput(frames)
