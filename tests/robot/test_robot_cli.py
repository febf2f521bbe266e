"""`robota-gui sim` and `robota-gui ports`."""

from __future__ import annotations

import threading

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
