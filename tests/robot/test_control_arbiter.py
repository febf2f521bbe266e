import threading

import pytest

from robota_gui.robot import RobotError
from robota_gui.robot.control_arbiter import ControlArbiter


def test_second_controller_is_refused_until_release():
    arbiter = ControlArbiter()
    arbiter.acquire("Human session")
    arbiter.acquire("Human session")  # re-entrant for the holder
    with pytest.raises(RobotError, match="driven by Human session") as info:
        arbiter.acquire("Robot learns")
    assert info.value.code == "busy"
    arbiter.release("Robot learns")  # a non-holder cannot release
    assert arbiter.owner == "Human session"
    arbiter.release("Human session")
    with arbiter.lease("Robot learns"):
        assert arbiter.owner == "Robot learns"
    assert arbiter.owner is None


def test_only_one_of_many_threads_wins():
    arbiter = ControlArbiter()
    winners = []
    barrier = threading.Barrier(8)

    def contender(i: int) -> None:
        barrier.wait()
        try:
            arbiter.acquire(f"c{i}")
            winners.append(i)
        except RobotError:
            pass

    threads = [threading.Thread(target=contender, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(winners) == 1
    assert arbiter.owner == f"c{winners[0]}"
