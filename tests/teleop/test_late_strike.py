"""A strike after the ball passed, on the real-time simulated Robota over a pty: saved as a miss
with the robot-clock ΔT (a failed demonstration, the paper's section II-B), while a trial never
struck before ΔT reaches the robot's limit is still saved as aborted, and faults still abort."""

from __future__ import annotations

import math
import threading
import time

import pytest
from teleop_test_helpers import (
    TRIAL_TEST_LINK_SILENCE_S,
    TRIAL_TEST_TIMEOUT_S,
    TRIAL_TEST_WATCHDOG_MS,
)

from robota_gui.inputs import ScriptedFrame, ScriptedInput
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.robot.interface import JointLimits
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import start_embedded_simulator
from robota_gui.storage import SessionStore
from robota_gui.teleop import FixedRobot, TeleopLoop, TeleopSettings, angles_to_stick
from robota_gui.teleop.teleop_loop import NO_STRIKE_REASON

# Plays in real time: .ci/run runs it again with the CPU saturated.
pytestmark = pytest.mark.timing

SPEED = 0.97
#: Where the late strike aims (any reachable pose; the ball is gone whatever it is).
LATE_AIM_DEG = (-20.0, -10.0)


def _recorder(robot, kinds: tuple[str, ...]) -> dict[str, list]:
    """The robot's own events, as it reported them (robot-clock stamps)."""
    got: dict[str, list] = {k: [] for k in kinds}
    lock = threading.Lock()

    def on(ev) -> None:
        if ev.kind in got:
            with lock:
                got[ev.kind].append(ev)

    robot.subscribe(on)
    return got


class _LateVolunteer:
    """Launches once, keeps the stick centred until the loop says the ball passed, then (when
    `strikes`) waits `late_by_ms` more and pushes the stick; notes what the snapshot showed."""

    def __init__(self, limits: JointLimits, *, strikes: bool, late_by_ms: float = 150.0) -> None:
        self.loop: TeleopLoop | None = None
        self.strikes = strikes
        self.late_by_ms = late_by_ms
        self.aim = angles_to_stick(*LATE_AIM_DEG, limits)
        self.passed_at: float | None = None
        self.passed_messages: set[str] = set()
        self.passed_countdowns: list[float] = []
        self._pressed = False
        self.input = ScriptedInput(self, name="late volunteer")

    def __call__(self, elapsed_s: float) -> ScriptedFrame:
        snap = self.loop.snapshot() if self.loop is not None else None
        if snap is None:
            return ScriptedFrame(0, 0, 0, SPEED)
        if snap.state == "armed" and not self._pressed:
            self._pressed = True
            return ScriptedFrame(0, 0, 0, SPEED, events=("launch",))
        if snap.is_ball_passed and snap.state == "launched":
            if self.passed_at is None:
                self.passed_at = time.monotonic()
            self.passed_messages.add(snap.message)
            if snap.countdown_s is not None:
                self.passed_countdowns.append(snap.countdown_s)
        late = self.passed_at is not None and (
            (time.monotonic() - self.passed_at) * 1000.0 >= self.late_by_ms
        )
        if self.strikes and late and snap.state in ("launched", "striking"):
            return ScriptedFrame(0, self.aim[0], self.aim[1], SPEED)
        return ScriptedFrame(0, 0, 0, SPEED)


def _play_one(robot, volunteer: _LateVolunteer, writer, **settings):
    options = {"review_ms": 0.0, "strike_trigger": "deflection", **settings}
    loop = TeleopLoop(
        FixedRobot(robot),
        [volunteer.input],
        arbiter=ControlArbiter(),
        settings=TeleopSettings(**options),
    )
    volunteer.loop = loop
    volunteer.input.start()
    loop.start()
    return loop


def test_a_strike_after_the_ball_passed_is_a_miss_with_the_robot_clock_delay(
    rt_robot, writer, sessions_dir
):
    events = _recorder(rt_robot, ("launched", "strike_started", "trial_done", "miss", "hit"))
    volunteer = _LateVolunteer(rt_robot.identity.limits, strikes=True)
    loop = _play_one(rt_robot, volunteer, writer)
    try:
        loop.start_session(writer, quota=3)
        (record,) = loop.run_trials(1, timeout_s=30)
    finally:
        loop.stop()
    (launched,) = events["launched"]
    (strike,) = events["strike_started"]
    (done,) = events["trial_done"]
    # The robot had decided the ball passed unstruck before the stick moved.
    assert done.data["outcome"] == "miss" and done.t_robot_ms < strike.t_robot_ms
    assert len(events["miss"]) == 1 and not events["hit"]
    assert "id" not in strike.data and "delay_ms" not in strike.data  # outside the trial
    assert record.outcome == "miss"
    assert record.outcome_source == "sensor"
    assert record.reason == ""
    # ΔT: the robot's STRIKE_STARTED stamp minus its LAUNCHED stamp, nothing from the host.
    assert record.delay_ms == round(strike.t_robot_ms - launched.t_robot_ms, 3)
    assert done.t_robot_ms - launched.t_robot_ms < record.delay_ms < 2000.0
    assert (record.theta1_deg, record.theta2_deg) == (
        strike.data["theta1_deg"],
        strike.data["theta2_deg"],
    )
    assert (record.theta1_deg, record.theta2_deg) == pytest.approx(LATE_AIM_DEG, abs=1.0)
    assert record.speed == launched.data["speed"] == SPEED
    extra = record.extra
    assert extra["is_late_strike"] is True and extra["is_struck"] is True
    assert extra["is_ball_passed"] is True
    assert extra["t_ball_passed_ms"] == done.t_robot_ms
    assert extra["t_launch_ms"] == launched.t_robot_ms
    assert extra["t_strike_ms"] == strike.t_robot_ms
    assert "after the ball passed" in extra["note"]
    assert extra["robot_outcome"] == "miss"
    states = [s for s, _t, _r in extra["transitions"]]
    assert states == ["armed", "launched", "striking", "outcome"]
    robot_times = {s: r for s, _t, r in extra["transitions"]}
    assert robot_times["striking"] == strike.t_robot_ms
    # The volunteer was told, and the window counted down on the robot clock from ≤ 2 s.
    assert any("Ball passed" in m and "strike to finish" in m for m in volunteer.passed_messages)
    assert volunteer.passed_countdowns and max(volunteer.passed_countdowns) < 2.0
    # What is on disk is the same row, with the swing's telemetry.
    store = SessionStore(sessions_dir)
    (on_disk,) = store.load(writer.session_id).trials
    assert (on_disk.outcome, on_disk.delay_ms) == ("miss", record.delay_ms)
    samples = store.load_samples(writer.session_id, 1)
    assert samples["tel_t_robot_ms"].max() > strike.t_robot_ms  # the late swing was seen


def test_a_trial_never_struck_is_aborted_once_delta_t_reaches_the_robot_limit(writer, sessions_dir):
    """A robot reporting a short ΔT limit (1200 ms): the wait ends on its limit, robot clock."""
    limits = JointLimits(delay_max_ms=1200.0)
    sim = start_embedded_simulator(
        seed=3,
        realtime=True,
        wear_per_launch=0.0,
        limits=limits,
        watchdog_ms=TRIAL_TEST_WATCHDOG_MS,
    )
    robot = SerialRobot(
        sim.url,
        timeout_s=TRIAL_TEST_TIMEOUT_S,
        link_silence_s=TRIAL_TEST_LINK_SILENCE_S,
    )
    robot.connect()
    try:
        assert robot.identity.limits.delay_max_ms == 1200.0
        events = _recorder(robot, ("launched", "trial_done"))
        volunteer = _LateVolunteer(robot.identity.limits, strikes=False)
        loop = _play_one(robot, volunteer, writer)
        try:
            loop.start_session(writer, quota=3)
            (record,) = loop.run_trials(1, timeout_s=30)
            stamp_after = robot.latest_state().t_robot_ms
        finally:
            loop.stop()
    finally:
        robot.disconnect()
        sim.close()
    (launched,) = events["launched"]
    (done,) = events["trial_done"]
    assert record.outcome == "aborted"
    assert record.reason == NO_STRIKE_REASON
    # No strike: no ΔT and no angles, though the robot's TRIAL_DONE carried its pose (t1 t2).
    assert all(math.isnan(v) for v in (record.delay_ms, record.theta1_deg, record.theta2_deg))
    assert record.speed == done.data["speed"]
    assert record.extra["is_struck"] is False and record.extra["is_late_strike"] is False
    assert record.extra["is_ball_passed"] is True
    assert volunteer.passed_at is not None  # the volunteer was offered the late strike
    # Open until ΔT reached the limit on the robot clock: the host carries the robot's
    # freshest stamp on by its own clock, so the trial lasted at least the limit in host time
    # too (this simulator's clock runs at the host's rate). The telemetry kept of the wait may
    # lag the robot on a starved host, so it bounds the wait loosely, from both sides.
    times = {s: t for s, t, _r in record.extra["transitions"]}
    assert (times["outcome"] - times["launched"]) * 1000.0 >= 1200.0 - 30.0
    samples = SessionStore(sessions_dir).load_samples(writer.session_id, 1)
    waited_ms = samples["tel_t_robot_ms"].max() - launched.t_robot_ms
    assert 1200.0 - 500.0 < waited_ms < 1200.0 + 1000.0
    assert done.t_robot_ms - launched.t_robot_ms < 1000.0  # the robot decided long before
    assert stamp_after - launched.t_robot_ms >= 1200.0


def test_a_fault_while_waiting_for_a_late_strike_aborts(rt_sim, rt_robot, writer, wait_until):
    volunteer = _LateVolunteer(rt_robot.identity.limits, strikes=False)
    loop = _play_one(rt_robot, volunteer, writer)
    try:
        loop.start_session(writer, quota=3)
        wait_until(lambda: loop.snapshot().is_ball_passed, 15.0)
        rt_sim.press_estop_button()
        (record,) = loop.run_trials(1, timeout_s=30)
        assert record.outcome == "aborted"
        assert "emergency stop" in record.reason
        assert not loop.snapshot().is_ball_passed
    finally:
        loop.stop()


def test_without_a_hit_sensor_the_operator_labels_a_late_strike(writer, wait_until):
    sim = start_embedded_simulator(
        seed=3,
        realtime=True,
        wear_per_launch=0.0,
        has_hit_sensor=False,
        watchdog_ms=TRIAL_TEST_WATCHDOG_MS,
    )
    robot = SerialRobot(
        sim.url,
        timeout_s=TRIAL_TEST_TIMEOUT_S,
        link_silence_s=TRIAL_TEST_LINK_SILENCE_S,
    )
    robot.connect()
    events = _recorder(robot, ("launched", "strike_started"))
    volunteer = _LateVolunteer(robot.identity.limits, strikes=True)
    loop = _play_one(robot, volunteer, writer)
    try:
        loop.start_session(writer, quota=3)
        wait_until(lambda: loop.snapshot().is_label_needed, 15.0)
        assert "after the ball passed" in loop.snapshot().message
        loop.label("miss")
        (record,) = loop.run_trials(1, timeout_s=30)
    finally:
        loop.stop()
        robot.disconnect()
        sim.close()
    (launched,) = events["launched"]
    (strike,) = events["strike_started"]
    assert (record.outcome, record.outcome_source) == ("miss", "operator")
    assert record.extra["robot_outcome"] == "unknown"
    assert record.delay_ms == round(strike.t_robot_ms - launched.t_robot_ms, 3)
    assert record.extra["is_late_strike"] is True


def test_a_strike_past_the_robot_limit_is_no_strike_in_time(writer):
    """No telemetry and a robot clock 4× the host's: the host's guess of the robot clock lags,
    so the stick moves when the robot's ΔT is already past 2000 ms. The robot's stamps decide:
    no strike in time, aborted (not a miss with an out-of-range ΔT)."""
    scale = 4.0
    sim = start_embedded_simulator(
        seed=3,
        realtime=True,
        wear_per_launch=0.0,
        clock_ms=lambda: time.monotonic() * 1000.0 * scale,
        watchdog_ms=int(TRIAL_TEST_WATCHDOG_MS * scale),
    )
    robot = SerialRobot(
        sim.url,
        timeout_s=TRIAL_TEST_TIMEOUT_S,
        link_silence_s=TRIAL_TEST_LINK_SILENCE_S,
        telemetry_hz=0,
    )
    robot.connect()
    events = _recorder(robot, ("launched", "strike_started"))
    volunteer = _LateVolunteer(robot.identity.limits, strikes=True, late_by_ms=450.0)
    loop = _play_one(robot, volunteer, writer)
    try:
        loop.start_session(writer, quota=3)
        (record,) = loop.run_trials(1, timeout_s=30)
    finally:
        loop.stop()
        robot.disconnect()
        sim.close()
    (launched,) = events["launched"]
    (strike,) = events["strike_started"]
    robot_delay_ms = strike.t_robot_ms - launched.t_robot_ms
    assert robot_delay_ms >= 2000.0
    assert record.outcome == "aborted"
    assert record.reason.startswith("no strike in time")
    assert f"{robot_delay_ms:.0f} ms" in record.reason
    assert record.extra["is_struck"] is True


def test_a_sensor_that_cannot_tell_leaves_the_call_to_the_operator(writer, wait_until):
    """A robot that has `hit_sensor` in its caps but reports `out=unknown` for a trial: the
    trial is the operator's to label, never saved as the sensor's miss."""
    from robota_gui.robot.sim_link import SimFaults, SimulatorHandle, _PtyEnd
    from robota_gui.robot.simulated_robota import SimulatedRobota
    from robota_gui.robot.wire import crc16_ccitt

    class _SensorCannotTell(SimulatedRobota):
        def _cmd_hello(self, frame, now):
            reply = super()._cmd_hello(frame, now).replace(b"caps=", b"caps=hit_sensor,")
            body = reply[1 : reply.rindex(b"*")]
            return b"$" + body + b"*" + f"{crc16_ccitt(body):04X}".encode() + b"\n"

    firmware = _SensorCannotTell(
        seed=3, wear_per_launch=0.0, has_hit_sensor=False, watchdog_ms=TRIAL_TEST_WATCHDOG_MS
    )
    sim = SimulatorHandle(firmware, _PtyEnd(), SimFaults(), seed=3)
    robot = SerialRobot(
        sim.url,
        timeout_s=TRIAL_TEST_TIMEOUT_S,
        link_silence_s=TRIAL_TEST_LINK_SILENCE_S,
    )
    robot.connect()
    assert robot.identity.has_hit_sensor
    volunteer = _LateVolunteer(robot.identity.limits, strikes=True)
    loop = _play_one(robot, volunteer, writer)
    try:
        loop.start_session(writer, quota=3)
        wait_until(lambda: loop.snapshot().is_label_needed, 15.0)
        assert "could not tell" in loop.snapshot().message
        loop.label("hit")
        (record,) = loop.run_trials(1, timeout_s=30)
    finally:
        loop.stop()
        robot.disconnect()
        sim.close()
    assert (record.outcome, record.outcome_source) == ("hit", "operator")
