"""A control core SIGKILLed mid-trial, again and again: the window's core link starts a new
core, which reconnects to the robot the dead one had and asks the robot what became of the
trial in flight (by the id the dead core announced before sending it). Every ball the robot
launched has one row that matches the robot's own log, and a command that never reached the
robot is no row (issue 29)."""

from __future__ import annotations

import logging
import math
import os
import random
import signal
import sys
import threading
import time

import pytest
from sim_launch_log import LoggingRobota, in_flight_for, wait_until

from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.core.control_core import CoreOptions
from robota_gui.core.core_client import CoreProcess
from robota_gui.core.remote_devices import (
    CORE_DIED,
    CORE_LOST_REFUSAL,
    RemoteArbiter,
    RemoteConnection,
)
from robota_gui.robot.interface import TrialResult
from robota_gui.robot.sim_link import start_embedded_simulator

pytestmark = [
    pytest.mark.skipif(sys.platform == "win32", reason="POSIX ptys and signals"),
    # Real-time robots and a core started again after each kill (about 1-5 s each on 2 cores).
    pytest.mark.timing,
    pytest.mark.timeout(600),
]

N_KILLS = 20


def test_a_core_killed_mid_trial_20_times_loses_no_launch_and_invents_none(tmp_path):
    rng = random.Random(29)
    handle = start_embedded_simulator(seed=29, realtime=True, firmware_class=LoggingRobota)
    config = Config(
        robot=RobotConfig(port=handle.url), sessions=SessionsConfig(root=str(tmp_path / "s"))
    )
    options = CoreOptions(config=config, profile_dir=tmp_path / "profiles", use_joystick=False)
    core = CoreProcess(options, max_restarts=N_KILLS + 5)
    connection = RemoteConnection(core, handle.url)
    results: list[TrialResult] = []
    stop = threading.Event()
    failures: list[BaseException] = []

    def runner() -> None:
        """The window's side of a learning run: one scripted trial after another."""
        trial_rng = random.Random(2929)
        try:
            while not stop.is_set():
                robot = connection.robot
                if robot is None or not robot.is_connected:
                    time.sleep(0.01)  # the restarted core is connecting back
                    continue
                v = round(trial_rng.uniform(0.6, 1.0), 3)
                dt = round(trial_rng.uniform(250.0, 650.0), 3)
                results.append(robot.run_trial(v, dt, -30.0, -20.0, 5.0))
        except BaseException as exc:  # the test fails with it below
            failures.append(exc)

    try:
        connection.connect()
        RemoteArbiter(core).acquire("Robot learns")
        thread = threading.Thread(target=runner, daemon=True)
        thread.start()
        for n in range(N_KILLS):
            # Mostly while the ball flies (from its launch to past its outcome); now and then
            # as soon as the core announced the trial, racing the TRIAL on its way out.
            generation = core.n_restarts
            if rng.random() < 0.25:
                wait_until(lambda g=generation: core.in_flight(g) is not None, what="a trial")
            else:
                at_ms = rng.uniform(0.0, 1100.0)
                wait_until(lambda t=at_ms: in_flight_for(handle, t), what="a ball in flight")
            os.kill(core.pid, signal.SIGKILL)
            wait_until(lambda g=generation: core.wait_restarted(g, 0.0), what=f"restart {n + 1}")
            assert core.status.has_robot and core.status.port == handle.url
            # The owner is given back too: the restarted core's robot is still the run's.
            wait_until(lambda: core.status.owner == "Robot learns", 10.0, "the owner back")
        n_before = len(results)
        wait_until(lambda: len(results) > n_before + 1, what="a trial after the last kill")
        stop.set()
        thread.join(30.0)
        assert not failures, failures
        assert core.n_restarts == N_KILLS
    finally:
        stop.set()
        core.close()
        log = handle.call(lambda fw: {k: dict(v) for k, v in fw.launch_log.items()})
        handle.close()

    rows = [r for r in results if r.is_started]
    unsent = [r for r in results if not r.is_started]
    # One row for each launch the robot logged, and none for anything else, one by one.
    assert sorted(r.trial_id for r in rows) == sorted(log), (len(rows), len(log))
    n_died = 0
    for row in rows:
        logged = log[row.trial_id]
        assert row.outcome == logged["out"], (row, logged)
        assert row.speed == pytest.approx(logged["v"], abs=1e-3)
        assert row.t_launch_ms == pytest.approx(logged["tl"], abs=1e-3)
        if logged["ts"] == "-":  # no strike
            assert math.isnan(row.delay_ms) and row.t_strike_ms is None
        else:
            assert row.delay_ms == pytest.approx(logged["dt"], abs=1e-3)
        if row.reason.startswith(CORE_DIED):
            n_died += 1
            assert row.outcome == "aborted" and row.outcome_source == "none"
    # A command that never reached the robot is not a row: not started, nothing launched.
    for result in unsent:
        assert result.refusal == CORE_LOST_REFUSAL and result.outcome == "aborted"
        assert result.trial_id == 0 or result.trial_id not in log
    # Most kills hit a ball in flight: the robot's watchdog ended it, the cause is the core.
    assert n_died + len(unsent) >= N_KILLS // 2, (n_died, len(unsent))
    logging.getLogger(__name__).warning(
        "%d kills: %d launches, %d rows (%d aborted because the core died), %d commands never "
        "sent, 0 rows without a launch",
        N_KILLS, len(log), len(rows), n_died, len(unsent),
    )  # fmt: skip
