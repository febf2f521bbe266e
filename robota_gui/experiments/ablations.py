"""Baselines every experiment runs beside the MultiDonut, on the same seeds: uniform random
search, repeat-last-success, and the ablation "Gaussian without holes" (the MultiDonut with its
failure holes switched off). Each speaks the learner's ask/tell and exposes the few attributes
`LearningRun` reads, so the issue-7 run loop drives all of them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robota_gui.experiments.baseline_learner import BaselineLearner
from robota_gui.experiments.peers import Peer, make_peer
from robota_gui.learning import FitnessGaussian, MultiDonut, MultiDonutOptions

#: Strategy names, in the order tables and figures list them.
STRATEGIES = ("multidonut", "uniform-random", "repeat-last-success", "gaussian-no-holes")

#: MultiDonut options with every hole flat: the positive part alone (the ablation).
NO_HOLES = {
    "hole_height_near": 0.0,
    "hole_height_far": 0.0,
    "adaptation_hole_height": 0.0,
    "plain_hole_height": 0.0,
}


class UniformRandomSearch(BaselineLearner):
    """Each trial uniformly at random in the box, ignoring every outcome."""

    def ask(self) -> NDArray[np.float64]:
        return self._uniform()


class RepeatLastSuccess(BaselineLearner):
    """Repeat the most recent success; before the first success, explore uniformly at random
    (the initial points count: a successful demonstration is repeated at once)."""

    last_sampler = "repeat"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._last_success: NDArray[np.float64] | None = None

    def tell(self, x: ArrayLike, success: bool, *, wearing: bool = False) -> None:
        super().tell(x, success, wearing=wearing)
        if success:
            self._last_success = np.asarray(x, dtype=float).copy()

    def ask(self) -> NDArray[np.float64]:
        if self._last_success is not None:
            return self._last_success.copy()
        return self._uniform()


def make_strategy(
    name: str,
    bounds: Sequence[tuple[float, float]],
    fitness: FitnessGaussian | None,
    seed: int,
    options: Mapping[str, Any] | None = None,
):
    """A fresh learner of strategy `name` (one of `STRATEGIES` or `peers.Peer`); `options` are
    `MultiDonutOptions` fields for the MultiDonut (the ablation keeps its holes off)."""
    opts = dict(options or {})
    if name == "multidonut":
        return MultiDonut(bounds, fitness=fitness, seed=seed, options=MultiDonutOptions(**opts))
    if name == "gaussian-no-holes":
        return MultiDonut(
            bounds, fitness=fitness, seed=seed, options=MultiDonutOptions(**{**opts, **NO_HOLES})
        )
    if name == "uniform-random":
        return UniformRandomSearch(bounds, fitness, seed)
    if name == "repeat-last-success":
        return RepeatLastSuccess(bounds, fitness, seed)
    if name in {p.value for p in Peer}:
        return make_peer(name, bounds, fitness, seed)
    names = ", ".join((*STRATEGIES, *(p.value for p in Peer)))
    raise ValueError(f"unknown strategy {name!r}; choose from {names}")
