"""The learning run loop: stop conditions, section IV phases, pause/step/stop, faults, replay."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robota_gui.learning import MultiDonut, Stage, table1_fitness
from robota_gui.learning.run_loop import (
    Execution,
    InitialPoint,
    LearningRun,
    OutcomeSource,
    Phase,
    ReplayMismatch,
    RunControl,
    RunSettings,
    RunStatus,
)

BOUNDS_1D = ((0.0, 2000.0),)


def _learner(seed: int = 3) -> MultiDonut:
    return MultiDonut(BOUNDS_1D, fitness=table1_fitness(1), seed=seed)


def _init(seed: int = 1, n: int = 5) -> list[InitialPoint]:
    rng = np.random.default_rng(seed)
    return [InitialPoint((float(v),)) for v in rng.uniform(0.0, 2000.0, n)]


class _Window:
    """A robot stand-in whose hit window moves right by `drift_ms` per launch."""

    def __init__(self, start_ms: float = 300.0, half_ms: float = 300.0, drift_ms: float = 0.0):
        self.centre_ms, self.half_ms, self.drift_ms = start_ms, half_ms, drift_ms
        self.calls: list[float] = []
        self.abort_next = 0

    def __call__(self, x: np.ndarray) -> Execution:
        self.calls.append(float(x[0]))
        if self.abort_next:
            self.abort_next -= 1
            return Execution(None, "link lost")
        hit = abs(float(x[0]) - self.centre_ms) <= self.half_ms
        self.centre_ms += self.drift_ms
        return Execution(hit, info={"launch": len(self.calls)})


def test_fitness_run_stops_at_n_successes_and_records_every_trial():
    recorded = []
    run = LearningRun(
        _learner(),
        RunSettings(n_trials=None, n_successes=10),
        init=_init(),
        record=recorded.append,
    )
    last = run.run()
    assert last.status is RunStatus.FINISHED
    assert last.n_phase_successes == 10
    assert [e.index for e in recorded] == list(range(1, len(recorded) + 1))
    assert len(recorded) == run.md.n_trials == last.n_told
    assert all(e.phase is Phase.FITNESS for e in recorded)
    assert [e.is_init for e in recorded[:5]] == [True] * 5
    fg = run.md.fitness
    for e in recorded:  # outcomes are the Fitness Gaussian's verdicts
        assert e.success == bool(fg.is_success(np.array(e.x))[0])
    assert last.measure1 == next(
        i + 1 for i in range(len(recorded)) if sum(e.success for e in recorded[: i + 1]) == 10
    )


def test_trials_stop_counts_after_initialisation():
    run = LearningRun(_learner(), RunSettings(n_trials=7), init=_init())
    last = run.run()
    assert last.n_phase_trials == 7
    assert last.n_told == 12
    assert last.next_point is None


def test_fitness_then_robot_runs_the_first_proposed_success_on_the_robot():
    robot = _Window(start_ms=300.0, drift_ms=50.0)
    run = LearningRun(
        _learner(),
        RunSettings(source=OutcomeSource.FITNESS_THEN_ROBOT, n_trials=10),
        init=_init(),
        execute=robot,
    )
    last = run.run()
    events = run.events
    training = [e for e in events if e.phase is Phase.FITNESS and not e.is_init]
    on_robot = [e for e in events if e.phase is Phase.ROBOT]
    assert training[-1].success and not any(e.success for e in training[:-1])
    assert on_robot[0].x == training[-1].x  # the same parameters, now on the robot
    assert len(on_robot) == len(robot.calls) == 10 == last.n_phase_trials
    assert last.n_phase_successes == sum(e.success for e in on_robot)
    assert last.phase is Phase.ROBOT
    # The robot's outcomes are told: the learner has every event.
    assert run.md.n_trials == len(events)


def test_training_gives_up_without_success():
    md = MultiDonut(BOUNDS_1D, fitness=table1_fitness(1), seed=0)
    run = LearningRun(
        md,
        RunSettings(source="fitness-then-robot", n_trials=5, max_training_trials=1),
        init=[InitialPoint((1900.0,))],
        execute=_Window(),
    )
    last = run.run()
    if any(e.phase is Phase.ROBOT for e in run.events):
        pytest.skip("the one training trial happened to succeed")
    assert last.status is RunStatus.FINISHED
    assert "no success" in last.message


def test_aborted_trial_pauses_and_retries_the_same_point():
    robot = _Window()
    robot.abort_next = 1
    recorded = []
    run = LearningRun(
        _learner(),
        RunSettings(source="robot", n_trials=4, n_abort_retries=0),
        init=[InitialPoint((250.0,), success=True)],
        execute=robot,
        record=recorded.append,
    )
    steps = run.steps()
    snaps = [next(steps), next(steps)]
    fault = snaps[-1]
    assert snaps[0].status is RunStatus.RUNNING  # initialised
    assert fault.status is RunStatus.FAULT and "link lost" in fault.message
    assert run.control.is_paused
    assert next(steps).status is RunStatus.PAUSED  # waits for the operator
    run.control.resume()
    rest = list(steps)
    assert rest[-1].status is RunStatus.FINISHED
    assert robot.calls[0] == robot.calls[1]  # retried, not re-asked
    assert recorded[1].success is None and recorded[1].reason == "link lost"
    assert run.md.n_trials == len(recorded) - 1  # the aborted trial is not told
    assert rest[-1].n_aborted == 1


def test_a_few_aborts_in_a_row_are_recorded_and_run_again_without_pausing():
    robot = _Window()
    robot.abort_next = 3
    recorded = []
    run = LearningRun(
        _learner(),
        RunSettings(source="robot", n_trials=4, n_abort_retries=3),
        init=[InitialPoint((250.0,), success=True)],
        execute=robot,
        record=recorded.append,
    )
    snaps = list(run.steps())
    assert all(s.status is not RunStatus.FAULT for s in snaps)
    assert snaps[-1].status is RunStatus.FINISHED and snaps[-1].n_aborted == 3
    assert robot.calls[0] == robot.calls[1] == robot.calls[2] == robot.calls[3]
    assert [r.success for r in recorded[1:4]] == [None, None, None]


def test_more_aborts_in_a_row_than_allowed_pause_the_run():
    robot = _Window()
    robot.abort_next = 3
    run = LearningRun(
        _learner(),
        RunSettings(source="robot", n_trials=4, n_abort_retries=2),
        init=[InitialPoint((250.0,), success=True)],
        execute=robot,
    )
    statuses = [s.status for s in itertools.islice(run.steps(), 5)]
    assert statuses[:4] == [RunStatus.RUNNING] * 3 + [RunStatus.FAULT]
    assert run.control.is_paused


def test_pause_step_and_stop():
    control = RunControl()
    run = LearningRun(_learner(), RunSettings(n_trials=50), init=_init(), control=control)
    steps = run.steps()
    assert next(steps).message == "initialised"
    next(steps)
    control.pause()
    snap = next(steps)
    assert snap.status is RunStatus.PAUSED and snap.next_point is not None
    assert next(steps).status is RunStatus.PAUSED  # stays paused
    n = snap.n_phase_trials
    pending = snap.next_point
    control.step()
    stepped = next(steps)
    assert stepped.n_phase_trials == n + 1 and stepped.last_point == pending
    assert next(steps).status is RunStatus.PAUSED
    assert not control.wait_runnable(0.01)
    control.stop()
    assert control.wait_runnable(0.01)
    final = next(steps)
    assert final.status is RunStatus.STOPPED and final.n_phase_trials == n + 1
    assert list(steps) == []


@pytest.mark.parametrize("cut", [3, 5, 6, 17, 30])
def test_replay_continues_with_the_same_points(cut):
    settings = RunSettings(n_trials=None, n_successes=15)
    whole = LearningRun(_learner(), settings, init=_init())
    whole.run()
    events = whole.events
    resumed = LearningRun(_learner(), settings, init=_init(), history=events[:cut])
    resumed.run()
    assert [e.x for e in resumed.events] == [e.x for e in events]
    assert [e.success for e in resumed.events] == [e.success for e in events]


def test_replay_of_a_robot_run_with_faults_continues_exactly():
    def make_robot():
        robot = _Window(drift_ms=40.0)
        return robot

    settings = RunSettings(source="fitness-then-robot", n_trials=8, n_abort_retries=0)
    robot = make_robot()
    run = LearningRun(_learner(), settings, init=_init(), execute=robot)
    steps = run.steps()
    for snap in steps:
        if snap.status is RunStatus.RUNNING and snap.phase is Phase.ROBOT:
            robot.abort_next = 1
            break
    fault = next(steps)
    assert fault.status is RunStatus.FAULT
    steps.close()
    history = run.events
    # Continue on the "same" robot state: the outcomes depend only on the points here.
    robot2 = _Window(drift_ms=40.0)
    robot2.centre_ms = robot.centre_ms
    resumed = LearningRun(_learner(), settings, init=_init(), history=history, execute=robot2)
    resumed.run()
    assert robot2.calls[0] == history[-1].x[0]  # the aborted point is retried first
    assert [e.x for e in resumed.events[: len(history)]] == [e.x for e in history]
    assert sum(1 for e in resumed.events if e.phase is Phase.ROBOT and e.success is not None) == 8


def test_replay_with_another_seed_is_refused():
    settings = RunSettings(n_trials=10)
    run = LearningRun(_learner(seed=3), settings, init=_init())
    run.run()
    with pytest.raises(ReplayMismatch, match="other settings"):
        list(LearningRun(_learner(seed=4), settings, init=_init(), history=run.events).steps())


def test_snapshot_stage_and_metrics_follow_the_learner():
    run = LearningRun(_learner(), RunSettings(n_trials=40), init=_init())
    last = run.run()
    md = run.md
    assert last.stage is md.stage is Stage.FITTED
    assert last.n_holes == md.n_holes
    outcomes = [e.success for e in run.events]
    assert last.rolling_success_rate == pytest.approx(np.mean(outcomes[-10:]))
    assert 0.0 <= last.acceptance_rate <= 1.0


def test_settings_refuse_bad_values():
    with pytest.raises(ValueError, match="stop condition"):
        RunSettings(n_trials=None, n_successes=None)
    with pytest.raises(ValueError, match="at least 1"):
        RunSettings(n_trials=0)
    with pytest.raises(ValueError, match="execute"):
        LearningRun(_learner(), RunSettings(source="robot"))
    with pytest.raises(ValueError, match="fitness"):
        LearningRun(MultiDonut(BOUNDS_1D, seed=0), RunSettings(), execute=_Window())
