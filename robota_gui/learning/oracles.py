"""The paper's Table I success statistics as a ready-made Fitness Gaussian (noise-free oracle).

Table I's "Variance" columns are standard deviations (0.24 around a mean of 0.81 on [0, 1]
could not be a variance of a plausible spread), so they are used as SDs here.
"""

from __future__ import annotations

from robota_gui.learning.fitness_gaussian import DEFAULT_THRESHOLD, FitnessGaussian

#: Table I, successful trials: ΔT mean and SD (ms), launch speed v mean and SD (0..1).
TABLE1_DELAY_MEAN_MS = 298.04
TABLE1_DELAY_SD_MS = 325.43
TABLE1_SPEED_MEAN = 0.91
TABLE1_SPEED_SD = 0.08

#: The search box of the paper's experiments: ΔT ∈ [0, 2000] ms, v ∈ [0, 1].
TABLE1_BOUNDS_2D = ((0.0, 2000.0), (0.0, 1.0))
TABLE1_BOUNDS_1D = ((0.0, 2000.0),)


def table1_fitness(dims: int = 2, threshold: float = DEFAULT_THRESHOLD) -> FitnessGaussian:
    """Fitness Gaussian over (ΔT ms, v) when dims=2, or ΔT alone when dims=1 (v fixed)."""
    if dims == 1:
        return FitnessGaussian.from_mean_sd(
            [TABLE1_DELAY_MEAN_MS], [TABLE1_DELAY_SD_MS], threshold=threshold
        )
    if dims == 2:
        return FitnessGaussian.from_mean_sd(
            [TABLE1_DELAY_MEAN_MS, TABLE1_SPEED_MEAN],
            [TABLE1_DELAY_SD_MS, TABLE1_SPEED_SD],
            threshold=threshold,
        )
    raise ValueError(f"Table I gives a 1-D (ΔT) or 2-D (ΔT, v) model, not {dims}-D")
