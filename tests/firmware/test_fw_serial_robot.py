"""The host's SerialRobot drives the C firmware over a real pty: handshake, scripted trials
timed by the robot clock, outcomes from its sensor, e-stop, watchdog, results."""

from __future__ import annotations

import pytest

from robota_gui.robot.firmware_process import start_firmware
from robota_gui.robot.interface import RobotError
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.robot.serial_robot import SerialRobot


def test_handshake_reports_the_firmware(fw_robot):
    ident = fw_robot.identity
    assert ident.model == "Robota"
    assert ident.firmware_version == "ref-1.2.0"
    assert ident.protocol_version == "1.2"
    assert ident.has_hit_sensor
    assert ident.watchdog_ms == 2000  # the tolerant fixture's; 250 by default (raw tests)
    lim = ident.limits
    assert (lim.theta1_min_deg, lim.theta1_max_deg) == (-105.0, 21.27)
    assert (lim.speed_min, lim.speed_max, lim.delay_max_ms) == (0.0, 1.0, 2000.0)


def test_scripted_trials_run_on_the_robot_clock(fw_robot):
    # The fresh robot's best strategy (docs/simulator.md: v 0.95, ΔT 260 ms at the hitting
    # pose) hits most of the time; a slow lob never reaches the racket.
    results = [
        fw_robot.run_trial(0.95, 260.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG) for _ in range(6)
    ]
    short = fw_robot.run_trial(0.50, 100.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    for r in [*results, short]:
        assert r.outcome_source == "sensor"
        # The firmware times the strike from its clock: ΔT as executed, within 1 ms.
        assert r.delay_ms == pytest.approx(r.t_strike_ms - r.t_launch_ms)
        assert abs(r.delay_ms - (100.0 if r is short else 260.0)) <= 1.0
    outcomes = [r.outcome for r in results]
    assert outcomes.count("hit") >= 3, outcomes
    assert short.outcome == "miss"
    assert [r.trial_id for r in results] == sorted({r.trial_id for r in results})


def test_a_pose_far_from_the_hitting_pose_never_hits(fw_robot):
    outcomes = [fw_robot.run_trial(0.95, 260.0, -60.0, -40.0).outcome for _ in range(3)]
    assert outcomes == ["miss", "miss", "miss"]


def test_estop_latches_until_reset(fw_robot, wait_until):
    fw_robot.emergency_stop()
    wait_until(lambda: fw_robot.query_state().is_estopped, 2.0)
    with pytest.raises(RobotError) as info:
        fw_robot.launch(0.5)
    assert info.value.code == "estop"
    fw_robot.reset_stop()
    assert not fw_robot.query_state().is_estopped
    assert fw_robot.launch(0.5) is not None


def test_the_robots_own_button_latches_the_stop(tolerant_firmware, fw_robot, wait_until):
    tolerant_firmware.press_estop_button()
    wait_until(lambda: fw_robot.query_state().is_estopped, 2.0)
    fw_robot.reset_stop()
    assert not fw_robot.query_state().is_estopped


def test_a_robot_without_a_sensor_reports_unknown_never_miss(firmware_binary):
    fw = start_firmware(
        binary=firmware_binary, seed=1, wear_per_launch=0.0, has_hit_sensor=False, watchdog_ms=2000
    )
    robot = SerialRobot(fw.url, timeout_s=0.5)
    try:
        robot.connect()
        assert not robot.identity.has_hit_sensor
        r = robot.run_trial(0.95, 260.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
        assert r.outcome == "unknown"
    finally:
        robot.disconnect()
        fw.close()
