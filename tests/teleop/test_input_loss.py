"""The input-loss policy against the real-time simulated Robota over a pty: a gap holds the arm
and play resumes; a gap past the limit aborts, decided by the system; an SDL virtual pad
unplugged mid-swing stops the swing on the tick the loss is seen, every time.

Assertions are structural (which tick sent the STOP, what the robot reported), never on
wall-clock milliseconds, so a busy machine cannot make them pass or fail."""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import replace

import numpy as np
import pytest
from teleop_test_helpers import TRIAL_TEST_LINK_SILENCE_S, TRIAL_TEST_TIMEOUT_S

from robota_gui.inputs import (
    KeyboardInput,
    ProfileStore,
    PygameJoystick,
    ScriptedFrame,
    ScriptedInput,
    VirtualJoystick,
)
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop import FixedRobot, TeleopLoop, TeleopSettings, angles_to_stick

# Plays in real time: .ci/run runs it again with the CPU saturated.
pytestmark = pytest.mark.timing

SPEED = 0.97
#: A long swing from home (0, 0): about 100° at the robot's swing speed, some 200 ms.
FAR_AIM_DEG = (-100.0, -90.0)


class _GapVolunteer:
    """Launches, then follows `after_launch(ms) -> ScriptedFrame`; notes what the loop showed."""

    def __init__(self, after_launch) -> None:
        self.loop: TeleopLoop | None = None
        self.after_launch = after_launch
        self.launched_at: float | None = None
        self.was_held = False
        self.gap_ms_max = 0.0
        self._pressed = False
        self.input = ScriptedInput(self, name="gap volunteer")

    def __call__(self, elapsed_s: float) -> ScriptedFrame:
        snap = self.loop.snapshot() if self.loop is not None else None
        if snap is None:
            return ScriptedFrame(0, 0, 0, SPEED)
        if snap.state == "armed" and not self._pressed:
            self._pressed = True
            return ScriptedFrame(0, 0, 0, SPEED, events=("launch",))
        if self.launched_at is None and snap.state != "armed" and self._pressed:
            self.launched_at = time.monotonic()
        if self.launched_at is None:
            return ScriptedFrame(0, 0, 0, SPEED)
        self.was_held = self.was_held or snap.is_arm_held
        self.gap_ms_max = max(self.gap_ms_max, snap.input_gap_ms)
        return self.after_launch((time.monotonic() - self.launched_at) * 1000.0)


def _start(robot, source, **settings) -> TeleopLoop:
    options = {"review_ms": 0.0, "strike_trigger": "deflection", **settings}
    loop = TeleopLoop(
        FixedRobot(robot), [source], arbiter=ControlArbiter(), settings=TeleopSettings(**options)
    )
    loop.start()
    return loop


def test_a_gap_before_the_strike_holds_the_arm_and_play_resumes(rt_robot, writer):
    aim = angles_to_stick(*FAR_AIM_DEG, rt_robot.identity.limits)

    def after_launch(ms: float) -> ScriptedFrame:
        if ms < 60:
            return ScriptedFrame(0, 0, 0, SPEED)
        if ms < 400:
            # The device stalls; from 250 ms its (stale) stick is pushed: no strike may start.
            x, y = aim if ms >= 250 else (0.0, 0.0)
            return ScriptedFrame(0, x, y, SPEED, is_fresh=False)
        return ScriptedFrame(0, aim[0], aim[1], SPEED)  # fresh again: the strike starts now

    volunteer = _GapVolunteer(after_launch)
    loop = _start(rt_robot, volunteer.input)
    volunteer.loop = loop
    volunteer.input.start()
    try:
        loop.start_session(writer, quota=3)
        (record,) = loop.run_trials(1, timeout_s=10)
    finally:
        loop.stop()
    assert record.outcome in ("hit", "miss"), record.reason
    assert volunteer.was_held  # the window was told the arm was held, and for how long
    assert volunteer.gap_ms_max > 0.0
    assert record.extra["input_gap_ms_max"] >= 100.0  # a real gap (past the source's timeout)
    # The strike began after the input came back (400 ms after the launch, host time), never
    # during the gap: its robot-clock onset is later than the gap's start could allow.
    assert record.extra["is_struck"] is True
    assert record.delay_ms > 250.0


def test_a_gap_past_the_limit_aborts_as_the_systems_decision(rt_robot, writer):
    def after_launch(ms: float) -> ScriptedFrame:
        return ScriptedFrame(0, 0, 0, SPEED, is_fresh=ms < 30)  # the device stalls for good

    volunteer = _GapVolunteer(after_launch)
    loop = _start(rt_robot, volunteer.input, input_loss_abort_ms=200.0)
    volunteer.loop = loop
    volunteer.input.start()
    try:
        loop.start_session(writer, quota=3)
        (record,) = loop.run_trials(1, timeout_s=10)
    finally:
        loop.stop()
    assert record.outcome == "aborted"
    assert record.reason.startswith("input lost: no fresh scripted input")
    assert (record.abort_cause, record.aborted_by) == (AbortCause.INPUT_LOST, AbortedBy.SYSTEM)
    assert record.outcome_source == "none"  # nobody decided an outcome
    assert record.extra["is_struck"] is False


@pytest.fixture
def joystick(tmp_path):
    # The slowest pump allowed, and (below) 50 Hz telemetry: the simulator shares this
    # process, and on a saturated CPU fewer Python threads busy at 200-500 Hz let it read its
    # pty in time.
    js = PygameJoystick(ProfileStore(tmp_path / "profiles"), pump_hz=200.0)
    js.start()
    yield js
    js.stop()


def _wait(predicate, timeout_s: float = 15.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not met within {timeout_s} s")
        time.sleep(0.005)  # not faster: this thread competes with the loop and the simulator


def _slow_swing(sim, deg_per_s: float) -> None:
    """Slow the simulated swing down, so that a starved test thread still unplugs the pad
    while the arm is swinging (the robot's speed is its own; the host reads it in HELLO)."""

    def slow(fw) -> None:
        fw.physics.params = replace(fw.physics.params, strike_speed_deg_per_s=deg_per_s)

    sim.call(slow)


def test_a_pad_unplugged_mid_swing_stops_the_swing_20_times_in_20(rt_sim, writer, joystick):
    """The issue's failure: 3 swings in 10 ran on after the unplug. Each of 20 unplugs comes at
    a different point of the swing (seeded); every swing must stop, the STOP sent on the very
    control tick that saw the loss, and the robot must report its strike arm halted short of
    the aim."""
    # 100° in 2 s: room for a starved test thread (and the simulator's thread, which shares
    # this process) to unplug the pad and hear the STOP while the arm still swings.
    _slow_swing(rt_sim, 50.0)
    rt_robot = SerialRobot(
        rt_sim.url,
        timeout_s=TRIAL_TEST_TIMEOUT_S,
        link_silence_s=TRIAL_TEST_LINK_SILENCE_S,
        telemetry_hz=50,
    )
    rt_robot.connect()
    rng = np.random.default_rng(2026)
    limits = rt_robot.identity.limits
    aim = angles_to_stick(*FAR_AIM_DEG, limits)
    operator = ScriptedInput([ScriptedFrame(0.0)], is_held_at_end=True, name="operator")
    operator.start()
    loop = TeleopLoop(
        FixedRobot(rt_robot),
        [joystick, operator],
        arbiter=ControlArbiter(),
        settings=TeleopSettings(review_ms=0.0, strike_trigger="deflection"),
    )
    committed: list = []

    def telemetry():
        return rt_robot.latest_state()

    loop.start()
    n_unplugged = n_attempts = 0
    try:
        loop.start_session(writer, quota=100)
        while n_unplugged < 20:
            n_attempts += 1
            assert n_attempts <= 30, f"only {n_unplugged} mid-swing unplugs in 30 tries"
            pad = VirtualJoystick.attach(4, 8, run_in_sdl=joystick.call_in_sdl_thread)
            _wait(lambda: joystick.latest().is_motion_allowed, what="pad ready")
            _wait(lambda: loop.snapshot().state == "armed", what="armed")
            _wait(lambda: not telemetry().trial_active and telemetry().launch_arm == "idle")
            n_stops = len(loop.swing_stops())
            n_trials = len(loop.snapshot().trials)
            # Like a volunteer, press again when a press went unheard (a busy machine).
            for _ in range(5):
                operator.emit("launch")
                with contextlib.suppress(AssertionError):
                    _wait(lambda: loop.snapshot().state != "armed", 1.0, what="launched")
                    break
            # Push the stick to the far aim (raw axes: deadzone 0.1, y inverted).
            pad.set_axis(0, (0.1 + abs(aim[0]) * 0.9) * np.sign(aim[0]))
            pad.set_axis(1, -(0.1 + abs(aim[1]) * 0.9) * np.sign(aim[1]))
            fraction = rng.uniform(0.1, 0.4)

            def mid_swing(f=fraction) -> bool:
                st = telemetry()
                return st.strike_arm == "striking" and st.theta1_deg < FAR_AIM_DEG[0] * f

            _wait(
                lambda: mid_swing() or loop.snapshot().state not in ("launched", "striking"),
                what="mid-swing",
            )
            if not mid_swing():
                # No swing to unplug in (the trial ended first, e.g. the ball passed while a
                # starved pad thread left the input stale): not a case of this test.
                pad.detach()
                _wait(lambda n=n_trials: len(loop.snapshot().trials) > n, what="trial saved")
                continue
            pad.detach()
            n_unplugged += 1
            _wait(lambda n=n_stops: len(loop.swing_stops()) > n, what="swing stop")
            stop = loop.swing_stops()[-1]
            assert stop.tick_stop_sent == stop.tick_loss_seen, (n_attempts, stop)
            assert stop.cause in (AbortCause.INPUT_UNPLUGGED, AbortCause.INPUT_LOST_IN_SWING)
            # The robot's own report: the strike arm out of its swing, short of the aim.
            _wait(lambda: telemetry().strike_arm != "striking", what="arm halted")
            assert telemetry().theta1_deg > FAR_AIM_DEG[0] + 2.0, (n_attempts, fraction, stop)
            _wait(lambda n=n_trials: len(loop.snapshot().trials) > n, what="trial saved")
            record = loop.snapshot().trials[-1]
            committed.append(record)
            if record.outcome == "aborted":
                assert record.aborted_by is AbortedBy.SYSTEM
                assert record.abort_cause in (
                    AbortCause.INPUT_UNPLUGGED,
                    AbortCause.INPUT_LOST_IN_SWING,
                )
    finally:
        loop.stop()
        rt_robot.disconnect()
    assert len(committed) == 20
    assert len(loop.swing_stops()) >= 20  # a skipped try may have stopped a swing too
    assert loop.snapshot().n_swing_stops == len(loop.swing_stops())


class _KeyboardPlayer:
    """A volunteer on the real `KeyboardInput`, fed as the window feeds it: a heartbeat every
    20 ms (the Qt filter's) and Space to launch, then to strike. `stall_when(snapshot)` says
    when the feeding "window" stalls (no heartbeat, no key) and `resume_when(snapshot)` when it
    comes back; a stall is ended by the loop's own state, never by a sleep."""

    def __init__(self, stall_when, resume_when) -> None:
        self.keyboard = KeyboardInput()
        self.loop: TeleopLoop | None = None
        self.stall_when, self.resume_when = stall_when, resume_when
        self.is_stalled = False
        self.n_stalls = 0
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._feed, name="window-feeder", daemon=True)

    def start(self) -> None:
        self.keyboard.start()
        self._thread.start()

    def stop(self) -> None:
        self._done.set()
        self._thread.join(timeout=5.0)

    def _tap(self) -> None:
        self.keyboard.press("Space")
        self.keyboard.release("Space")

    def _feed(self) -> None:
        launched = struck = False
        while not self._done.wait(0.02):
            snap = self.loop.snapshot() if self.loop is not None else None
            if snap is None:
                continue
            if self.is_stalled:
                if self.resume_when(snap):
                    self.is_stalled = False
                else:
                    continue  # the window is stalled: it beats no heartbeat, sends no key
            elif self.n_stalls == 0 and self.stall_when(snap):
                self.is_stalled, self.n_stalls = True, 1
                continue
            self.keyboard.heartbeat()
            if snap.state == "armed" and not launched:
                launched = True
                self._tap()
            elif snap.state == "launched" and launched and not struck:
                struck = True
                self._tap()  # the button trigger: a second press strikes


def _keyboard_trial(rt_robot, writer, player, **settings):
    loop = _start(rt_robot, player.keyboard, strike_trigger="button", **settings)
    player.loop = loop
    player.start()
    try:
        loop.start_session(writer, quota=3)
        (record,) = loop.run_trials(1, timeout_s=15)
        return record, loop.swing_stops()
    finally:
        player.stop()
        loop.stop()


def test_a_window_stall_mid_swing_loses_no_trial(rt_robot, writer):
    """Issue 25: keyboard trials were aborted as "input lost: no keyboard heartbeat for 107 ms"
    on a busy machine. A stall of the window (here 150 ms, from the strike on) is the window's,
    not the volunteer's: the swing runs on and the trial is decided as played."""
    player = _KeyboardPlayer(
        stall_when=lambda snap: snap.state == "striking",
        resume_when=lambda snap: snap.input_gap_ms >= 150.0 or snap.state != "striking",
    )
    record, stops = _keyboard_trial(rt_robot, writer, player)
    assert player.n_stalls == 1
    assert record.outcome in ("hit", "miss"), record.reason
    assert record.extra["is_struck"] is True and "is_swing_stopped" not in record.extra
    assert stops == []  # no STOP was sent into the swing
    assert record.extra["window_stall_ms_max"] >= 100.0  # the stall is measured and kept


def test_a_window_stall_past_its_allowance_is_recorded_as_the_windows(rt_robot, writer):
    """A stall longer than `stall_allowance_ms` gives the ball up, recorded as the window's
    stall, decided by the system, with the measured gap: never as the operator's input loss."""
    player = _KeyboardPlayer(
        stall_when=lambda snap: snap.state == "launched",
        resume_when=lambda snap: snap.state not in ("launched", "striking"),
    )
    record, _stops = _keyboard_trial(
        rt_robot, writer, player, stall_allowance_ms=100.0, input_loss_abort_ms=300.0
    )
    assert record.outcome == "aborted"
    assert (record.abort_cause, record.aborted_by) == (AbortCause.WINDOW_STALLED, AbortedBy.SYSTEM)
    assert record.outcome_source == "none"  # nobody decided an outcome
    assert record.reason.startswith("the window stalled: no keyboard heartbeat for ")
    assert record.extra["window_stall_ms_max"] > 100.0
