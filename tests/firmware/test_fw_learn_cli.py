"""`robota-gui learn` end to end on the C firmware: on its pty path, and with `--robot
firmware` (built on first use); `open_robot("firmware")` for the window's `--port firmware`."""

from __future__ import annotations

import re

from robota_gui.cli import main
from robota_gui.robot.connect import open_robot
from robota_gui.robot.firmware_process import BUILD_DIR_ENV, WATCHDOG_ENV
from robota_gui.storage import SessionStore


def _robot_trials(out: str) -> int:
    m = re.search(r"robot trials: (\d+)", out)
    assert m, out
    return int(m.group(1))


def test_learn_runs_on_the_firmware_pty(tolerant_firmware, sessions_dir, capsys):
    argv = ["--sessions", str(sessions_dir), "learn", "--robot", tolerant_firmware.url]
    rc = main([*argv, "--trials", "3", "--seed", "1"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "status: finished" in out
    assert _robot_trials(out) == 3
    [info] = SessionStore(sessions_dir).list()
    loaded = SessionStore(sessions_dir).load(info.session_id)
    on_robot = [t for t in loaded.trials if t.outcome_source == "sensor"]
    assert len(on_robot) == 3
    assert all(t.outcome in ("hit", "miss") for t in on_robot)


def test_learn_robot_firmware_builds_and_starts_it(
    firmware_build_dir, sessions_dir, capsys, monkeypatch
):
    monkeypatch.setenv(BUILD_DIR_ENV, str(firmware_build_dir / "default"))
    monkeypatch.setenv(WATCHDOG_ENV, "2000")  # see conftest's tolerant_firmware
    argv = ["--sessions", str(sessions_dir), "learn", "--robot", "firmware", "--trials", "2"]
    rc = main(argv)
    out = capsys.readouterr().out
    assert rc == 0, out
    assert _robot_trials(out) == 2
    assert (firmware_build_dir / "default" / "build" / "robota-fw").is_file()


def test_port_firmware_opens_the_c_robot(firmware_build_dir, monkeypatch):
    monkeypatch.setenv(BUILD_DIR_ENV, str(firmware_build_dir / "default"))
    monkeypatch.setenv(WATCHDOG_ENV, "2000")
    robot, process = open_robot("firmware", sim_seed=2)
    try:
        assert process is not None and process.is_running
        identity = robot.connect()
        assert identity.firmware_version == "ref-1.2.0"
        assert identity.watchdog_ms == 2000  # the environment reached the firmware
    finally:
        robot.disconnect()
        process.close()
    assert not process.is_running
