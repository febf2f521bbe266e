"""Baselines for the learning runs: repeating the first success on the robot (paper, section IV
and Fig 10), against which the MultiDonut's adaptation to a wearing robot is compared.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from robota_gui.learning.run_loop import Execution, TrialEvent


@dataclass(frozen=True)
class RepeatResult:
    """Outcomes of repeating one point: True hit, False miss, None aborted."""

    x: tuple[float, ...]
    outcomes: tuple[bool | None, ...]
    #: Set when the robot kept refusing the point (its code, e.g. RANGE) or its e-stop is
    #: latched (ESTOP): the repeats stopped there, and the refused tries are not outcomes.
    refusal: str = ""

    @property
    def n_successes(self) -> int:
        return sum(1 for o in self.outcomes if o)

    @property
    def last_success_trial(self) -> int | None:
        """1-based trial of the last hit (the paper: none after about the 4th)."""
        hits = [i + 1 for i, o in enumerate(self.outcomes) if o]
        return hits[-1] if hits else None


def repeat_point(
    execute: Callable[[np.ndarray], Execution],
    x: Sequence[float],
    n_trials: int,
    record: Callable[[TrialEvent], None] | None = None,
    stop: Callable[[], bool] | None = None,
    max_refusals: int = 3,
) -> RepeatResult:
    """Run the same point ``n_trials`` times (the "repeat the first success" strategy).

    ``record`` gets each trial as a robot-phase `TrialEvent` (stage "fitted" is meaningless
    here, so the learner's EMPTY stage is given); ``stop()`` True ends it early. A try the
    robot provably never ran (`Execution.is_started` False) is no trial and no event, as in a
    learning run: it is tried again, up to ``max_refusals`` in a row, and a latched e-stop
    ends the repeats at once (`RepeatResult.refusal` says why).
    """
    from robota_gui.learning.multi_donut import Stage
    from robota_gui.learning.run_loop import ESTOP_REFUSAL, Phase

    point = np.asarray(x, dtype=float)
    outcomes: list[bool | None] = []
    refusal, n_refused = "", 0
    while len(outcomes) < n_trials:
        if stop is not None and stop():
            break
        result = execute(point.copy())
        if not result.is_started:
            n_refused += 1
            if result.refusal == ESTOP_REFUSAL or n_refused >= max_refusals:
                refusal = result.refusal or "refused"
                break
            continue
        n_refused = 0
        outcomes.append(result.success)
        if record is not None:
            record(
                TrialEvent(
                    index=len(outcomes),
                    x=tuple(float(v) for v in point),
                    phase=Phase.ROBOT,
                    is_init=False,
                    success=result.success,
                    fitness=None,
                    stage=Stage.EMPTY,
                    reason=result.reason,
                    label="repeat first success",
                    info=dict(result.info),
                )
            )
    return RepeatResult(x=tuple(float(v) for v in point), outcomes=tuple(outcomes), refusal=refusal)


def first_success(events: Sequence[TrialEvent]) -> TrialEvent | None:
    """The run's first success (the point the baseline repeats), or None."""
    for e in events:
        if e.success:
            return e
    return None


def run_repeat_baseline(
    store,
    robot,
    space,
    x: Sequence[float],
    n_trials: int,
    *,
    of_session: str = "",
    service_first: bool = True,
    stop: Callable[[], bool] | None = None,
    on_event: Callable[[TrialEvent], None] | None = None,
) -> tuple[RepeatResult, str | None]:
    """Repeat ``x`` on ``robot`` as its own "experiment" session (Fig 10's comparison).

    ``service_first`` resets the wear of a robot that supports it (the simulator), so the
    baseline starts from the same state as the learning run did. Returns the result and the
    session id (None when ``store`` is None).
    """
    from robota_gui import __version__
    from robota_gui.experiments.learning_session import RobotExecutor, SessionRecorder
    from robota_gui.robot.interface import RobotError
    from robota_gui.storage import SessionMeta, new_session_id

    serviced = False
    if service_first:
        try:
            robot.maintenance()
            serviced = True
        except RobotError:
            serviced = False  # a real robot: it starts as worn as it is
    writer = None
    if store is not None:
        writer = store.create(
            SessionMeta(
                session_id=new_session_id("experiment", "repeat-first-success"),
                kind="experiment",
                app_version=__version__,
                synthetic=True,
                notes="baseline: repeat the first success (paper, section IV, Fig 10)",
                extra={
                    "baseline": "repeat_first_success",
                    "of_session": of_session,
                    "x": [float(v) for v in x],
                    "serviced_first": serviced,
                    "space": {"dims": space.dims, "fixed_speed": space.fixed_speed},
                },
            )
        )
    recorder = SessionRecorder(writer, space) if writer is not None else None

    def record(event: TrialEvent) -> None:
        if recorder is not None:
            recorder(event)
        if on_event is not None:
            on_event(event)

    try:
        result = repeat_point(RobotExecutor(robot, space), x, n_trials, record=record, stop=stop)
    except BaseException:
        if writer is not None:
            writer.release()
        raise
    if writer is not None:
        writer.close()
    return result, None if writer is None else writer.session_id
