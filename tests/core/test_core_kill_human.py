"""A human session whose control core is SIGKILLed mid-trial, again and again: each restarted
core records the trial the dead one had in flight (aborted, `core_lost`) in the session it left
open, and the session resumes. Every ball the robot launched has one row, matched one by one
to the robot's own launch log (issue 29)."""

from __future__ import annotations

import logging
import math
import os
import random
import signal
import sys

import pytest
from sim_launch_log import LoggingRobota, in_flight_for, wait_until

from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.robot.sim_link import start_embedded_simulator
from robota_gui.services import build_services
from robota_gui.storage import SessionMeta, SessionStore, new_session_id

pytestmark = [
    pytest.mark.skipif(sys.platform == "win32", reason="POSIX ptys and signals"),
    # Real-time robots and a core started again after each kill (about 1-5 s each on 2 cores).
    pytest.mark.timing,
    pytest.mark.timeout(600),
]

N_KILLS = 20


def test_a_human_session_killed_mid_trial_20_times_keeps_every_launch(tmp_path):
    rng = random.Random(2929)
    handle = start_embedded_simulator(seed=5, realtime=True, firmware_class=LoggingRobota)
    root = tmp_path / "s"
    config = Config(robot=RobotConfig(port=handle.url), sessions=SessionsConfig(root=str(root)))
    services = build_services(
        config, profile_dir=tmp_path / "profiles", use_joystick=False, separate_core=True
    )
    core, teleop, keyboard = services.core, services.teleop, services.keyboard
    core._max_restarts = N_KILLS + 5  # the app gives up after 5; this test kills 20 times
    store = SessionStore(root)
    launches = lambda: handle.call(lambda fw: [dict(e) for e in fw.launches])  # noqa: E731

    def beating(predicate):
        def check() -> bool:
            keyboard.heartbeat()  # as the window's key filter does
            return predicate()

        return check

    def press_space() -> None:
        keyboard.press("Space")
        keyboard.release("Space")

    def flown(at_ms: float) -> bool:
        return in_flight_for(handle, at_ms) or "out" in launches()[-1]

    sid = new_session_id("kill")
    n_struck = n_at_launch = 0
    try:
        services.connection.connect()
        writer = services.session_writers.create(
            SessionMeta(session_id=sid, kind="human", subject_id="V1")
        )
        for n in range(N_KILLS):
            teleop.start_session(writer, quota=100, previous=tuple(store.load(sid).trials))
            wait_until(beating(lambda: teleop.snapshot().state == "armed"), 30.0, "armed")
            n_before = len(launches())
            press_space()  # the launch
            wait_until(lambda n0=n_before: len(launches()) > n0, 10.0, "the launch")
            at_launch = rng.random() < 0.3
            if at_launch:  # the moment the robot launched: before the core heard of it
                os.kill(core.pid, signal.SIGKILL)
                n_at_launch += 1
            elif rng.random() < 0.5:  # a strike, a while after the launch
                strike_ms = rng.uniform(150.0, 450.0)
                wait_until(beating(lambda t=strike_ms: in_flight_for(handle, t)), 10.0, "flight")
                press_space()
                n_struck += 1
            # At a seeded moment of the flight, or once it is over (the outcome then waits
            # for the operator's review, or was committed already).
            generation = core.n_restarts
            if not at_launch:
                kill_ms = rng.uniform(60.0, 1200.0)
                wait_until(beating(lambda t=kill_ms: flown(t)), 10.0, "the moment to kill")
                os.kill(core.pid, signal.SIGKILL)
            wait_until(lambda g=generation: core.wait_restarted(g, 0.0), 60.0, f"restart {n + 1}")
            # Every launch so far has its row: the dead core's commits and the new core's one.
            wait_until(lambda: len(store.load(sid).trials) == len(launches()), 20.0, "the row")
            writer = services.session_writers.resume(sid)
    finally:
        services.close()
        logged = launches()
        handle.close()
    rows = store.load(sid).trials
    assert len(rows) == len(logged) and len(rows) >= N_KILLS
    n_lost = n_unconfirmed = 0
    for row, launch in zip(rows, logged, strict=True):
        assert launch["id"] == 0  # teleoperated
        if row.extra.get("t_launch_ms") is not None:
            assert row.extra["t_launch_ms"] == pytest.approx(launch["tl"], abs=1e-3)
        if row.abort_cause == "core_lost":
            n_lost += 1
            assert row.outcome == "aborted" and row.aborted_by == "system"
            if row.extra["t_launch_ms"] is not None:  # the robot's LAUNCHED, as pushed
                assert row.speed == pytest.approx(launch["v"], abs=1e-3)
            else:  # killed before it heard the robot: the launch it noted, unconfirmed
                n_unconfirmed += 1
                assert row.extra["is_launch_unconfirmed"] and math.isnan(row.speed)
                assert row.extra["commanded_speed"] == pytest.approx(launch["v"], abs=1e-3)
    assert n_lost >= N_KILLS // 2, n_lost
    logging.getLogger(__name__).warning(
        "%d kills of a human session (%d the instant the robot launched): %d launches, %d rows "
        "matching them (%d recorded by the next core as core_lost, %d of them from the journal "
        "alone), %d strikes sent",
        N_KILLS, n_at_launch, len(logged), len(rows), n_lost, n_unconfirmed, n_struck,
    )  # fmt: skip
