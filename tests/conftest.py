"""Shared fixtures. Qt fixtures live in tests/gui/conftest.py so non-GUI tests run without Qt."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import numpy as np
import pytest
from hypothesis import settings

# Property tests draw the same examples on every run and machine (no example database), so
# CI and a developer see the same result; widen the search locally with
# `--hypothesis-profile=explore`.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", max_examples=5000)
settings.load_profile("ci")

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")

# Settings, data (exports, experiments' results) and state go to a folder of the run's, never
# the developer's own (robota_gui.user_dirs; XDG on Linux), for the tests and every process
# they start. The cache is left alone: the firmware's build is kept there between runs.
_USER_FOLDERS = tempfile.mkdtemp(prefix="robota-tests-user-")
atexit.register(shutil.rmtree, _USER_FOLDERS, ignore_errors=True)
for _name in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_STATE_HOME"):
    os.environ[_name] = os.path.join(_USER_FOLDERS, _name.lower())


@pytest.fixture(scope="session", autouse=True)
def _log_file_in_a_temporary_folder(tmp_path_factory):
    """Commands run by tests (and the processes they start) log here, not in the user's log."""
    from robota_gui.logging_setup import LOG_FILE_ENV

    path = tmp_path_factory.mktemp("log") / "robota-gui.log"
    os.environ[LOG_FILE_ENV] = str(path)
    yield path
    os.environ.pop(LOG_FILE_ENV, None)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def sessions_dir(tmp_path):
    root = tmp_path / "sessions"
    root.mkdir()
    return root


@pytest.fixture
def sim():
    """A simulated Robota in instant mode on a real pty (seed 0); closed afterwards."""
    from robota_gui.robot.sim_link import start_embedded_simulator

    handle = start_embedded_simulator(seed=0, realtime=False)
    yield handle
    handle.close()


@pytest.fixture
def sim_robot(sim):
    """A connected SerialRobot talking to the `sim` fixture over its pty."""
    from robota_gui.robot.serial_robot import SerialRobot

    robot = SerialRobot(sim.url, timeout_s=0.5)
    robot.connect()
    yield robot
    robot.disconnect()
