"""Owns the MultiDonut learner, its holes, the Fitness Gaussian and the density grid.
May import nothing of ours: numpy and scipy only (docs/architecture.md, Package map).

The learner of "Learning from Failed Demonstrations in Unreliable Systems", headless (no Qt,
no devices), usable from a notebook or a script.
"""

from robota_gui.learning.density_grid import DensityGrid
from robota_gui.learning.fitness_gaussian import DEFAULT_THRESHOLD, FitnessGaussian
from robota_gui.learning.metrics import (
    Fig7Blocks,
    fig7_blocks,
    measure1,
    measure2,
    success_rate_after,
    third_block_rate,
    trials_to_successes,
)
from robota_gui.learning.multi_donut import (
    Hole,
    MultiDonut,
    MultiDonutOptions,
    PositivePart,
    Stage,
    ToldTrial,
)
from robota_gui.learning.oracles import table1_fitness

__all__ = [
    "DEFAULT_THRESHOLD",
    "DensityGrid",
    "Fig7Blocks",
    "FitnessGaussian",
    "Hole",
    "MultiDonut",
    "MultiDonutOptions",
    "PositivePart",
    "Stage",
    "ToldTrial",
    "fig7_blocks",
    "measure1",
    "measure2",
    "success_rate_after",
    "table1_fitness",
    "third_block_rate",
    "trials_to_successes",
]
