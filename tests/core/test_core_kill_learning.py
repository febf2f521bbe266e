"""A learning run on the window's core (the Robot learns tab's way: `RobotExecutor` on the
core's robot facade) rides out the core being SIGKILLed mid-trial, as it rides out a link cut:
it waits for the restarted core, the trial in flight is reconciled by its id, and the run
finishes. Its rows match the robot's own launch log one by one (issue 29)."""

from __future__ import annotations

import os
import random
import signal
import sys
import threading

import pytest
from sim_launch_log import LoggingRobota, in_flight_for, wait_until

from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.core.control_core import CoreOptions
from robota_gui.core.core_client import CoreProcess
from robota_gui.core.remote_devices import CORE_DIED, RemoteConnection
from robota_gui.experiments.learning_session import LearningSession, LearnSettings
from robota_gui.learning.run_loop import RunStatus
from robota_gui.robot.sim_link import start_embedded_simulator
from robota_gui.storage import SessionStore

pytestmark = [
    pytest.mark.skipif(sys.platform == "win32", reason="POSIX ptys and signals"),
    # Real-time robots and a core started again after each kill (about 1-5 s each on 2 cores).
    pytest.mark.timing,
    pytest.mark.timeout(600),
]

#: The launches (1-based, in the robot's log) during which the core is killed: one trial in
#: between completes, so the run's limit of aborts in a row is never what stops it.
KILLED_LAUNCHES = (2, 4, 6)


def test_a_learning_run_rides_out_core_kills(tmp_path):
    rng = random.Random(7)
    handle = start_embedded_simulator(seed=7, realtime=True, firmware_class=LoggingRobota)
    config = Config(
        robot=RobotConfig(port=handle.url), sessions=SessionsConfig(root=str(tmp_path / "s"))
    )
    options = CoreOptions(config=config, profile_dir=tmp_path / "profiles", use_joystick=False)
    core = CoreProcess(options)
    connection = RemoteConnection(core, handle.url)
    n_launches = lambda: handle.call(lambda fw: len(fw.launch_log))  # noqa: E731
    killed = threading.Event()
    problems: list[BaseException] = []

    def killer() -> None:
        try:
            for n in KILLED_LAUNCHES:
                wait_until(lambda n=n: n_launches() >= n, 120.0, f"launch {n}")
                at_ms = rng.uniform(0.0, 700.0)
                wait_until(lambda t=at_ms: in_flight_for(handle, t), 30.0, "a ball in flight")
                generation = core.n_restarts
                os.kill(core.pid, signal.SIGKILL)
                wait_until(lambda g=generation: core.wait_restarted(g, 0.0), 60.0, "restart")
            killed.set()
        except BaseException as exc:
            problems.append(exc)

    store = SessionStore(tmp_path / "s")
    try:
        connection.connect()
        thread = threading.Thread(target=killer, daemon=True)
        thread.start()
        settings = LearnSettings(dims="delay", oracle="robot", n_trials=8, seed=3)
        session = LearningSession.start(settings, store, connection.robot)
        last = list(session.steps())[-1]
        session.close()
        thread.join(5.0)
    finally:
        core.close()
        log = handle.call(lambda fw: {k: dict(v) for k, v in fw.launch_log.items()})
        handle.close()
    assert not problems, problems
    assert killed.is_set() and core.n_restarts == len(KILLED_LAUNCHES)
    assert last.status is RunStatus.FINISHED, last
    trials = store.load(session.session_id).trials
    robot_rows = [t for t in trials if t.extra.get("phase") == "robot"]
    ids = [t.extra.get("robot_trial_id") for t in robot_rows]
    # Each launch the robot logged is one row, and each row is one logged launch.
    assert sorted(ids) == sorted(log), (ids, sorted(log))
    n_died = 0
    for row in robot_rows:
        logged = log[row.extra["robot_trial_id"]]
        assert row.outcome == logged["out"], (row, logged)
        assert row.speed == pytest.approx(logged["v"], abs=1e-3)
        if row.reason.startswith(CORE_DIED):
            n_died += 1
            assert row.outcome == "aborted" and row.outcome_source == "none"
    assert n_died >= 1  # at least one kill fell while a ball flew past its watchdog
    # The run ended with its own trials counted: no abort was recorded without a launch.
    assert all(t.extra.get("robot_trial_id") for t in robot_rows)
