"""`demo-data --port URL`: the scripted volunteers play on the robot at URL, not on a simulator
of their own (issue 24, item 7: the robot saw 0 connections)."""

from __future__ import annotations

import pytest

from robota_gui.cli import main
from robota_gui.experiments.demo_data import DemoDataRequest, generate_demo_data
from robota_gui.experiments.experiment_runs import human_subjects
from robota_gui.robot.sim_link import start_embedded_simulator
from robota_gui.storage import SessionStore


def _lab_robot():
    """A robot of the lab's own on a real pty (its identity is not a simulator's)."""
    return start_embedded_simulator(
        seed=3, realtime=True, wear_per_launch=0.0, serial_number="RB-0042",
        firmware_version="robota-2.4.1",
    )  # fmt: skip


@pytest.mark.timing  # volunteers play in real time on a robot at a port
def test_volunteers_play_on_the_robot_at_the_port(sessions_dir):
    store = SessionStore(sessions_dir)
    with _lab_robot() as handle:
        request = DemoDataRequest(2, 2, seed=1, port=handle.url)
        progress = list(generate_demo_data(store, request))
        n_launches = handle.firmware.n_launches
    assert {p.subject_id for p in progress} == {"SIM01", "SIM02"}
    subjects = human_subjects(store)
    assert [len(s.trials) for s in subjects] == [2, 2]
    # Every ball of these sessions was launched by that robot, in real time.
    assert n_launches >= 4
    for summary in store.list():
        meta = store.load(summary.session_id).meta
        assert meta.robot["serial_number"] == "RB-0042" and meta.synthetic
        assert meta.extra["port"] == handle.url and meta.extra["time_scale"] == 1.0
        assert "sim_seed" not in meta.extra  # no simulator of its own was started


def test_an_unreachable_port_is_said_in_words(sessions_dir, tmp_path):
    request = DemoDataRequest(1, 1, port=str(tmp_path / "no-such-port"))
    with pytest.raises(RuntimeError, match="cannot reach the robot on"):
        list(generate_demo_data(SessionStore(sessions_dir), request))
    assert SessionStore(sessions_dir).list() == []


def test_the_demo_data_command_plays_on_the_port(sessions_dir):
    with _lab_robot() as handle:
        code = main(["--sessions", str(sessions_dir), "demo-data", "--port", handle.url,
                     "--subjects", "1", "--trials", "1"])  # fmt: skip
        n_launches = handle.firmware.n_launches
    assert code == 0 and n_launches >= 1


def test_a_time_scale_with_a_port_is_refused_in_words(sessions_dir, capsys):
    code = main(["--sessions", str(sessions_dir), "demo-data", "--port", "socket://127.0.0.1:9",
                 "--time-scale", "4", "--subjects", "1", "--trials", "1"])  # fmt: skip
    assert code == 2
    assert "real time" in capsys.readouterr().err
