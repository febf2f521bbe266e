"""A stronger peer for a wearing robot (issue 28): a time-varying GP on the peers' probit
surrogate, as in dynamic Bayesian optimisation (Bogunovic, Scarlett and Cevher 2016,
"Time-varying Gaussian process bandit optimization"). The kernel is the peers' RBF in the
parameters times ``(1 - ε) ** (|Δt| / 2)`` in time, where ``t`` counts the robot's launches, so
an outcome told k launches ago is correlated with the robot now by ``(1 - ε) ** (k / 2)``. The
forgetting rate ``ε`` is not a constant: after every robot outcome it is fitted again by the
surrogate's marginal likelihood over a grid of rates, so a robot that does not wear keeps its
evidence and one that moved forgets at the pace its misses say.

Beside the peers of `peers.py` with and without forgetting, on the same seeds, by the wear family
harness (`wear_family_sweep.py`). Not in `peers.Peer`: that enum and `make_peer` live in a file
this one does not edit; `make_tvgp_peer` is the registration.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve

from robota_gui.experiments.peers import (
    GP_NOISE_SD,
    GP_SIGNAL_SD,
    ProbitGP,
)
from robota_gui.learning import FitnessGaussian


class TvgpPeer(StrEnum):
    """The time-varying GP peers, in the order tables list them."""

    TVGP_EXPECTED = "tvgp-expected"
    TVGP_THOMPSON = "tvgp-thompson"


#: Forgetting rates ε the marginal likelihood chooses from (0: a robot that does not change).
#: The peers' fixed forgetting (noise doubling every 2 trials) is about ε = 0.3 per launch.
TVGP_RATES = (0.0, 0.01, 0.03, 0.07, 0.15, 0.3, 0.5, 0.7, 0.9)


class TimeVaryingGP(ProbitGP):
    """`ProbitGP` whose kernel decays with the number of robot launches between two outcomes,
    at the rate ``ε`` of `TVGP_RATES` with the highest marginal likelihood (`rate`)."""

    def __init__(
        self,
        bounds: Sequence[tuple[float, float]],
        fitness: FitnessGaussian | None = None,
        seed: int | None = None,
        *,
        acquisition: str = "expected",
        rates: Sequence[float] = TVGP_RATES,
    ) -> None:
        super().__init__(bounds, fitness, seed, acquisition=acquisition)
        if not rates or not all(0.0 <= r < 1.0 for r in rates):
            raise ValueError("rates must be a non-empty sequence of numbers in [0, 1)")
        self.rates = tuple(float(r) for r in rates)
        self.last_sampler = f"tvgp-{acquisition}"
        self.rate = 0.0  # the fitted ε
        self._t: list[int] = []  # robot launches before each outcome
        self._clock = 0  # robot launches so far: the time of the next trial
        self._fitted_at = -1  # the number of outcomes `rate` was fitted on

    def tell(self, x: ArrayLike, success: bool, *, wearing: bool = False) -> None:
        super().tell(x, success, wearing=wearing)
        self._t.append(self._clock)
        if wearing:  # a robot outcome: the robot launched once more
            self._clock += 1

    def _decay(self, dt: NDArray[np.float64], rate: float) -> NDArray[np.float64]:
        return (1.0 - rate) ** (0.5 * np.abs(dt))

    def _obs_cov(self, obs: NDArray[np.float64], rate: float) -> NDArray[np.float64]:
        t = np.array(self._t, dtype=float)
        k = self._kernel(obs, obs) * self._decay(t[:, None] - t[None, :], rate)
        return k + GP_NOISE_SD**2 * np.eye(len(obs))

    def fit_rate(self) -> float:
        """ε of `rates` with the highest log marginal likelihood of the outcomes so far (the
        surrogate's Gaussian one); 0 while every outcome has the same time (no launch yet)."""
        n = len(self._u)
        if n == self._fitted_at:
            return self.rate
        self._fitted_at = n
        if n == 0 or min(self._t) == max(self._t):
            self.rate = 0.0
            return self.rate
        obs = np.array(self._u)
        resid = np.array(self._y) - self._mean(obs)
        best, best_ll = 0.0, -np.inf
        for rate in self.rates:
            lower, _ = cho_factor(self._obs_cov(obs, rate), lower=True)
            alpha = cho_solve((lower, True), resid)
            ll = -0.5 * float(resid @ alpha) - float(np.sum(np.log(np.diag(lower))))
            if ll > best_ll + 1e-9:  # ties keep the smaller rate: forget only if it pays
                best, best_ll = rate, ll
        self.rate = best
        return best

    def posterior(
        self, u: NDArray[np.float64], *, full_cov: bool = False
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior mean and variance (or covariance) of f at standardised points ``u`` for
        the next trial (time = launches so far), at the fitted rate."""
        if not self._u:
            return super().posterior(u, full_cov=full_cov)
        rate = self.fit_rate()
        obs = np.array(self._u)
        t = np.array(self._t, dtype=float)
        factor = cho_factor(self._obs_cov(obs, rate), lower=True)
        k_uo = self._kernel(u, obs) * self._decay(self._clock - t, rate)[None, :]
        resid = np.array(self._y) - self._mean(obs)
        mean = self._mean(u) + k_uo @ cho_solve(factor, resid)
        v = cho_solve(factor, k_uo.T)
        if full_cov:
            return mean, self._kernel(u, u) - k_uo @ v
        return mean, np.maximum(GP_SIGNAL_SD**2 - np.sum(k_uo * v.T, axis=1), 1e-12)


def make_tvgp_peer(
    name: TvgpPeer | str,
    bounds: Sequence[tuple[float, float]],
    fitness: FitnessGaussian | None,
    seed: int,
) -> TimeVaryingGP:
    """A fresh time-varying GP peer called ``name`` (one of `TvgpPeer`), as `peers.make_peer`."""
    peer = TvgpPeer(name)
    acquisition = "expected" if peer is TvgpPeer.TVGP_EXPECTED else "thompson"
    return TimeVaryingGP(bounds, fitness, seed, acquisition=acquisition)
