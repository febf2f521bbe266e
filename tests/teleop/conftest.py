"""Fixtures for teleop tests: a real-time simulated Robota on a pty (teleoperated trials play in
robot time, so the instant mode cannot serve), a connected SerialRobot, a temporary store."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
from teleop_test_helpers import (
    TRIAL_TEST_LINK_SILENCE_S,
    TRIAL_TEST_TIMEOUT_S,
    TRIAL_TEST_WATCHDOG_MS,
)

from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import SimulatorHandle, start_embedded_simulator
from robota_gui.storage import SessionMeta, SessionStore


def _wait_until(predicate: Callable[[], object], timeout_s: float = 5.0) -> float:
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(0.002)
    return time.monotonic() - t0


@pytest.fixture
def wait_until() -> Callable[..., float]:
    return _wait_until


@pytest.fixture
def rt_sim() -> Iterator[SimulatorHandle]:
    handle = start_embedded_simulator(
        seed=3, realtime=True, wear_per_launch=0.0, watchdog_ms=TRIAL_TEST_WATCHDOG_MS
    )
    yield handle
    handle.close()


@pytest.fixture
def rt_robot(rt_sim) -> Iterator[SerialRobot]:
    robot = SerialRobot(
        rt_sim.url,
        timeout_s=TRIAL_TEST_TIMEOUT_S,
        link_silence_s=TRIAL_TEST_LINK_SILENCE_S,
    )
    robot.connect()
    yield robot
    robot.disconnect()


@pytest.fixture
def writer(sessions_dir):
    store = SessionStore(sessions_dir)
    w = store.create(SessionMeta(session_id="test-human", kind="human", subject_id="S01"))
    yield w
    if not w.is_closed:
        w.close()
