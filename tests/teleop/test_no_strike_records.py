"""A human trial's row says what physically happened (issue 24): without a strike, ΔT and the
angles are no value (null on disk, empty in the CSV, "–" in `sessions show`) whatever ended
the trial, the aim on screen and the commanded speed are kept beside them in `extra`; a trial
the robot never ran writes no row; a launch sent but never answered is still recorded.
Against the real-time simulated Robota over a pty (the robot refusing or not answering is
played by a thin wrapper around the connected SerialRobot)."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable

import pytest
from teleop_test_helpers import (
    TRIAL_TEST_LINK_SILENCE_S,
    TRIAL_TEST_TIMEOUT_S,
    TRIAL_TEST_WATCHDOG_MS,
)

from robota_gui.cli import main
from robota_gui.inputs import ScriptedFrame, ScriptedInput
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.robot.interface import JointLimits, RobotError, RobotEvent
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import start_embedded_simulator
from robota_gui.storage import SessionStore, export_csv, read_csv
from robota_gui.storage.records import AbortCause
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.teleop import FixedRobot, TeleopLoop, TeleopSettings, angles_to_stick
from robota_gui.teleop.teleop_loop import NO_STRIKE_REASON

# Plays in real time: .ci/run runs it again with the CPU saturated.
pytestmark = pytest.mark.timing

SPEED = 0.93
#: The aim the volunteer holds on screen (the issue's example): far from the rest pose 0/0.
AIM_DEG = (-41.9, -41.9)
NO_STRIKE = ("delay_ms", "theta1_deg", "theta2_deg")


class _AimHolder:
    """Holds the stick at AIM_DEG, presses launch whenever the loop is armed, never strikes
    (the button trigger strikes only on a second press)."""

    def __init__(self, limits: JointLimits) -> None:
        self.loop: TeleopLoop | None = None
        self.aim = angles_to_stick(*AIM_DEG, limits)
        self.is_playing = True
        # Launch no more once the session holds this many rows: a test that stops playing
        # after its last trial could otherwise see one more launched before it says so.
        self.max_trials: int | None = None
        self._last_press = 0.0
        self.input = ScriptedInput(self, name="aim holder")

    def __call__(self, elapsed_s: float) -> ScriptedFrame:
        frame = ScriptedFrame(0, self.aim[0], self.aim[1], SPEED)
        snap = self.loop.snapshot() if self.loop is not None else None
        now = time.monotonic()
        if (
            snap is not None
            and self.is_playing
            and (self.max_trials is None or len(snap.trials) < self.max_trials)
            and snap.state == "armed"
            and not snap.is_stop_latched
            and now - self._last_press > 0.3
        ):
            self._last_press = now
            return ScriptedFrame(0, self.aim[0], self.aim[1], SPEED, events=("launch",))
        return frame


class _Wrapped:
    """The connected SerialRobot, but `launch` does what `on_launch` says; `inject` hands the
    loop an event as if the robot had sent it."""

    def __init__(self, robot: SerialRobot, on_launch: Callable[[SerialRobot, float], float]):
        self._robot = robot
        self._on_launch = on_launch
        self._callbacks: list[Callable[[RobotEvent], None]] = []
        self.n_launches = 0

    def __getattr__(self, name: str):
        return getattr(self._robot, name)

    def launch(self, speed: float) -> float:
        self.n_launches += 1
        return self._on_launch(self._robot, speed)

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        self._callbacks.append(callback)
        return self._robot.subscribe(callback)

    def inject(self, event: RobotEvent) -> None:
        for callback in self._callbacks:
            callback(event)


def _play(robot, writer, **settings) -> tuple[TeleopLoop, _AimHolder]:
    holder = _AimHolder(robot.identity.limits)
    options = {"review_ms": 0.0, "strike_trigger": "button", **settings}
    loop = TeleopLoop(
        FixedRobot(robot), [holder.input], arbiter=ControlArbiter(),
        settings=TeleopSettings(**options),
    )  # fmt: skip
    holder.loop = loop
    holder.input.start()
    loop.start()
    return loop, holder


def _recorder(robot, kinds: tuple[str, ...]) -> dict[str, list]:
    got: dict[str, list] = {k: [] for k in kinds}
    robot.subscribe(lambda ev: got[ev.kind].append(ev) if ev.kind in got else None)
    return got


@pytest.fixture
def short_sim():
    """A simulator whose ΔT limit is 1200 ms, so a trial never struck ends soon."""
    handle = start_embedded_simulator(
        seed=3, realtime=True, wear_per_launch=0.0, limits=JointLimits(delay_max_ms=1200.0),
        watchdog_ms=TRIAL_TEST_WATCHDOG_MS,
    )  # fmt: skip
    robot = SerialRobot(
        handle.url, timeout_s=TRIAL_TEST_TIMEOUT_S, link_silence_s=TRIAL_TEST_LINK_SILENCE_S
    )
    robot.connect()
    yield handle, robot
    robot.disconnect()
    handle.close()


def _assert_no_strike_row(record) -> None:
    assert all(math.isnan(getattr(record, name)) for name in NO_STRIKE), record
    assert record.speed == SPEED  # the robot's report of its launch
    extra = record.extra
    assert extra["is_struck"] is False and extra["t_strike_ms"] is None
    assert extra["commanded_speed"] == SPEED
    assert (extra["aim_theta1_deg"], extra["aim_theta2_deg"]) == pytest.approx(AIM_DEG, abs=0.5)


def test_a_trial_without_a_strike_is_recorded_one_way_whatever_ended_it(
    short_sim, writer, sessions_dir, wait_until, tmp_path, capsys
):
    _sim, robot = short_sim
    events = _recorder(robot, ("trial_done",))
    loop, holder = _play(robot, writer)
    holder.max_trials = 2
    try:
        loop.start_session(writer, quota=5)
        # Trial 1: the operator's STOP while the ball flies, before any strike.
        wait_until(lambda: loop.snapshot().state == "launched", 15.0)
        loop.emergency_stop("STOP pressed")
        (stopped,) = loop.run_trials(1, timeout_s=30)
        wait_until(lambda: loop.snapshot().is_stop_latched, 15.0)
        loop.reset_stop().result(timeout=15.0)
        # Trial 2: the ball passes and no strike comes before the robot's ΔT limit.
        (passed,) = loop.run_trials(1, timeout_s=30)
        holder.is_playing = False
    finally:
        loop.stop()
    assert (stopped.abort_cause, passed.abort_cause) == (
        AbortCause.STOP_PRESSED, AbortCause.NO_STRIKE)  # fmt: skip
    assert passed.reason == NO_STRIKE_REASON
    # The robot's TRIAL_DONE of the passed ball said it saw no strike (dt=-).
    assert math.isnan(float(events["trial_done"][-1].data["delay_ms"]))
    for record in (stopped, passed):
        _assert_no_strike_row(record)
    store = SessionStore(sessions_dir)
    on_disk = store.load(writer.session_id).trials
    assert [t.trial_uid for t in on_disk] == [stopped.trial_uid, passed.trial_uid]
    for row in on_disk:
        _assert_no_strike_row(row)
    lines = (store.folder(writer.session_id) / LOG_FILE).read_bytes().splitlines()
    for line in (x for x in lines if x.startswith(b"[")):
        assert json.loads(line)[5:8] == [None, None, None]  # null, not 0.0 nor the aim
    out = tmp_path / "human.csv"
    assert export_csv(store, None, out).ok
    for row in read_csv(out):
        assert (row["delay_ms"], row["theta1_deg"], row["theta2_deg"]) == (None, None, None)
        assert row["speed"] == SPEED
    assert main(["--sessions", str(store.root), "sessions", "show", writer.session_id,
                 "--trials"]) == 0  # fmt: skip
    shown = [x.split() for x in capsys.readouterr().out.splitlines() if x.startswith("  ")]
    rows = [x for x in shown if x and x[0] in ("1", "2")]
    assert [x[3:6] for x in rows] == [["–", "–", "–"]] * 2


def _refused(robot: SerialRobot, speed: float) -> float:
    raise RobotError("rejected", "LAUNCH: v=1.500 is out of range.", refusal="RANGE")


def test_a_launch_the_robot_refused_writes_no_row_and_says_why(
    rt_robot, writer, sessions_dir, wait_until
):
    calls = {"n": 0}

    def refuse_first(robot: SerialRobot, speed: float) -> float:
        calls["n"] += 1
        return _refused(robot, speed) if calls["n"] == 1 else robot.launch(speed)

    wrapped = _Wrapped(rt_robot, refuse_first)
    messages: list[str] = []
    loop, holder = _play(wrapped, writer)
    holder.max_trials = 1
    try:
        loop.start_session(writer, quota=3)
        wait_until(lambda: messages.append(loop.snapshot().message) or calls["n"] >= 2, 15.0)
        (record,) = loop.run_trials(1, timeout_s=30)
        holder.is_playing = False
    finally:
        loop.stop()
    said = [m for m in messages if "RANGE" in m]
    assert said and said[0].startswith("Not launched (RANGE), nothing recorded")
    assert "out of range" in said[0]
    assert record.trial_index == 1  # the refused launch took no index
    assert len(SessionStore(sessions_dir).load(writer.session_id).trials) == 1


def test_a_trial_the_robot_reports_never_started_writes_no_row(
    rt_robot, writer, sessions_dir, wait_until
):
    """A driver that answers a refused launch with a TRIAL_DONE whose `is_started` is false
    (the contract's TrialResult fields): the loop drops the trial and plays on."""
    wrapped: _Wrapped

    def report_refusal(robot: SerialRobot, speed: float) -> float:
        if wrapped.n_launches > 1:
            return robot.launch(speed)
        data = {
            "outcome": "aborted",
            "is_started": False,
            "refusal": "ESTOP",
            "reason": "the e-stop is latched",
            "speed": math.nan,
            "delay_ms": math.nan,
        }
        wrapped.inject(RobotEvent("trial_done", None, time.monotonic(), None, data))
        return round(speed, 3)  # fmt: skip

    wrapped = _Wrapped(rt_robot, report_refusal)
    messages: list[str] = []
    loop, holder = _play(wrapped, writer)
    holder.max_trials = 1
    try:
        loop.start_session(writer, quota=3)
        wait_until(
            lambda: messages.append(loop.snapshot().message) or wrapped.n_launches >= 2, 15.0
        )
        (record,) = loop.run_trials(1, timeout_s=30)
        holder.is_playing = False
    finally:
        loop.stop()
    said = [m for m in messages if m.startswith("Not recorded")]
    assert said and "ESTOP" in said[0] and "e-stop is latched" in said[0]
    assert record.trial_index == 1 and record.speed == SPEED
    assert len(SessionStore(sessions_dir).load(writer.session_id).trials) == 1


def test_a_launch_sent_but_never_answered_is_recorded(short_sim, writer, sessions_dir):
    """The LAUNCH went out and its ACK was lost: the robot's LAUNCHED report decides the
    speed. When no report comes either, the row says the ball may have been launched and
    its speed is no value; either way the ball is not lost from the record."""
    _sim, robot = short_sim

    def launched_unanswered(robot: SerialRobot, speed: float) -> float:
        if wrapped.n_launches == 1:
            robot.launch(speed)  # the ball goes; the host is told nothing came back
        raise RobotError("no_reply", "The robot did not answer LAUNCH within 2.0 s (3 tries).")

    wrapped = _Wrapped(robot, launched_unanswered)
    loop, holder = _play(wrapped, writer, result_timeout_ms=1500.0)
    holder.max_trials = 2
    try:
        loop.start_session(writer, quota=3)
        first, second = loop.run_trials(2, timeout_s=30)
        holder.is_playing = False
    finally:
        loop.stop()
    assert first.outcome == "aborted" and first.reason == NO_STRIKE_REASON
    assert first.speed == SPEED  # the robot's LAUNCHED v
    assert first.extra["is_launch_unconfirmed"] is True
    assert all(math.isnan(getattr(first, n)) for n in NO_STRIKE)
    assert (second.outcome, second.abort_cause) == ("aborted", AbortCause.NO_RESULT)
    assert "may have been launched" in second.reason
    assert math.isnan(second.speed) and second.extra["commanded_speed"] == SPEED
    assert [t.trial_index for t in SessionStore(sessions_dir).load(writer.session_id).trials] == [
        1, 2]  # fmt: skip
