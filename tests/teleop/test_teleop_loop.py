"""The human trial state machine against the real-time simulated Robota over a pty, played by a
scripted volunteer: what is saved is what the robot executed; faults abort with a reason."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from robota_gui.inputs import ScriptedFrame, ScriptedInput
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.robot.interface import RobotError
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.storage import SessionStore
from robota_gui.teleop import (
    TELEOP_OWNER,
    FixedRobot,
    PlannedTrial,
    ScriptedVolunteer,
    TeleopLoop,
    TeleopSettings,
    angles_to_stick,
)
from robota_gui.teleop.teleop_loop import LINK_LOST_MESSAGE

# Plays in real time: .ci/run runs it again with the CPU saturated.
pytestmark = pytest.mark.timing

HIT = PlannedTrial(0.97, 250.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG)


def _events(robot, kind: str) -> list:
    got: list = []
    lock = threading.Lock()

    def on(ev):
        if ev.kind == kind:
            with lock:
                got.append(ev)

    robot.subscribe(on)
    return got


def _loop(robot, source, **settings) -> TeleopLoop:
    options = {"review_ms": 0.0, **settings}
    return TeleopLoop(
        FixedRobot(robot), [source], arbiter=ControlArbiter(), settings=TeleopSettings(**options)
    )


def test_saved_trials_are_what_the_robot_executed(rt_robot, writer, sessions_dir):
    plan = [
        HIT,
        PlannedTrial(0.80, 120.0, -20.0, 0.0),
        PlannedTrial(0.95, 300.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG),
        PlannedTrial(0.50, 60.0, -100.0, -90.0),  # a slow lob that falls short
    ]
    done = _events(rt_robot, "trial_done")
    volunteer = ScriptedVolunteer(plan, rt_robot.identity.limits)
    loop = _loop(rt_robot, volunteer.input)
    volunteer.bind(loop).input.start()
    loop.start()
    try:
        loop.start_session(writer, quota=4)
        records = loop.run_trials(4, timeout_s=30)
    finally:
        loop.stop()
    assert [r.trial_index for r in records] == [1, 2, 3, 4]
    assert len(done) == 4
    for record, event, planned in zip(records, done, plan, strict=True):
        assert record.outcome == event.data.get("outcome", event.data.get("out"))
        assert record.outcome in ("hit", "miss")
        assert record.outcome_source == "sensor"
        assert record.speed == event.data["speed"] == planned.speed
        assert record.delay_ms == event.data["delay_ms"]
        # ΔT is the robot's onset - launch, not a host time; the volunteer waited ~strike_after
        # (a volunteer on a starved host strikes later: the upper bound is loose).
        assert planned.strike_after_ms - 5 < record.delay_ms < planned.strike_after_ms + 600
        assert record.theta1_deg == event.data["theta1_deg"]
        assert record.theta2_deg == event.data["theta2_deg"]
        assert record.theta1_deg == pytest.approx(planned.theta1_deg, abs=0.01)
        states = [s for s, _t, _r in record.extra["transitions"]]
        assert states == ["armed", "launched", "striking", "outcome"]  # reset follows the save
        robot_times = {s: r for s, _t, r in record.extra["transitions"]}
        assert robot_times["striking"] - robot_times["launched"] == pytest.approx(
            record.delay_ms, abs=0.002
        )
    store = SessionStore(sessions_dir)
    on_disk = store.load(writer.session_id).trials
    assert [t.trial_uid for t in on_disk] == [r.trial_uid for r in records]
    samples = store.load_samples(writer.session_id, 1)
    assert samples["input_t_s"].size > 10
    assert np.all(np.diff(samples["input_t_s"]) >= 0)
    assert samples["tel_theta2_deg"].size > 10  # telemetry of the swing was kept
    assert samples["tel_theta2_deg"].max() > HITTING_THETA2_DEG - 5  # the swing, seen live


def test_quota_ends_the_session_and_frees_the_robot(rt_robot, writer):
    volunteer = ScriptedVolunteer([HIT], rt_robot.identity.limits, is_repeating=True)
    loop = _loop(rt_robot, volunteer.input)
    arbiter = loop._arbiter
    volunteer.bind(loop).input.start()
    loop.start()
    try:
        loop.start_session(writer, quota=2)
        assert arbiter.owner == TELEOP_OWNER
        with pytest.raises(RobotError, match="Human session"):
            arbiter.acquire("Robot learns")
        loop.run_trials(2, timeout_s=30)
        _wait = loop.snapshot
        for _ in range(500):
            if _wait().state == "idle":
                break
            threading.Event().wait(0.01)
        assert loop.snapshot().state == "idle"
        assert "complete" in loop.snapshot().message
        assert arbiter.owner is None
    finally:
        loop.stop()


def _stepwise_policy(loop, limits, on_launched):
    """Launch once, then hand control to `on_launched(ms_since_launch) -> ScriptedFrame`."""
    state = {"launched_at": None, "pressed": False}
    clock = __import__("time").monotonic

    def policy(elapsed_s: float) -> ScriptedFrame:
        snap = loop.snapshot()
        if snap.state == "armed" and not state["pressed"]:
            state["pressed"] = True
            return ScriptedFrame(0, 0, 0, 0.97, events=("launch",))
        if snap.state in ("launched", "striking", "outcome") or state["launched_at"] is not None:
            if state["launched_at"] is None:
                state["launched_at"] = clock()
            return on_launched((clock() - state["launched_at"]) * 1000.0)
        return ScriptedFrame(0, 0, 0, 0.97)

    return policy


def test_input_lost_during_the_swing_stops_the_arm_and_aborts(rt_sim, rt_robot, writer, wait_until):
    limits = rt_robot.identity.limits
    aim = angles_to_stick(HITTING_THETA1_DEG, HITTING_THETA2_DEG, limits)
    holder = {}

    def after_launch(ms: float) -> ScriptedFrame:
        if ms < 40:
            return ScriptedFrame(0, 0, 0, 0.97)
        if ms < 80:
            return ScriptedFrame(0, aim[0], aim[1], 0.97)  # strike starts
        return ScriptedFrame(0, aim[0], aim[1], 0.97, is_fresh=False)  # the device stalls

    source = ScriptedInput(lambda t: holder["policy"](t))
    loop = _loop(rt_robot, source)
    holder["policy"] = _stepwise_policy(loop, limits, after_launch)
    source.start()
    loop.start()
    try:
        loop.start_session(writer, quota=5)
        (record,) = loop.run_trials(1, timeout_s=30)
        assert record.outcome == "aborted"
        assert record.reason.startswith("input lost: no fresh scripted input")
        assert record.extra["is_struck"] is True
        # The swing (~500 ms to the hitting pose) was halted well short of it.
        wait_until(lambda: rt_sim.call(lambda fw: fw.strike_arm) != "striking", 15.0)
        assert rt_sim.call(lambda fw: fw.theta2_deg) < HITTING_THETA2_DEG - 5
        assert math.isfinite(record.delay_ms)
    finally:
        loop.stop()


def test_robot_estop_aborts_latches_and_reset_continues(rt_sim, rt_robot, writer, wait_until):
    limits = rt_robot.identity.limits

    def after_launch(ms: float) -> ScriptedFrame:
        return ScriptedFrame(0, 0, 0, 0.97)  # never strikes: the STOP comes first

    source = ScriptedInput(lambda t: holder["policy"](t))
    holder = {}
    loop = _loop(rt_robot, source)
    holder["policy"] = _stepwise_policy(loop, limits, after_launch)
    source.start()
    loop.start()
    try:
        loop.start_session(writer, quota=5)
        wait_until(lambda: loop.snapshot().state == "launched")
        rt_sim.press_estop_button()
        (record,) = loop.run_trials(1, timeout_s=30)
        assert record.outcome == "aborted"
        assert "emergency stop" in record.reason
        wait_until(lambda: loop.snapshot().state == "armed")
        snap = loop.snapshot()
        assert snap.is_stop_latched and "Reset" in snap.message
        loop.reset_stop().result(timeout=2)
        wait_until(lambda: not loop.snapshot().is_stop_latched)
        assert not rt_sim.call(lambda fw: fw.is_estopped)
        # The next trial plays normally.
        volunteer = ScriptedVolunteer([HIT], limits)
        volunteer.bind(loop).input.start()
        loop.set_active_input(volunteer.input)
        (after,) = loop.run_trials(1, timeout_s=30)
        assert after.outcome in ("hit", "miss") and after.trial_index == 2
    finally:
        loop.stop()


def test_link_cut_mid_trial_aborts_and_reconnect_plays_on(rt_sim, rt_robot, writer, wait_until):
    limits = rt_robot.identity.limits
    source = ScriptedInput(lambda t: holder["policy"](t))
    holder = {}
    loop = _loop(rt_robot, source)
    holder["policy"] = _stepwise_policy(loop, limits, lambda ms: ScriptedFrame(0, 0, 0, 0.97))
    source.start()
    loop.start()
    try:
        loop.start_session(writer, quota=5)
        wait_until(lambda: loop.snapshot().state == "launched")
        rt_sim.disconnect()
        (record,) = loop.run_trials(1, timeout_s=30)
        assert record.outcome == "aborted"
        assert "link" in record.reason
        rt_sim.restore()
        wait_until(lambda: rt_robot.is_connected, 15.0)
        volunteer = ScriptedVolunteer([HIT], limits)
        volunteer.bind(loop).input.start()
        loop.set_active_input(volunteer.input)
        (after,) = loop.run_trials(1, timeout_s=30)
        assert after.outcome in ("hit", "miss")
        assert after.trial_index == 2
    finally:
        loop.stop()


def test_operator_labels_when_the_sensor_is_not_used(rt_robot, writer, wait_until):
    volunteer = ScriptedVolunteer([HIT, HIT], rt_robot.identity.limits)
    loop = _loop(rt_robot, volunteer.input, use_hit_sensor=False)
    volunteer.bind(loop).input.start()
    loop.start()
    try:
        loop.start_session(writer, quota=2)
        wait_until(lambda: loop.snapshot().is_label_needed, 15.0)
        assert loop.snapshot().state == "outcome"
        loop.label("miss")
        (first,) = loop.run_trials(1, timeout_s=30)
        assert (first.outcome, first.outcome_source, first.reason) == ("miss", "operator", "")
        assert first.extra["robot_outcome"] in ("hit", "miss")
    finally:
        loop.stop()


def test_sensor_override_needs_and_keeps_a_reason(rt_robot, writer, wait_until):
    volunteer = ScriptedVolunteer([HIT], rt_robot.identity.limits)
    loop = _loop(rt_robot, volunteer.input, review_ms=60_000.0)
    volunteer.bind(loop).input.start()
    loop.start()
    try:
        loop.start_session(writer, quota=1)
        wait_until(lambda: loop.snapshot().pending_outcome is not None, 15.0)
        snap = loop.snapshot()
        assert snap.countdown_s is not None and snap.countdown_s > 50
        sensor = snap.pending_outcome
        other = "miss" if sensor == "hit" else "hit"
        loop.hold_review()
        loop.label(other, "ball clipped the frame, sensor saw it")
        (record,) = loop.run_trials(1, timeout_s=30)
        assert record.outcome == other
        assert record.outcome_source == "operator"
        assert record.reason == "ball clipped the frame, sensor saw it"
        assert record.extra["robot_outcome"] == sensor
    finally:
        loop.stop()


def test_no_strike_before_the_ball_passed_is_aborted(rt_robot, writer):
    source = ScriptedInput(lambda t: holder["policy"](t))
    holder = {}
    loop = _loop(rt_robot, source)
    holder["policy"] = _stepwise_policy(
        loop, rt_robot.identity.limits, lambda ms: ScriptedFrame(0, 0, 0, 0.97)
    )
    source.start()
    loop.start()
    try:
        loop.start_session(writer, quota=3)
        (record,) = loop.run_trials(1, timeout_s=30)
        assert record.outcome == "aborted"
        assert "no strike" in record.reason
        assert record.extra["is_struck"] is False
    finally:
        loop.stop()


def test_stop_from_the_input_sends_the_emergency_stop(rt_sim, rt_robot, wait_until):
    source = ScriptedInput([ScriptedFrame(0.0)], is_held_at_end=True)
    loop = _loop(rt_robot, source)
    source.start()
    loop.start()
    try:
        source.emit("stop")
        wait_until(lambda: rt_sim.call(lambda fw: fw.is_estopped), 15.0)
        # The STOP goes out on its own thread: the robot may latch before this tick's snapshot.
        wait_until(lambda: loop.snapshot().is_stop_latched, 15.0)
        assert "STOP pressed" in loop.snapshot().stop_reason
    finally:
        loop.stop()


def test_sweep_mode_freezes_the_moving_level_at_the_launch(rt_robot, writer):
    volunteer = ScriptedVolunteer([HIT], rt_robot.identity.limits, launch_after_ms=137.0)
    loop = _loop(rt_robot, volunteer.input, speed_mode="sweep", sweep_period_s=1.0)
    volunteer.bind(loop).input.start()
    loop.start()
    try:
        levels = set()
        for _ in range(20):
            levels.add(round(loop.snapshot().speed, 2))
            threading.Event().wait(0.01)
        assert len(levels) > 5  # the level sweeps on its own
        loop.start_session(writer, quota=1)
        (record,) = loop.run_trials(1, timeout_s=30)
        assert record.extra["speed_mode"] == "sweep"
        assert 0.0 <= record.speed <= 1.0
        assert record.speed != HIT.speed  # the sweep, not the stick, chose it
    finally:
        loop.stop()


def test_bad_requests_are_refused_in_words(rt_robot):
    loop = _loop(rt_robot, ScriptedInput([ScriptedFrame(0.0)]))
    with pytest.raises(ValueError, match="quota"):
        loop.start_session(None, quota=0)
    with pytest.raises(ValueError, match="hit or miss"):
        loop.label("maybe")
    with pytest.raises(ValueError, match="strike_trigger"):
        TeleopSettings(strike_trigger="sometimes")
    loop.stop()


def test_a_stop_during_the_review_keeps_the_sensor_outcome(rt_sim, rt_robot, writer, wait_until):
    volunteer = ScriptedVolunteer([HIT], rt_robot.identity.limits)
    loop = _loop(rt_robot, volunteer.input, review_ms=60_000.0)
    volunteer.bind(loop).input.start()
    loop.start()
    try:
        loop.start_session(writer, quota=2)
        wait_until(lambda: loop.snapshot().pending_outcome is not None, 15.0)
        sensor = loop.snapshot().pending_outcome
        rt_sim.press_estop_button()
        (record,) = loop.run_trials(1, timeout_s=30)
        assert (record.outcome, record.outcome_source) == (sensor, "sensor")
        wait_until(lambda: loop.snapshot().is_stop_latched, 15.0)
    finally:
        loop.stop()


def test_the_link_lost_words_go_when_the_driver_reconnects(rt_sim, rt_robot, wait_until):
    """Between sessions nothing else rewrites the trial panel's words: once the driver has
    reconnected by itself they must not keep saying the link is lost."""
    loop = _loop(rt_robot, ScriptedInput(lambda t: ScriptedFrame(0, 0, 0, 0.5)))
    loop.start()
    try:
        wait_until(lambda: loop.snapshot().is_robot_connected, 15.0)
        rt_sim.disconnect()
        wait_until(lambda: loop.snapshot().message == LINK_LOST_MESSAGE, 15.0)
        rt_sim.restore()
        wait_until(lambda: rt_robot.is_connected, 15.0)
        wait_until(lambda: loop.snapshot().message == "Start a session to play.", 15.0)
    finally:
        loop.stop()
