"""Learning sessions on the simulated robot over a real pty: each outcome source, resume after a
crash (SIGKILL of `robota-gui learn`), human initialisation, faults, and the repeat baseline."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from robota_gui.cli import main as cli_main
from robota_gui.experiments.baselines import first_success, repeat_point
from robota_gui.experiments.learning_session import (
    LearningSession,
    LearningSetupError,
    LearnSettings,
    ParameterSpace,
    plan,
)
from robota_gui.learning.run_loop import Phase, RunStatus
from robota_gui.storage import SessionMeta, SessionStore


@pytest.mark.parametrize(
    ("oracle", "dims", "stop"),
    [
        ("fitness", "delay,speed", {"n_successes": 10, "n_trials": None}),
        ("robot", "delay", {"n_trials": 12}),
        ("fitness-then-robot", "delay", {"n_trials": 10}),
        ("robot", "all", {"n_trials": 6}),
    ],
)
def test_run_reaches_its_stop_and_writes_a_complete_session(
    oracle, dims, stop, sim_robot, sessions_dir
):
    store = SessionStore(sessions_dir)
    settings = LearnSettings(dims=dims, oracle=oracle, seed=11, **stop)
    session = LearningSession.start(settings, store, sim_robot)
    snaps = list(session.steps())
    last = snaps[-1]
    assert last.status is RunStatus.FINISHED
    if stop.get("n_trials"):
        assert last.n_phase_trials == stop["n_trials"]
    else:
        assert last.n_phase_successes == stop["n_successes"]
    loaded = store.load(session.session_id)
    assert not loaded.is_open and not loaded.problems
    assert len(loaded.trials) == len(session.run.events) == last.n_events
    meta = loaded.meta
    assert meta.kind == "learning" and meta.rng_seed == 11
    assert meta.extra["learning"]["settings"]["oracle"] == oracle
    assert meta.robot.get("serial_number") == "SIM-0001"
    space = session.space
    for row, event in zip(loaded.trials, session.run.events, strict=True):
        assert tuple(row.extra["x"]) == event.x
        speed, delay_ms, t1, t2 = space.to_trial(event.x)
        if event.phase is Phase.ROBOT:
            # What was sent (rounded to 3 decimals) beside the robot's own report.
            assert row.extra["commanded_delay_ms"] == pytest.approx(delay_ms, abs=1e-3)
            assert row.extra["aim_theta2_deg"] == pytest.approx(t2, abs=1e-3)
        if event.phase is Phase.ROBOT and "t_strike_ms" not in row.extra:
            # The ball passed before the strike: no ΔT and no angles happened.
            assert math.isnan(row.delay_ms) and math.isnan(row.theta1_deg), row
        else:
            # The point itself (Fitness Gaussian), or the ΔT the robot executed (3 decimals).
            assert row.delay_ms == pytest.approx(delay_ms, abs=1e-3)
            assert (row.theta1_deg, row.theta2_deg) == pytest.approx((t1, t2), abs=1e-3)
        assert row.speed == pytest.approx(speed, abs=1e-3)  # the robot rounds to 3 decimals
        expected_source = "fitness" if event.phase is Phase.FITNESS else "sensor"
        assert row.outcome_source == expected_source
        assert row.outcome == ("hit" if event.success else "miss")
    robot_rows = [t for t in loaded.trials if t.extra["phase"] == "robot"]
    if oracle == "fitness":
        assert not robot_rows
    else:
        assert robot_rows and all("t_launch_ms" in t.extra for t in robot_rows)


def test_space_maps_points_to_trials():
    one = ParameterSpace("delay", fixed_speed=0.9)
    assert one.to_trial((400.0,)) == (0.9, 400.0, 0.0, 21.27)
    assert one.from_trial(0.5, 300.0, 1.0, 2.0) == (300.0,)
    two = ParameterSpace("delay,speed", fixed_speed=0.9)
    assert two.bounds == ((0.0, 2000.0), (0.0, 1.0))
    assert two.to_trial((400.0, 0.8))[:2] == (0.8, 400.0)
    four = ParameterSpace("all", fixed_speed=0.9)
    assert four.to_trial((400.0, 0.8, -3.0, 20.0)) == (0.8, 400.0, -3.0, 20.0)
    assert four.fitness().dim == 4
    with pytest.raises(LearningSetupError, match="dims"):
        ParameterSpace("speed", fixed_speed=0.9)


def _human_session(store: SessionStore, session_id: str) -> None:
    writer = store.create(SessionMeta(session_id=session_id, kind="human", subject_id="S01"))
    rows = [
        (0.95, 250.0, "hit"),
        (0.5, 900.0, "miss"),
        (0.85, 350.0, "hit"),
        (0.9, 1200.0, "aborted"),
        (0.7, 1500.0, "miss"),
        (0.6, 100.0, "miss"),
        (0.99, 50.0, "miss"),
    ]
    for speed, delay, outcome in rows:
        writer.append_trial(
            started_at="2026-12-13T05:00:00.000Z",
            ended_at="2026-12-13T05:00:01.000Z",
            speed=speed,
            delay_ms=delay,
            theta1_deg=0.0,
            theta2_deg=21.27,
            outcome=outcome,
            outcome_source="none" if outcome == "aborted" else "sensor",
            reason="link lost" if outcome == "aborted" else "",
        )
    writer.close()


def test_human_demonstrations_initialise_the_run(sessions_dir):
    store = SessionStore(sessions_dir)
    _human_session(store, "h1")
    robot_settings = LearnSettings(
        dims="delay", init="human", init_sessions=("h1",), oracle="robot"
    )
    space, init = plan(robot_settings, store)
    # First 5 decided trials (the aborted one is skipped); 1-D speed = mean of the hits.
    assert [p.x for p in init] == [(250.0,), (900.0,), (350.0,), (1500.0,), (100.0,)]
    assert [p.success for p in init] == [True, False, True, False, False]
    assert space.fixed_speed == pytest.approx(0.9)
    fitness_settings = LearnSettings(
        dims="delay,speed", init="sessions", init_sessions=("h1",), oracle="fitness"
    )
    _, all_init = plan(fitness_settings, store)
    assert len(all_init) == 6 and all(p.success is None for p in all_init)  # judged by the FG
    session = LearningSession.start(
        LearnSettings(
            dims="delay", init="human", init_sessions=("h1",), oracle="fitness", n_trials=3
        ),
        store,
    )
    list(session.steps())
    rows = store.load(session.session_id).trials
    assert [r.extra.get("label") for r in rows[:5]] == [f"h1 trial {i}" for i in (1, 2, 3, 5, 6)]
    with pytest.raises(LearningSetupError, match="no session"):
        plan(LearnSettings(init="human", init_sessions=("nope",)), store)


def test_fault_pauses_the_run_and_the_session_stays_resumable(sim, sim_robot, sessions_dir):
    store = SessionStore(sessions_dir)
    settings = LearnSettings(dims="delay", oracle="robot", n_trials=8, seed=5)
    session = LearningSession.start(settings, store, sim_robot)
    steps = session.steps()
    assert next(steps).message == "initialised"
    sim.set_faults(reboot_mid_trial_rate=1.0)  # the robot reboots at every launch
    retries = []
    for fault in steps:
        if fault.status is RunStatus.FAULT:
            break
        retries.append(fault.message)
    # Each abort is recorded and its point run again; after 3 retries in a row the run pauses.
    assert len(retries) == 3 and all("running it again" in m for m in retries)
    assert fault.message.startswith("trial aborted")
    steps.close()
    loaded = store.load(session.session_id)
    assert loaded.is_open and loaded.trials[-1].outcome == "aborted"
    assert loaded.trials[-1].reason
    sim.set_faults(reboot_mid_trial_rate=0.0)
    resumed = LearningSession.resume(store, session.session_id, sim_robot)
    last = list(resumed.steps())[-1]
    assert last.status is RunStatus.FINISHED and last.n_phase_trials == 8
    final = store.load(session.session_id)
    assert not final.is_open
    aborted = [t for t in final.trials if t.outcome == "aborted"]
    assert len(aborted) == 4
    retry = final.trials[aborted[-1].trial_index]  # the row after the last aborted one
    assert retry.extra["x"] == aborted[0].extra["x"] == aborted[-1].extra["x"]


def test_repeat_baseline_runs_one_point_on_the_robot(sim_robot):
    space = ParameterSpace("delay", fixed_speed=0.91)
    from robota_gui.experiments.learning_session import RobotExecutor

    executor = RobotExecutor(sim_robot, space)
    seen = []
    result = repeat_point(executor, (300.0,), 8, record=seen.append)
    assert len(result.outcomes) == 8 and len(seen) == 8
    assert {e.x for e in seen} == {(300.0,)}
    # The wearing robot: the repeated strategy stops hitting after a few launches.
    assert result.last_success_trial is not None and result.last_success_trial <= 5
    assert first_success(seen) is seen[result.outcomes.index(True)]


def test_repeat_baseline_into_a_latched_stop_records_nothing(sim_robot):
    """A repeat the robot never ran is no trial (issue 24): into a latched e-stop the
    baseline stops at once, with no event; after the reset the repeats count from 1."""
    space = ParameterSpace("delay", fixed_speed=0.91)
    from robota_gui.experiments.learning_session import RobotExecutor

    sim_robot.emergency_stop()
    seen = []
    result = repeat_point(RobotExecutor(sim_robot, space), (300.0,), 5, record=seen.append)
    assert result.outcomes == () and seen == [] and result.refusal == "ESTOP"
    sim_robot.reset_stop()
    again = repeat_point(RobotExecutor(sim_robot, space), (300.0,), 2, record=seen.append)
    assert len(again.outcomes) == 2 and [e.index for e in seen] == [1, 2]
    assert again.refusal == ""


def test_cli_runs_each_oracle_and_prints_metrics(sessions_dir, capsys):
    for oracle in ("fitness", "robot", "fitness-then-robot"):
        code = cli_main(
            [
                "--sessions",
                str(sessions_dir),
                "learn",
                "--oracle",
                oracle,
                "--fast",
                "--trials",
                "6",
                "--seed",
                "2",
                "--session-id",
                f"run-{oracle}",
            ]
        )
        out, err = capsys.readouterr()
        assert code == 0, err
        assert f"session: run-{oracle}" in out and "measure 2" in out
        assert "6/6" in err  # the progress bar reached the end
    store = SessionStore(sessions_dir)
    summaries = {s.session_id: s for s in store.list()}
    assert set(summaries) == {"run-fitness", "run-robot", "run-fitness-then-robot"}
    assert all(not s.is_open for s in summaries.values())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread niceness")
def test_learn_in_process_leaves_the_callers_priority_as_it_was(sessions_dir, capsys):
    """`learn` on a robot lowers its own thread's priority so the core wins the CPU. Called
    in-process it must not keep lowering its caller: every process the caller starts later
    inherits that niceness (three runs had left this test process at 15, and the subprocess
    runs of the tests below then starved on a busy machine)."""
    tid = threading.get_native_id()
    before = os.getpriority(os.PRIO_PROCESS, tid)
    for i in range(3):
        code = cli_main(["--sessions", str(sessions_dir), "learn", "--oracle", "robot", "--fast",
                         "--trials", "2", "--seed", "2", "--session-id", f"nice-{i}"])  # fmt: skip
        assert code == 0, capsys.readouterr().err
        after = os.getpriority(os.PRIO_PROCESS, tid)
        assert after <= before + 5  # lowered once at most, never again per call
        if os.geteuid() == 0:  # may raise a priority again: it is given back
            assert after == before


def test_cli_reports_robot_errors_in_words(sessions_dir, capsys, tmp_path):
    code = cli_main(
        [
            "--sessions",
            str(sessions_dir),
            "learn",
            "--oracle",
            "robot",
            "--robot",
            str(tmp_path / "no-such-port"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3
    assert "cannot reach the robot" in err and "Traceback" not in err
    code = cli_main(["--sessions", str(sessions_dir), "learn", "--init", "human:"])
    assert code == 2 and "--init must be" in capsys.readouterr().err


def test_cli_fault_exits_non_zero_and_leaves_the_session_open(sessions_dir, capsys):
    from robota_gui.robot.sim_link import start_embedded_simulator

    handle = start_embedded_simulator(seed=0, realtime=False, faults={"reboot_mid_trial_rate": 1.0})
    try:
        code = cli_main(
            [
                "--sessions",
                str(sessions_dir),
                "learn",
                "--oracle",
                "robot",
                "--robot",
                handle.url,
                "--session-id",
                "faulty",
                "--quiet",
            ]
        )
    finally:
        handle.close()
    err = capsys.readouterr().err
    assert code == 3
    assert "robot fault" in err and "--resume faulty" in err
    assert SessionStore(sessions_dir).load("faulty").is_open


def _points(store: SessionStore, session_id: str) -> list[tuple]:
    return [(tuple(t.extra["x"]), t.outcome) for t in store.load(session_id).trials]


def test_resume_after_sigkill_continues_the_same_run(sessions_dir, tmp_path):
    """A `robota-gui learn` killed at a seeded moment and resumed gives exactly the trials of
    an uninterrupted run with the same seed."""
    kill_after = int(np.random.default_rng(2026).integers(40, 120))
    args = [
        "learn",
        "--oracle",
        "fitness",
        "--dims",
        "delay,speed",
        "--trials",
        "600",
        "--seed",
        "9",
        "--quiet",
    ]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    base = [sys.executable, "-m", "robota_gui", "--sessions", str(sessions_dir)]
    proc = subprocess.Popen(
        [*base, *args, "--session-id", "killed"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    log = sessions_dir / "killed" / "trials.jsonl"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if log.exists() and log.read_bytes().count(b"\n") > kill_after:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(10)
        proc.stderr.close()
    store = SessionStore(sessions_dir)
    n_before = len(store.load("killed").trials)
    assert kill_after <= n_before < 605  # killed mid-run
    resumed = subprocess.run(
        [*base, "learn", "--resume", "killed", "--quiet"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert resumed.returncode == 0, resumed.stderr
    whole = subprocess.run(
        [*base, *args, "--session-id", "whole"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert whole.returncode == 0, whole.stderr
    killed = _points(store, "killed")
    assert len(killed) == 605
    assert killed == _points(store, "whole")
    assert [t.trial_index for t in store.load("killed").trials] == list(range(1, 606))
    assert not store.load("killed").is_open


def test_cli_baseline_repeats_the_first_robot_point_in_its_own_session(sessions_dir, capsys):
    code = cli_main(
        [
            "--sessions",
            str(sessions_dir),
            "learn",
            "--fast",
            "--seed",
            "3",
            "--baseline",
            "--session-id",
            "md",
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "repeat the first success:" in out and "MultiDonut on the robot:" in out
    store = SessionStore(sessions_dir)
    baseline = next(s for s in store.list() if s.kind == "experiment")
    loaded = store.load(baseline.session_id)
    first_robot = next(t for t in store.load("md").trials if t.extra["phase"] == "robot")
    assert len(loaded.trials) == 10
    assert {tuple(t.extra["x"]) for t in loaded.trials} == {tuple(first_robot.extra["x"])}
    assert loaded.meta.extra["of_session"] == "md" and loaded.meta.extra["serviced_first"]
    # The serviced robot hits the first success again, then wears out of the window.
    assert loaded.trials[-1].outcome == "miss"


def test_an_adapt_to_wear_run_resumes_with_the_same_tracked_learner(sim_robot, sessions_dir):
    """The wear tracker's state is rebuilt from the session's trials alone (their phases say
    which outcomes showed wear), so a resumed run continues with exactly the same learner."""
    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS

    store = SessionStore(sessions_dir)
    settings = LearnSettings(
        dims="delay",
        oracle="fitness-then-robot",
        n_trials=10,
        seed=5,
        options=dict(ADAPT_TO_WEAR_OPTIONS),
    )
    session = LearningSession.start(settings, store, sim_robot, session_id="adapt")
    steps = session.steps()
    for _snap in steps:
        if sum(1 for e in session.run.events if e.shows_wear) >= 4:
            break
    steps.close()  # interrupted: the session stays open
    md = session.run.md
    assert store.load("adapt").is_open
    resumed = LearningSession.resume(store, "adapt", sim_robot)
    again = resumed.steps()
    for snap in again:
        if snap.message.startswith("resumed"):
            break
    rmd = resumed.run.md
    assert md._tracker is not None and md._tracker.n_told == 4
    assert rmd._tracker is not None and rmd._tracker.n_told == 4
    assert rmd.wear_moved == md.wear_moved and md.wear_moved > 0.0
    grid = np.linspace(0.0, 2000.0, 201).reshape(-1, 1)
    np.testing.assert_array_equal(rmd.log_density(grid), md.log_density(grid))
    for _snap in again:
        pass
    loaded = store.load("adapt")
    assert not loaded.is_open
    assert sum(1 for e in resumed.run.events if e.shows_wear) == 10


def test_cli_adapt_reports_how_far_the_tracker_saw_the_window_move(sessions_dir, capsys):
    common = ["--sessions", str(sessions_dir), "learn", "--fast", "--seed", "2", "--quiet"]
    assert cli_main([*common, "--adapt", "--session-id", "adapt"]) == 0
    out = capsys.readouterr().out
    line = next(s for s in out.splitlines() if s.startswith("wear tracker:"))
    moved_ms = float(line.split("moved ")[1].split(" ms")[0])
    # The simulated robot's window moves 600-800 ms later as it wears (docs/simulator.md).
    assert 300.0 < moved_ms < 1200.0
    assert cli_main([*common, "--session-id", "plain"]) == 0
    assert "wear tracker" not in capsys.readouterr().out


def test_resume_on_the_built_in_simulator_restores_its_seed_and_wear(sessions_dir):
    """Killed mid-run and resumed, a run on the wearing built-in simulator gives exactly the
    outcomes of an uninterrupted run: the simulator comes back with its seed, wear and noise."""
    kill_after = int(np.random.default_rng(17).integers(8, 20))
    args = ["learn", "--fast", "--oracle", "robot", "--trials", "30", "--seed", "4", "--quiet"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    base = [sys.executable, "-m", "robota_gui", "--sessions", str(sessions_dir)]
    proc = subprocess.Popen(
        [*base, *args, "--sim-seed", "12", "--session-id", "killed"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    log = sessions_dir / "killed" / "trials.jsonl"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if log.exists() and log.read_bytes().count(b"\n") > kill_after:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(10)
        proc.stderr.close()
    resumed = subprocess.run(
        [*base, "learn", "--resume", "killed", "--quiet"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert "simulator restored: seed 12" in resumed.stderr
    whole = subprocess.run(
        [*base, *args, "--sim-seed", "12", "--session-id", "whole"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert whole.returncode == 0, whole.stderr
    store = SessionStore(sessions_dir)
    assert _points(store, "killed") == _points(store, "whole")
    meta = store.load("killed").meta
    assert meta.config["robot"]["port"] == "sim" and meta.config["robot"]["sim_seed"] == 12
    assert meta.synthetic


def test_a_learning_run_on_a_robot_without_hit_sensor_is_refused_not_recorded_as_misses(
    sessions_dir,
):
    from robota_gui.robot.serial_robot import SerialRobot
    from robota_gui.robot.sim_link import start_embedded_simulator

    with start_embedded_simulator(seed=0, realtime=False, has_hit_sensor=False) as handle:
        robot = SerialRobot(handle.url)
        robot.connect()
        try:
            settings = LearnSettings(dims="delay", oracle="robot", n_trials=3, seed=1)
            with pytest.raises(LearningSetupError, match="no hit sensor"):
                LearningSession.start(settings, SessionStore(sessions_dir), robot)
            # Outcomes it cannot judge are never misses, whoever runs the trial.
            from robota_gui.experiments.learning_session import RobotExecutor

            space = ParameterSpace("delay", fixed_speed=0.91)
            execution = RobotExecutor(robot, space)((300.0,))
        finally:
            robot.disconnect()
    assert execution.success is None and "no hit sensor" in execution.reason


def test_a_learning_session_on_an_external_robot_says_which_robot_it_ran_on(sessions_dir):
    from robota_gui.robot.sim_link import start_embedded_simulator

    # A robot of the lab's own (its identity is not a simulator's), reached by URL.
    with start_embedded_simulator(
        seed=0, realtime=False, serial_number="RB-0007", firmware_version="robota-2.4.1"
    ) as handle:
        code = cli_main(
            [
                "--sessions",
                str(sessions_dir),
                "learn",
                "--oracle",
                "robot",
                "--robot",
                handle.url,
                "--trials",
                "3",
                "--session-id",
                "external",
                "--quiet",
            ]
        )
    assert code == 0
    loaded = SessionStore(sessions_dir).load("external")
    assert loaded.meta.config["robot"]["port"] == handle.url
    assert loaded.meta.robot["serial_number"] == "RB-0007"
    assert not loaded.meta.synthetic


def test_a_learning_run_rides_out_a_link_cut(sessions_dir):
    """The cable is pulled while a trial is in flight and plugged back in: the run reconnects,
    records the cut trial as aborted with its reason, runs that point again and finishes."""
    import threading

    from robota_gui.robot.serial_robot import SerialRobot
    from robota_gui.robot.sim_link import start_embedded_simulator

    with start_embedded_simulator(seed=2, realtime=True) as handle:
        robot = SerialRobot(handle.url)
        robot.connect()
        n_launched = []

        def on_event(event) -> None:
            if event.kind == "launched":
                n_launched.append(event)
                if len(n_launched) == 2:  # the second trial: pull the cable, back in 0.4 s
                    handle.disconnect()
                    threading.Timer(0.4, handle.restore).start()

        robot.subscribe(on_event)
        try:
            settings = LearnSettings(dims="delay", oracle="robot", n_trials=4, seed=3)
            session = LearningSession.start(settings, SessionStore(sessions_dir), robot)
            last = list(session.steps())[-1]
            session.close()
        finally:
            robot.disconnect()
    assert last.status is RunStatus.FINISHED and last.n_phase_trials == 4
    assert robot.stats().n_reconnects >= 1
    trials = SessionStore(sessions_dir).load(session.session_id).trials
    # The trial of the second launch is the one the cut hit (the robot's watchdog stops it, or
    # the host loses its result). A starved host can trip the watchdog on other trials too, on
    # a loaded machine: those are the load's, and every abort is run again like the cut one.
    cut_id = n_launched[1].trial_id
    aborted = [t for t in trials if t.outcome == "aborted"]
    (cut,) = [t for t in aborted if t.extra.get("robot_trial_id") == cut_id]
    assert cut.reason
    assert all(t is cut or t.reason == "watchdog" for t in aborted), [t.reason for t in aborted]
    after = trials[cut.trial_index]  # the next row runs the same point again
    assert after.extra["x"] == cut.extra["x"] and after.outcome in ("hit", "miss")
