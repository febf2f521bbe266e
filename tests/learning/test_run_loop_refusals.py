"""Trials the robot refused (never started): no event, no row, the same point again; a latched
e-stop pauses at once, other refusals after three in a row (issue 24, items 2 and 5)."""

from __future__ import annotations

import itertools

import numpy as np

from robota_gui.learning import MultiDonut, table1_fitness
from robota_gui.learning.run_loop import (
    ESTOP_REFUSAL,
    Execution,
    InitialPoint,
    LearningRun,
    RunSettings,
    RunStatus,
)


class _RefusingRobot:
    """Hits in [0, 600] ms; refuses the next trials with the codes queued in `refusals`."""

    def __init__(self, refusals: list[str] | None = None) -> None:
        self.refusals = list(refusals or [])
        self.calls: list[float] = []

    def __call__(self, x: np.ndarray) -> Execution:
        self.calls.append(float(x[0]))
        if self.refusals:
            code = self.refusals.pop(0)
            return Execution(None, f"refused: {code}", is_started=False, refusal=code)
        return Execution(float(x[0]) <= 600.0, info={"launch": len(self.calls)})


def _run(robot: _RefusingRobot, recorded: list, init=None, **settings) -> LearningRun:
    return LearningRun(
        MultiDonut(((0.0, 2000.0),), fitness=table1_fitness(1), seed=3),
        RunSettings(source="robot", n_trials=4, **settings),
        init=init if init is not None else [InitialPoint((250.0,), success=True)],
        execute=robot,
        record=recorded.append,
    )


def test_a_refused_trial_writes_no_event_and_runs_its_point_again():
    robot = _RefusingRobot(["BUSY", "NO_SESSION"])
    recorded: list = []
    snaps = list(_run(robot, recorded).steps())
    assert snaps[-1].status is RunStatus.FINISHED and snaps[-1].n_phase_trials == 4
    assert all(s.status is not RunStatus.FAULT for s in snaps)
    # Two refusals and four trials: six calls, the first three at the same point.
    assert len(robot.calls) == 6 and robot.calls[0] == robot.calls[1] == robot.calls[2]
    # The initial point and the four trials that ran, nothing for the refusals.
    assert len(recorded) == 5 and all(e.success is not None for e in recorded)
    assert [e.index for e in recorded] == [1, 2, 3, 4, 5]
    assert snaps[-1].n_aborted == 0 and snaps[-1].n_refused == 2
    retried = [s for s in snaps if s.refusal]
    assert [s.refusal for s in retried] == ["BUSY", "NO_SESSION"]
    assert all("running it again" in s.message for s in retried)


def test_three_refusals_in_a_row_fault_the_run_in_words():
    robot = _RefusingRobot(["RANGE"] * 3)
    recorded: list = []
    run = _run(robot, recorded)
    snaps = list(itertools.islice(run.steps(), 4))
    fault = snaps[-1]
    assert [s.status for s in snaps] == [RunStatus.RUNNING] * 3 + [RunStatus.FAULT]
    assert fault.refusal == "RANGE"
    assert "refused 3 trials in a row" in fault.message and "refused: RANGE" in fault.message
    assert run.control.is_paused
    assert len(recorded) == 1  # the initial demonstration only


def test_a_latched_estop_pauses_at_once_and_the_point_runs_after_continue():
    robot = _RefusingRobot([ESTOP_REFUSAL])
    recorded: list = []
    run = _run(robot, recorded)
    steps = run.steps()
    assert next(steps).message == "initialised"
    fault = next(steps)
    assert fault.status is RunStatus.FAULT and fault.refusal == ESTOP_REFUSAL
    assert "emergency stop is latched" in fault.message
    assert run.control.is_paused
    assert next(steps).status is RunStatus.PAUSED  # nothing is sent until the operator acts
    assert len(robot.calls) == 1 and len(recorded) == 1
    run.control.resume()  # the operator reset the stop and pressed Continue
    rest = list(steps)
    assert rest[-1].status is RunStatus.FINISHED
    assert robot.calls[1] == robot.calls[0] and len(recorded) == 5


def test_refused_initial_points_on_the_robot_are_run_again_unrecorded():
    robot = _RefusingRobot(["BUSY"])
    recorded: list = []
    init = [InitialPoint((300.0,)), InitialPoint((900.0,))]
    snaps = list(_run(robot, recorded, init=init).steps())
    assert snaps[-1].status is RunStatus.FINISHED
    assert robot.calls[:3] == [300.0, 300.0, 900.0]
    assert [e.x for e in recorded[:2]] == [(300.0,), (900.0,)]
    assert all(e.is_init for e in recorded[:2]) and len(recorded) == 6


def test_refusals_between_outcomes_do_not_add_up_to_a_fault():
    robot = _RefusingRobot(["BUSY", "BUSY"])
    recorded: list = []
    run = _run(robot, recorded, n_refusals_to_fault=3)
    # Refused twice, then a trial runs, then twice more: never three in a row.
    original = robot.__call__

    def execute(x: np.ndarray) -> Execution:
        if len(robot.calls) == 3:
            robot.refusals = ["BUSY", "BUSY"]
        return original(x)

    run._execute = execute
    snaps = list(run.steps())
    assert all(s.status is not RunStatus.FAULT for s in snaps)
    assert snaps[-1].n_refused == 4
