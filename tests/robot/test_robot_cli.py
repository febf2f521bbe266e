"""`robota-gui sim` and `robota-gui ports`."""

from __future__ import annotations

import threading

import pytest

from robota_gui.cli import main
from robota_gui.robot.ports import list_ports


def test_ports_lists_the_simulator_first(capsys):
    ports = list_ports()
    assert ports[0].device == "sim" and ports[0].is_simulator
    assert main(["ports"]) == 0
    assert capsys.readouterr().out.startswith("sim\t")


def test_sim_command_prints_a_url_a_robot_can_use(capsys):
    code = {}
    thread = threading.Thread(
        target=lambda: code.update(
            rc=main(["sim", "--tcp", "0", "--seed", "3", "--duration-s", "0.3"])
        )
    )
    thread.start()
    thread.join(timeout=5.0)
    assert code["rc"] == 0
    assert capsys.readouterr().out.strip().startswith("socket://127.0.0.1:")


def test_sim_command_rejects_unknown_fault(capsys):
    assert main(["sim", "--fault", "gremlins=1"]) == 2
    assert "unknown fault 'gremlins'" in capsys.readouterr().err


def test_open_robot_sim_is_the_same_serial_path():
    from robota_gui.robot.connect import open_robot

    robot, sim = open_robot("sim", sim_realtime=False, sim_seed=4)
    try:
        assert sim is not None and robot.url == sim.url
        assert robot.connect().model == "Robota"
        assert robot.run_trial(0.9, 300.0, 0.0, 21.27).outcome in ("hit", "miss")
    finally:
        robot.disconnect()
        sim.close()


def test_parse_faults_reads_names_and_values():
    from robota_gui.robot.sim_link import SimFaults, parse_faults

    faults = parse_faults(["garble_rate=0.01", "latency-ms=5", "is_stalled"])
    assert faults == SimFaults(garble_rate=0.01, latency_ms=5.0, is_stalled=True)
    with pytest.raises(ValueError, match="needs a number"):
        parse_faults(["drop_rate=lots"])
    with pytest.raises(ValueError, match="between 0 and 1"):
        parse_faults(["drop_rate=2"])


def test_check_robot_refuses_an_unknown_fault_in_words(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["check-robot", "firmware", "--fault", "FAULT_NOPE"])
    assert exc.value.code == 2
    assert "FAULT_NOPE" in capsys.readouterr().err


def test_check_robot_refuses_a_fault_for_anything_but_the_firmware(capsys):
    assert main(["check-robot", "sim", "--fault", "FAULT_NO_WATCHDOG"]) == 2
    assert "reference firmware only" in capsys.readouterr().err
