"""Fixtures for the reference firmware (firmware/, C): built once per test run into a temporary
folder with make, started as a child process on a real pty. Skipped, with the reason, where no
C compiler or make is installed."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from fw_raw_link import RawLink, wait_for

from robota_gui.robot.firmware_process import (
    FirmwareProcess,
    build_firmware,
    missing_build_tools,
    start_firmware,
)
from robota_gui.robot.serial_robot import SerialRobot


@pytest.fixture
def wait_until() -> Callable[..., float]:
    return wait_for


@pytest.fixture(scope="session")
def firmware_build_dir(tmp_path_factory) -> Path:
    missing = missing_build_tools()
    if missing:
        pytest.skip(f"no {' and '.join(missing)}: the C firmware cannot be built here")
    return tmp_path_factory.mktemp("firmware-build")


@pytest.fixture(scope="session")
def firmware_binary(firmware_build_dir) -> Path:
    return build_firmware(firmware_build_dir)


@pytest.fixture
def firmware(firmware_binary) -> Iterator[FirmwareProcess]:
    """The firmware on a pty, seed 3, a robot that does not wear; the protocol's 250 ms
    watchdog (the tests of the raw protocol)."""
    fw = start_firmware(binary=firmware_binary, seed=3, wear_per_launch=0.0)
    yield fw
    fw.close()


@pytest.fixture
def tolerant_firmware(firmware_binary) -> Iterator[FirmwareProcess]:
    """As `firmware`, with a 2 s watchdog: the host's keep-alive thread shares 2 cores with the
    whole test run, and a robot in another process trips on a starved host's 250 ms silence
    (tests of other features must not fail by machine load; the watchdog has its own tests)."""
    fw = start_firmware(binary=firmware_binary, seed=3, wear_per_launch=0.0, watchdog_ms=2000)
    yield fw
    fw.close()


@pytest.fixture
def fw_robot(tolerant_firmware) -> Iterator[SerialRobot]:
    robot = SerialRobot(tolerant_firmware.url, timeout_s=0.5)
    robot.connect()
    yield robot
    robot.disconnect()


@pytest.fixture
def raw_link(firmware) -> Iterator[RawLink]:
    link = RawLink(firmware.url)
    yield link
    link.close()
