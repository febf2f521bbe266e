"""Honest peers of the MultiDonut for a wearing robot (issue 16): discounted Beta-Bernoulli
Thompson sampling on a grid, and a Gaussian process on a probit surrogate with Thompson sampling
or expected success, with and without forgetting. Each is seeded from the same demonstrations and
Fitness Gaussian as the MultiDonut and speaks its ask/tell, so `LearningRun` drives all of them
on the same seeds. numpy/scipy only.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve
from scipy.special import ndtr

from robota_gui.experiments.baseline_learner import BaselineLearner
from robota_gui.learning import FitnessGaussian


class Peer(StrEnum):
    """The peers, in the order tables list them."""

    GRID_THOMPSON = "grid-thompson"
    GP_THOMPSON = "gp-thompson"
    GP_EXPECTED = "gp-expected"
    GP_THOMPSON_FORGET = "gp-thompson-forget"
    GP_EXPECTED_FORGET = "gp-expected-forget"


#: Grid cells per axis by learner dimension (1-D: 40 ms cells of ΔT).
GRID_CELLS = {1: (50,), 2: (25, 10), 3: (12, 6, 6), 4: (12, 6, 5, 5)}
#: Discount of the grid's counts per trial: evidence halves in about two trials, fast enough
#: for a window that moves within a handful of launches.
GRID_DISCOUNT = 0.7
#: Prior pseudo-trials per cell from the Fitness Gaussian.
GRID_PRIOR_STRENGTH = 2.0


def prior_probit(fitness: FitnessGaussian | None, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The Fitness Gaussian as a prior in probit units: +1 at its mean, 0 on the edge of its
    success region (1 SD), below it outside; 0 (a coin) without a Fitness Gaussian."""
    if fitness is None:
        return np.zeros(len(x))
    d2 = fitness.mahalanobis(x) ** 2
    return np.clip(1.0 - d2 / fitness.radius_sd**2, -3.0, 1.0)


class GridThompson(BaselineLearner):
    """Discounted Beta-Bernoulli Thompson sampling on a grid of cells over the box.

    Each cell holds a Beta posterior of its hit rate: the prior is the Fitness Gaussian's
    judgement of the cell's centre, and every outcome's count is multiplied by ``discount``
    after each trial, so old evidence fades back to the prior as the robot wears."""

    last_sampler = "grid-thompson"

    def __init__(
        self,
        bounds: Sequence[tuple[float, float]],
        fitness: FitnessGaussian | None = None,
        seed: int | None = None,
        *,
        discount: float = GRID_DISCOUNT,
        cells: Sequence[int] | None = None,
    ) -> None:
        super().__init__(bounds, fitness, seed)
        if not 0.0 < discount <= 1.0:
            raise ValueError("discount must be in (0, 1]")
        self.discount = float(discount)
        d = len(self.bounds)
        self.cells = tuple(cells or GRID_CELLS[d])
        axes = [(np.arange(n) + 0.5) / n for n in self.cells]
        mesh = np.meshgrid(*axes, indexing="ij")
        self._centres_u = np.stack([m.reshape(-1) for m in mesh], axis=1)
        centres = self.bounds[:, 0] + self._centres_u * self.bounds_width
        p = ndtr(prior_probit(fitness, centres))
        self._a0 = GRID_PRIOR_STRENGTH * p + 0.5
        self._b0 = GRID_PRIOR_STRENGTH * (1.0 - p) + 0.5
        self._hits = np.zeros(len(centres))
        self._misses = np.zeros(len(centres))

    def _cell(self, x: ArrayLike) -> int:
        u = (np.asarray(x, dtype=float) - self.bounds[:, 0]) / self.bounds_width
        idx = np.clip((u * self.cells).astype(int), 0, np.array(self.cells) - 1)
        return int(np.ravel_multi_index(tuple(idx), self.cells))

    def tell(self, x: ArrayLike, success: bool, *, wearing: bool = False) -> None:
        super().tell(x, success, wearing=wearing)
        self._hits *= self.discount
        self._misses *= self.discount
        cell = self._cell(x)
        if success:
            self._hits[cell] += 1.0
        else:
            self._misses[cell] += 1.0

    def ask(self) -> NDArray[np.float64]:
        draw = self._rng.beta(self._a0 + self._hits, self._b0 + self._misses)
        cell = int(np.argmax(draw))
        u = self._centres_u[cell] + (self._rng.random(len(self.cells)) - 0.5) / self.cells
        return self.bounds[:, 0] + u * self.bounds_width


#: GP constants (standardised coordinates, probit units). The length scale is a quarter of
#: the Table I success region's half-width along ΔT (325 ms of 2000), so a miss at one side of
#: the region says little about the other side.
GP_LENGTH_SCALE = 0.08
GP_SIGNAL_SD = 1.5
GP_TARGET = 1.5  # a hit is told as +1.5, a miss as -1.5 (probit units)
GP_NOISE_SD = 1.0
#: With forgetting, an outcome's noise variance doubles every this many trials of age.
GP_FORGET_HALF_LIFE_TRIALS = 2.0
GP_CANDIDATES_1D = 201
GP_CANDIDATES = 256


class ProbitGP(BaselineLearner):
    """A Gaussian process on a probit surrogate of the hit probability.

    The latent f has the Fitness Gaussian's probit judgement (`prior_probit`) as its prior
    mean and an RBF kernel; each outcome is told as a noisy observation of f (+target for a
    hit, -target for a miss), the regression stand-in for a probit likelihood, so the posterior
    is exact and cheap. P(hit at x) = Φ(μ / √(1 + σ²)). ``acquisition`` "thompson" takes the
    argmax of one joint posterior draw on the candidates; "expected" the candidate with the
    highest expected success (greedy). ``forget_half_life_trials`` doubles an outcome's noise
    variance every that many trials of age (None: every outcome counts forever)."""

    def __init__(
        self,
        bounds: Sequence[tuple[float, float]],
        fitness: FitnessGaussian | None = None,
        seed: int | None = None,
        *,
        acquisition: str = "thompson",
        forget_half_life_trials: float | None = None,
        length_scale: float = GP_LENGTH_SCALE,
    ) -> None:
        super().__init__(bounds, fitness, seed)
        if acquisition not in ("thompson", "expected"):
            raise ValueError(f"acquisition must be 'thompson' or 'expected', not {acquisition!r}")
        if forget_half_life_trials is not None and not forget_half_life_trials > 0:
            raise ValueError("forget_half_life_trials must be > 0 or None")
        self.acquisition = acquisition
        self.forget_half_life_trials = forget_half_life_trials
        self.length_scale = float(length_scale)
        self.last_sampler = f"gp-{acquisition}"
        self._u: list[NDArray[np.float64]] = []
        self._y: list[float] = []
        d = len(self.bounds)
        self._grid_u = (
            np.linspace(0.0, 1.0, GP_CANDIDATES_1D)[:, None] if d == 1 else None
        )  # fmt: skip

    def _kernel(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        d2 = np.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=-1)
        return GP_SIGNAL_SD**2 * np.exp(-0.5 * d2 / self.length_scale**2)

    def _mean(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        return prior_probit(self.fitness, self.bounds[:, 0] + u * self.bounds_width)

    def tell(self, x: ArrayLike, success: bool, *, wearing: bool = False) -> None:
        super().tell(x, success, wearing=wearing)
        u = (np.asarray(x, dtype=float) - self.bounds[:, 0]) / self.bounds_width
        self._u.append(u)
        self._y.append(GP_TARGET if success else -GP_TARGET)

    def posterior(
        self, u: NDArray[np.float64], *, full_cov: bool = False
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior mean and variance (or covariance) of f at standardised points ``u``."""
        prior = self._mean(u)
        if not self._u:
            k = self._kernel(u, u) if full_cov else np.full(len(u), GP_SIGNAL_SD**2)
            return prior, k
        obs = np.array(self._u)
        n = len(obs)
        noise = np.full(n, GP_NOISE_SD**2)
        if self.forget_half_life_trials is not None:
            age = np.arange(n - 1, -1, -1, dtype=float)
            noise = noise * 2.0 ** (age / self.forget_half_life_trials)
        k_oo = self._kernel(obs, obs) + np.diag(noise)
        k_uo = self._kernel(u, obs)
        factor = cho_factor(k_oo, lower=True)
        resid = np.array(self._y) - self._mean(obs)
        mean = prior + k_uo @ cho_solve(factor, resid)
        v = cho_solve(factor, k_uo.T)
        if full_cov:
            return mean, self._kernel(u, u) - k_uo @ v
        return mean, np.maximum(GP_SIGNAL_SD**2 - np.sum(k_uo * v.T, axis=1), 1e-12)

    def hit_probability(self, x: ArrayLike) -> NDArray[np.float64]:
        """The model's P(hit) at points ``x`` (user units, shape (n, d))."""
        u = (np.atleast_2d(np.asarray(x, dtype=float)) - self.bounds[:, 0]) / self.bounds_width
        mean, var = self.posterior(u)
        return ndtr(mean / np.sqrt(1.0 + var))

    def _candidates(self) -> NDArray[np.float64]:
        if self._grid_u is not None:
            return self._grid_u
        d = len(self.bounds)
        pool = [self._rng.random((GP_CANDIDATES, d))]
        if self._u:  # near what was told: where the posterior has the most to say
            near = np.array(self._u)[self._rng.integers(0, len(self._u), GP_CANDIDATES // 4)]
            pool.append(np.clip(near + self._rng.normal(0.0, self.length_scale, near.shape), 0, 1))
        return np.concatenate(pool)

    def ask(self) -> NDArray[np.float64]:
        u = self._candidates()
        if self.acquisition == "expected":
            mean, var = self.posterior(u)
            score = mean / np.sqrt(1.0 + var)
            best = np.flatnonzero(score >= score.max() - 1e-12)
            pick = u[int(self._rng.choice(best))]
        else:
            mean, cov = self.posterior(u, full_cov=True)
            jitter = 1e-8 * GP_SIGNAL_SD**2
            lower = np.linalg.cholesky(cov + jitter * np.eye(len(u)))
            draw = mean + lower @ self._rng.standard_normal(len(u))
            pick = u[int(np.argmax(draw))]
        if self._grid_u is not None:  # a uniform place within the grid cell, not its centre
            pick = np.clip(pick + (self._rng.random(1) - 0.5) / (GP_CANDIDATES_1D - 1), 0, 1)
        return self.bounds[:, 0] + pick * self.bounds_width


def make_peer(
    name: Peer | str,
    bounds: Sequence[tuple[float, float]],
    fitness: FitnessGaussian | None,
    seed: int,
):
    """A fresh peer learner called ``name`` (one of `Peer`)."""
    peer = Peer(name)
    if peer is Peer.GRID_THOMPSON:
        return GridThompson(bounds, fitness, seed)
    acquisition = "expected" if peer in (Peer.GP_EXPECTED, Peer.GP_EXPECTED_FORGET) else "thompson"
    forget = peer in (Peer.GP_THOMPSON_FORGET, Peer.GP_EXPECTED_FORGET)
    return ProbitGP(
        bounds,
        fitness,
        seed,
        acquisition=acquisition,
        forget_half_life_trials=GP_FORGET_HALF_LIFE_TRIALS if forget else None,
    )
