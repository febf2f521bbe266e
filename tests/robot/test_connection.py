"""RobotConnection over the built-in simulator on a real pty."""

import threading

import pytest

from robota_gui.robot import RobotError
from robota_gui.robot.connection import RobotConnection


def test_connects_to_builtin_simulator_and_forwards_events():
    conn = RobotConnection("sim", sim_realtime=False, telemetry_hz=0)
    got = []
    done = threading.Event()

    def on_event(event):
        got.append(event.kind)
        if event.kind == "trial_done":
            done.set()

    conn.subscribe(on_event)
    try:
        identity = conn.connect()
        assert identity.model
        assert conn.is_connected and conn.simulator is not None
        result = conn.robot.run_trial(0.9, 300.0, 0.0, 21.27)
        assert result.outcome in ("hit", "miss")
        assert done.wait(5.0)
        assert "launched" in got
    finally:
        conn.disconnect()
    assert not conn.is_connected and conn.robot is None and conn.simulator is None


def test_bad_port_is_a_clear_error_and_leaves_nothing_open(tmp_path):
    conn = RobotConnection(str(tmp_path / "ttyNOPE"))
    with pytest.raises(RobotError) as info:
        conn.connect()
    assert str(tmp_path / "ttyNOPE") in info.value.message
    assert conn.robot is None


def test_robot_without_hit_sensor_leaves_the_outcome_to_the_operator():
    conn = RobotConnection("sim", sim_realtime=False, telemetry_hz=0, sim_has_hit_sensor=False)
    kinds = []
    conn.subscribe(lambda event: kinds.append(event.kind))
    try:
        identity = conn.connect()
        assert identity.has_hit_sensor is False
        results = [conn.robot.run_trial(0.95, 260.0, 0.0, 21.27) for _ in range(5)]
    finally:
        conn.disconnect()
    assert {r.outcome for r in results} == {"unknown"}
    assert all(r.outcome_source == "none" for r in results)
    assert all(abs(r.delay_ms - 260.0) < 1.0 for r in results)
    assert "hit" not in kinds and "miss" not in kinds
