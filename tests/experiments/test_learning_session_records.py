"""A learning run's rows say what the robot physically did (issue 24, items 3 to 6): its own
report of speed, ΔT and angles (empty where it did not strike), the command beside it, no row
for a trial it never ran, the e-stop ending `learn` with exit code 4, no session left behind by
a refused run, and a robot without `trial` used all the same.

Each robot is the simulated Robota with one behaviour changed, served on a real pty and reached
through pyserial (as in tests/robot/test_foreign_robots.py); each keeps its own list of what it
did, which the rows are compared with.
"""

from __future__ import annotations

import math

import pytest

from robota_gui.cli import main as cli_main
from robota_gui.experiments.learning_session import LearningSession, LearnSettings
from robota_gui.learning.run_loop import RunStatus
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import SimFaults, SimulatorHandle, _PtyEnd
from robota_gui.robot.simulated_robota import ErrorCode, SimulatedRobota
from robota_gui.storage import SessionStore


class _LoggingRobota(SimulatedRobota):
    """Keeps every trial's result as it reported it (its own log, to compare rows with)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.log: dict[int, dict[str, object]] = {}

    def _finish(self, f, outcome: str, why: str, t: float) -> None:
        super()._finish(f, outcome, why, t)
        if f.trial_id:
            self.log[f.trial_id] = dict(self._results[f.trial_id])


class _ButtonAtLaunch(_LoggingRobota):
    """The operator presses the robot's red button 30 ms into its `at_launch`-th launch."""

    def __init__(self, *args, at_launch: int = 3, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.at_launch = at_launch
        self.is_pressed = False

    def _advance(self) -> None:
        f = self._flight
        if (
            not self.is_pressed
            and f is not None
            and self.n_launches == self.at_launch
            and self.now_ms() >= f.t_launch_ms + 30.0
        ):
            self.is_pressed = True
            self.press_estop_button()
        super()._advance()


class _RefusesTrials(_LoggingRobota):
    """Refuses every TRIAL with RANGE (its own limits are narrower than it says): a robot
    that does nothing, and says so, however often it is asked."""

    def _cmd_trial(self, frame, now: float) -> bytes:
        self.n_refused = getattr(self, "n_refused", 0) + 1
        return self._err(frame, ErrorCode.RANGE)


def serve(firmware: SimulatedRobota) -> SimulatorHandle:
    return SimulatorHandle(firmware, _PtyEnd(), SimFaults(), seed=0)


def _as_operator(url: str, action) -> None:
    """Another host (the operator's) connects, does `action` to the robot and lets go."""
    operator = SerialRobot(url)
    operator.connect()
    try:
        action(operator)
    finally:
        operator.disconnect()


def _missing(value: object) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _check_rows_match_the_robot(rows, firmware: _LoggingRobota) -> None:
    """Every robot row is one launch the robot logged, with the robot's own values."""
    robot_rows = [r for r in rows if r.extra["phase"] == "robot"]
    assert len(robot_rows) == firmware.n_launches  # no row without a ball, no lost ball
    assert {r.extra["robot_trial_id"] for r in robot_rows} == set(firmware.log)
    for row in robot_rows:
        done = firmware.log[row.extra["robot_trial_id"]]
        assert row.speed == pytest.approx(float(done["v"]), abs=1e-3)
        assert row.extra["t_launch_ms"] == pytest.approx(float(done["tl"]), abs=1e-3)
        assert "commanded_delay_ms" in row.extra and "aim_theta2_deg" in row.extra
        if done["dt"] == "-":  # no strike: nothing to report, everywhere
            assert _missing(row.delay_ms), row
            assert _missing(row.theta1_deg) and _missing(row.theta2_deg), row
            assert "t_strike_ms" not in row.extra
        else:
            assert row.delay_ms == pytest.approx(float(done["dt"]), abs=1e-3)
            assert (row.theta1_deg, row.theta2_deg) == pytest.approx(
                (float(done["t1"]), float(done["t2"])), abs=1e-3
            )
        outcome = {"hit": "hit", "miss": "miss"}.get(str(done["out"]), "aborted")
        assert row.outcome == outcome


def test_rows_hold_the_robots_report_and_the_command_beside_it(sessions_dir):
    firmware = _LoggingRobota(seed=4, instant=True)
    with serve(firmware) as handle:
        robot = SerialRobot(handle.url)
        robot.connect()
        try:
            settings = LearnSettings(dims="delay", oracle="robot", n_trials=25, seed=6)
            session = LearningSession.start(settings, SessionStore(sessions_dir), robot)
            assert list(session.steps())[-1].status is RunStatus.FINISHED
        finally:
            robot.disconnect()
    rows = SessionStore(sessions_dir).load(session.session_id).trials
    _check_rows_match_the_robot(rows, firmware)
    # The box reaches past the ball's pass: some trials never struck, and their rows keep
    # the commanded ΔT beside an empty one (the learner was told the commanded point).
    unstruck = [r for r in rows if _missing(r.delay_ms)]
    assert unstruck, "the run should have tried a ΔT after the ball passed"
    for row in unstruck:
        assert row.extra["commanded_delay_ms"] == pytest.approx(row.extra["x"][0], abs=1e-3)


@pytest.mark.timing  # the button lands mid-flight on the real-time simulator
def test_the_e_stop_ends_learn_with_exit_4_and_no_row_for_what_never_ran(
    sessions_dir, tmp_path, capsys
):
    firmware = _ButtonAtLaunch(seed=2, at_launch=3)  # real time: the press lands mid-flight
    common = ["--sessions", str(sessions_dir), "learn", "--robot"]
    with serve(firmware) as handle:
        code = cli_main([*common, handle.url, "--oracle", "robot", "--n-init", "3",
                         "--trials", "2", "--session-id", "stopped", "--quiet"])  # fmt: skip
        err = capsys.readouterr().err
        assert code == 4, err
        assert "the emergency stop is latched; reset it and run again" in err
        assert "--resume stopped" in err and "Traceback" not in err
        store = SessionStore(sessions_dir)
        rows = store.load("stopped").trials
        assert firmware.n_launches == 3 and len(rows) == 3  # 2 init points, the cut one
        assert rows[-1].outcome == "aborted" and rows[-1].extra["t_launch_ms"] is not None
        assert not any("not started" in r.reason for r in rows)
        # The operator resets the stop; the run continues where it ended.
        _as_operator(handle.url, SerialRobot.reset_stop)
        code = cli_main([*common, handle.url, "--resume", "stopped", "--quiet"])
        assert code == 0, capsys.readouterr().err
    rows = store.load("stopped").trials
    assert not store.load("stopped").is_open
    _check_rows_match_the_robot(rows, firmware)


def test_three_refused_trials_end_learn_in_words_and_write_no_row(sessions_dir, capsys):
    firmware = _RefusesTrials(seed=0, instant=True)
    with serve(firmware) as handle:
        code = cli_main(["--sessions", str(sessions_dir), "learn", "--robot", handle.url,
                         "--oracle", "robot", "--session-id", "refused", "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 3, err
    assert "refused 3 trials in a row" in err and "No row was written" in err, err
    assert firmware.n_refused == 3 and firmware.n_launches == 0
    assert len(SessionStore(sessions_dir).load("refused").trials) == 0


def test_learn_into_a_latched_e_stop_is_refused_before_any_session(sessions_dir, capsys):
    with serve(_LoggingRobota(seed=0, instant=True)) as handle:
        _as_operator(handle.url, SerialRobot.emergency_stop)
        code = cli_main(["--sessions", str(sessions_dir), "learn", "--robot", handle.url,
                         "--oracle", "robot", "--quiet"])  # fmt: skip
        assert handle.firmware.n_launches == 0
    err = capsys.readouterr().err
    assert code == 4, err
    assert "emergency stop is latched" in err and "no session was started" in err
    assert list(sessions_dir.iterdir()) == []


def test_a_run_refused_for_want_of_a_hit_sensor_leaves_no_session(sessions_dir, capsys):
    with serve(_LoggingRobota(seed=0, instant=True, has_hit_sensor=False)) as handle:
        code = cli_main(["--sessions", str(sessions_dir), "learn", "--robot", handle.url,
                         "--oracle", "robot", "--quiet"])  # fmt: skip
        assert handle.firmware.n_launches == 0
    err = capsys.readouterr().err
    assert code == 1 and "no hit sensor" in err, err
    # Not an empty UNCLOSED session that `sessions list` reports as a crash.
    assert list(sessions_dir.iterdir()) == []
    assert SessionStore(sessions_dir).list() == []


@pytest.mark.timing  # the host times the strike against the real-time simulator
def test_a_robot_without_trial_runs_the_learner_by_launch_and_strike(sessions_dir, tmp_path):
    caps = sorted(c.value for c in SimulatedRobota(seed=0).caps if c.value != "trial")
    # Real time: the host times the strike, so the robot clock must not jump ahead of it.
    firmware = _LoggingRobota(seed=5, caps=caps)
    log_file = tmp_path / "learn.log"
    with serve(firmware) as handle:
        code = cli_main(["--log-file", str(log_file), "--sessions", str(sessions_dir), "learn",
                         "--robot", handle.url, "--oracle", "robot", "--n-init", "2",
                         "--trials", "3", "--session-id", "no-trial", "--quiet"])  # fmt: skip
    assert code == 0
    loaded = SessionStore(sessions_dir).load("no-trial")
    assert not loaded.is_open and len(loaded.trials) == 5  # 2 initial points and 3 trials
    assert all(r.outcome in ("hit", "miss") for r in loaded.trials)
    _check_rows_match_the_robot(loaded.trials, firmware)
    assert "LAUNCH + STRIKE" in log_file.read_text(encoding="utf-8")


def test_demonstrations_without_a_strike_start_from_what_was_aimed_at(sessions_dir):
    """A recorded trial with no strike has no ΔT: as a demonstration it counts at its
    commanded ΔT when the row kept one, and is left out when nothing says where it was."""
    from robota_gui.experiments.learning_session import plan
    from robota_gui.storage import SessionMeta

    store = SessionStore(sessions_dir)
    writer = store.create(SessionMeta(session_id="h", kind="human", subject_id="S01"))
    nan = math.nan
    rows = [
        (0.9, 300.0, 0.0, 21.27, "hit", {}),
        (0.8, nan, nan, nan, "miss", {"commanded_delay_ms": 1500.0, "aim_theta1_deg": 0.0,
                                      "aim_theta2_deg": 21.27}),
        (0.7, nan, nan, nan, "miss", {}),  # a volunteer who never struck: nothing to go on
        (0.95, 250.0, 0.0, 21.27, "miss", {}),
    ]  # fmt: skip
    for speed, delay, t1, t2, outcome, extra in rows:
        writer.append_trial(
            started_at="2026-12-13T05:00:00.000Z", ended_at="2026-12-13T05:00:01.000Z",
            speed=speed, delay_ms=delay, theta1_deg=t1, theta2_deg=t2, outcome=outcome,
            outcome_source="sensor", extra=extra,
        )  # fmt: skip
    writer.close()
    settings = LearnSettings(dims="delay", init="human", init_sessions=("h",), oracle="robot")
    space, init = plan(settings, store)
    assert [p.x for p in init] == [(300.0,), (1500.0,), (250.0,)]
    assert [p.label for p in init] == ["h trial 1", "h trial 2", "h trial 4"]
    assert all(math.isfinite(v) for p in init for v in p.x)
    assert space.fixed_speed == pytest.approx(0.9)  # the mean speed of the hits
