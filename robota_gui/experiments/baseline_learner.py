"""The shared base of the learners that run beside the MultiDonut (`ablations`' baselines and
`peers`' peers): the few attributes `LearningRun` reads, a seeded uniform draw in the box and
the trial counts. Its own module so that `ablations` (which builds every strategy, peers
included) and `peers` both import it and neither imports the other back.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robota_gui.learning import FitnessGaussian, Stage


class BaselineLearner:
    """What `LearningRun` reads from a learner, for strategies that are not a MultiDonut."""

    stage = Stage.EMPTY
    acceptance_rate = 1.0
    last_sampler = "uniform"
    n_holes = 0

    def __init__(
        self,
        bounds: Sequence[tuple[float, float]],
        fitness: FitnessGaussian | None = None,
        seed: int | None = None,
    ) -> None:
        self.bounds = np.asarray(bounds, dtype=float)
        self.fitness = fitness
        self._rng = np.random.default_rng([0 if seed is None else int(seed), 77])
        self.n_trials = 0
        self.n_successes = 0

    @property
    def bounds_width(self) -> NDArray[np.float64]:
        return self.bounds[:, 1] - self.bounds[:, 0]

    def _uniform(self) -> NDArray[np.float64]:
        lo = self.bounds[:, 0]
        return lo + self._rng.random(lo.size) * self.bounds_width

    def tell(self, x: ArrayLike, success: bool, *, wearing: bool = False) -> None:
        # `wearing` (MultiDonut.tell's robot-outcome flag) changes nothing here.
        self.n_trials += 1
        self.n_successes += int(bool(success))
