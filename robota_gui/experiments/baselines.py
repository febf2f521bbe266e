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
) -> RepeatResult:
    """Run the same point ``n_trials`` times (the "repeat the first success" strategy).

    ``record`` gets each trial as a robot-phase `TrialEvent` (stage "fitted" is meaningless
    here, so the learner's EMPTY stage is given); ``stop()`` True ends it early.
    """
    from robota_gui.learning.multi_donut import Stage
    from robota_gui.learning.run_loop import Phase

    point = np.asarray(x, dtype=float)
    outcomes: list[bool | None] = []
    for i in range(n_trials):
        if stop is not None and stop():
            break
        result = execute(point.copy())
        outcomes.append(result.success)
        if record is not None:
            record(
                TrialEvent(
                    index=i + 1,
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
    return RepeatResult(x=tuple(float(v) for v in point), outcomes=tuple(outcomes))


def first_success(events: Sequence[TrialEvent]) -> TrialEvent | None:
    """The run's first success (the point the baseline repeats), or None."""
    for e in events:
        if e.success:
            return e
    return None
