"""Statistics of recorded trials: Table I of "Learning from Failed Demonstrations in Unreliable
Systems" (range, mean and SD of each parameter over hits and over all trials) and how well a
Fitness Gaussian fitted on the hits separates hits from misses (section II-F, Fig 6).
Headless (numpy); the Data tab and the experiments both use it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robota_gui.learning import FitnessGaussian
from robota_gui.storage import TrialRecord

#: The parameters of Table I, in its order, with their nominal ranges (section II-A).
PARAMETERS: tuple[tuple[str, str, tuple[float, float]], ...] = (
    ("speed", "Speed", (0.0, 1.0)),
    ("delay_ms", "ΔT (ms)", (0.0, math.inf)),
    ("theta1_deg", "θ1 (°)", (-105.0, 21.27)),
    ("theta2_deg", "θ2 (°)", (-105.0, 21.27)),
)

#: Table I of the paper: (mean over hits, mean overall, SD over hits, SD overall). The paper
#: heads the last two columns "Variance", but the values are standard deviations (docs/learning.md).
PAPER_TABLE1: dict[str, tuple[float, float, float, float]] = {
    "speed": (0.91, 0.81, 0.08, 0.24),
    "delay_ms": (298.04, 695.20, 325.43, 637.50),
    "theta1_deg": (0.0140, 0.216, 0.0083, 0.113),
    "theta2_deg": (21.27, 14.83, 0.0, 9.87),
}
#: Section II-B: 53 hits in 266 trials.
PAPER_HIT_RATE = 53 / 266


@dataclass(frozen=True)
class TrialArrays:
    """Decided trials (hit or miss, not discarded) as arrays, in the order given.

    A value that does not exist is NaN: the ΔT and angles of a trial without a strike (a
    miss where the ball passed first). Statistics leave NaN out, per parameter; `with_delay`
    keeps the trials that have a ΔT (the Fitness Gaussian's space).
    """

    speed: NDArray[np.float64]
    delay_ms: NDArray[np.float64]
    theta1_deg: NDArray[np.float64]
    theta2_deg: NDArray[np.float64]
    is_hit: NDArray[np.bool_]

    @property
    def n(self) -> int:
        return int(self.is_hit.size)

    @property
    def n_hits(self) -> int:
        return int(self.is_hit.sum())

    @property
    def hit_rate(self) -> float:
        return self.n_hits / self.n if self.n else math.nan

    def column(self, name: str) -> NDArray[np.float64]:
        return getattr(self, name)

    def subset(self, keep: NDArray[np.bool_]) -> TrialArrays:
        """The trials where `keep` is True, in order."""
        return TrialArrays(
            speed=self.speed[keep],
            delay_ms=self.delay_ms[keep],
            theta1_deg=self.theta1_deg[keep],
            theta2_deg=self.theta2_deg[keep],
            is_hit=self.is_hit[keep],
        )

    def with_delay(self) -> TrialArrays:
        """The trials with a ΔT and a speed (a strike happened): the Fitness Gaussian's points."""
        keep = np.isfinite(self.delay_ms) & np.isfinite(self.speed)
        return self if keep.all() else self.subset(keep)

    def points(self, dims: int) -> NDArray[np.float64]:
        """(n, 1) ΔT or (n, 2) (ΔT, v): the spaces of the paper's Fitness Gaussians."""
        if dims == 1:
            return self.delay_ms.reshape(-1, 1)
        if dims == 2:
            return np.column_stack([self.delay_ms, self.speed])
        raise ValueError("dims must be 1 or 2")


def decided_trials(records: Iterable[TrialRecord]) -> TrialArrays:
    """The hits and misses among `records` (aborted and discarded trials left out)."""
    rows = [r for r in records if r.outcome in ("hit", "miss") and not r.discarded]
    return TrialArrays(
        speed=np.array([r.speed for r in rows], dtype=float),
        delay_ms=np.array([r.delay_ms for r in rows], dtype=float),
        theta1_deg=np.array([r.theta1_deg for r in rows], dtype=float),
        theta2_deg=np.array([r.theta2_deg for r in rows], dtype=float),
        is_hit=np.array([r.outcome == "hit" for r in rows], dtype=bool),
    )


@dataclass(frozen=True)
class ParameterStats:
    """One row of Table I. SDs are sample SDs (ddof 1); NaN where there are too few trials.
    `n_hits` and `n_all` count the trials that have this value (no strike: no ΔT, no angles)."""

    name: str
    label: str
    range_min: float
    range_max: float
    observed_min: float
    observed_max: float
    mean_hits: float
    mean_all: float
    sd_hits: float
    sd_all: float
    n_hits: int
    n_all: int


def _mean(a: NDArray[np.float64]) -> float:
    return float(a.mean()) if a.size else math.nan


def _sd(a: NDArray[np.float64]) -> float:
    return float(a.std(ddof=1)) if a.size > 1 else math.nan


def table1(trials: TrialArrays) -> list[ParameterStats]:
    """Table I for these trials: per parameter, range, mean and SD over hits and overall."""
    out = []
    for name, label, (lo, hi) in PARAMETERS:
        column = trials.column(name)
        has = np.isfinite(column)  # no value (no strike) counts in neither mean nor range
        values, hits = column[has], column[has & trials.is_hit]
        out.append(
            ParameterStats(
                name=name,
                label=label,
                range_min=lo,
                range_max=hi,
                observed_min=float(values.min()) if values.size else math.nan,
                observed_max=float(values.max()) if values.size else math.nan,
                mean_hits=_mean(hits),
                mean_all=_mean(values),
                sd_hits=_sd(hits),
                sd_all=_sd(values),
                n_hits=int(hits.size),
                n_all=int(values.size),
            )
        )
    return out


@dataclass(frozen=True)
class Separation:
    """How a Fitness Gaussian fitted on the hits classifies the hits and misses (Fig 6).

    ``fitness.threshold`` maximises Youden's J on these trials; ``auc`` the probability
    that a random hit has a higher fitness than a random miss (0.5 = no separation).
    """

    dims: int
    fitness: FitnessGaussian
    n_true_hit: int  # hits inside the threshold region
    n_false_miss: int  # hits outside
    n_false_hit: int  # misses inside
    n_true_miss: int  # misses outside

    @property
    def accuracy(self) -> float:
        n = self.n_true_hit + self.n_false_miss + self.n_false_hit + self.n_true_miss
        return (self.n_true_hit + self.n_true_miss) / n if n else math.nan

    @property
    def sensitivity(self) -> float:
        n = self.n_true_hit + self.n_false_miss
        return self.n_true_hit / n if n else math.nan

    @property
    def specificity(self) -> float:
        n = self.n_false_hit + self.n_true_miss
        return self.n_true_miss / n if n else math.nan

    auc: float = math.nan


class StatsError(ValueError):
    """The trials cannot give this statistic (said in words)."""


def auc(scores_pos: NDArray[np.float64], scores_neg: NDArray[np.float64]) -> float:
    """Mann-Whitney estimate of P(pos > neg) + ½ P(pos = neg): scipy's U of the positives
    (ties count a half) over the number of pairs."""
    if scores_pos.size == 0 or scores_neg.size == 0:
        return math.nan
    from scipy.stats import mannwhitneyu  # scipy.stats takes ~0.3 s to import: not at start

    u = mannwhitneyu(scores_pos, scores_neg, alternative="two-sided", method="asymptotic")
    return float(u.statistic / (scores_pos.size * scores_neg.size))


def youden_threshold(f_hits: NDArray[np.float64], f_misses: NDArray[np.float64]) -> float:
    """The fitness threshold maximising sensitivity + specificity − 1 over the trials' own
    fitness values (ties: the highest threshold); 1 SD radius when there are no misses."""
    from robota_gui.learning import DEFAULT_THRESHOLD

    if f_misses.size == 0:
        return float(min(DEFAULT_THRESHOLD, f_hits.min()))
    # Every candidate at once (sorted counts instead of a pass over the trials per threshold:
    # 50 000 trials took 0.3 s that way, on the GUI thread of the Data tab).
    thresholds = np.unique(f_hits)[::-1]
    hits, misses = np.sort(f_hits), np.sort(f_misses)
    sensitivity = (hits.size - np.searchsorted(hits, thresholds, side="left")) / hits.size
    specificity = np.searchsorted(misses, thresholds, side="left") / misses.size
    j = sensitivity + specificity - 1.0
    # The highest threshold whose J is the best (to rounding).
    best_t = float(thresholds[int(np.argmax(j >= j.max() - 1e-12))])
    return min(max(best_t, 1e-300), 1.0)


#: Per-axis SD floors when the hits alone cannot define a covariance: 10 ms, 0.01 speed.
MIN_SD = {1: (10.0,), 2: (10.0, 0.01)}


def fitness_separation(trials: TrialArrays, dims: int) -> Separation:
    """Fit the Fitness Gaussian to the hits (ΔT in 1-D; ΔT and speed in 2-D) with the threshold
    that best separates them from the misses (Youden's J), and count how it classifies every
    trial. Youden's J rather than plain accuracy: with 20 % hits, "everything is a miss" is
    80 % accurate and would win."""
    if dims not in (1, 2):
        raise StatsError("the Fitness Gaussian is 1-D (ΔT) or 2-D (ΔT, speed)")
    trials = trials.with_delay()  # a trial without a strike has no point in this space
    if trials.n_hits < 2:
        raise StatsError(
            f"fitting a Fitness Gaussian needs at least 2 hits with a ΔT (have {trials.n_hits})"
        )
    pts = trials.points(dims)
    try:
        fg = FitnessGaussian.fit(pts[trials.is_hit], min_sd=MIN_SD[dims])
    except ValueError:  # the hits lie on a line: no Gaussian spans the plane
        raise StatsError(
            f"a {dims}-D Fitness Gaussian cannot be fitted to these {trials.n_hits} hits: they "
            "lie on one line in (ΔT, speed); more hits are needed"
        ) from None
    f = fg.fitness(pts)
    fg = fg.with_threshold(youden_threshold(f[trials.is_hit], f[~trials.is_hit]))
    inside = fg.is_success(pts)
    return Separation(
        dims=dims,
        fitness=fg,
        n_true_hit=int(np.sum(inside & trials.is_hit)),
        n_false_miss=int(np.sum(~inside & trials.is_hit)),
        n_false_hit=int(np.sum(inside & ~trials.is_hit)),
        n_true_miss=int(np.sum(~inside & ~trials.is_hit)),
        auc=auc(f[trials.is_hit], f[~trials.is_hit]),
    )


@dataclass(frozen=True)
class Table1Check:
    """One comparison of our statistic with the paper's, with the tolerance we accept."""

    what: str
    ours: float
    paper: float
    tolerance: float
    why: str = ""

    @property
    def is_within(self) -> bool:
        return math.isfinite(self.ours) and abs(self.ours - self.paper) <= self.tolerance


#: Tolerances for synthetic data against Table I (docs/simulator.md explains the ΔT ones: the
#: simulator's hit window in ΔT is narrower than the paper's spread, and a strike later than
#: the robot's ΔT limit of 2 s is not a trial, so recorded ΔT overall has a shorter tail).
TABLE1_TOLERANCES: dict[tuple[str, str], tuple[float, str]] = {
    ("speed", "mean_hits"): (0.04, ""),
    ("speed", "sd_hits"): (0.04, ""),
    ("speed", "mean_all"): (0.06, ""),
    ("speed", "sd_all"): (0.08, ""),
    ("delay_ms", "mean_hits"): (100.0, ""),
    ("delay_ms", "sd_hits"): (200.0, "hit window in ΔT narrower than the paper's spread"),
    ("delay_ms", "mean_all"): (250.0, "no strike later than the robot's 2 s ΔT limit"),
    ("delay_ms", "sd_all"): (400.0, "no strike later than the robot's 2 s ΔT limit"),
    ("theta1_deg", "mean_hits"): (0.3, ""),
    ("theta2_deg", "mean_hits"): (0.3, ""),
    ("theta2_deg", "mean_all"): (4.0, ""),
    ("theta2_deg", "sd_all"): (4.0, ""),
}


def compare_with_paper(stats: Sequence[ParameterStats], hit_rate: float) -> list[Table1Check]:
    """Our Table I against the paper's, with the stated tolerances, plus the hit rate."""
    by_name = {s.name: s for s in stats}
    checks = [Table1Check("hit rate", hit_rate, PAPER_HIT_RATE, 0.07)]
    order = ("mean_hits", "mean_all", "sd_hits", "sd_all")
    for (name, field_name), (tol, why) in TABLE1_TOLERANCES.items():
        s = by_name.get(name)
        if s is None:
            continue
        paper = PAPER_TABLE1[name][order.index(field_name)]
        checks.append(Table1Check(f"{name} {field_name}", getattr(s, field_name), paper, tol, why))
    return checks
