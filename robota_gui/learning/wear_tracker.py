"""`WearTracker`: where the robot's success region sits along one parameter while it wears.

Section IV of "Learning from Failed Demonstrations in Unreliable Systems" explains why a
strategy that hit stops hitting: the worn motors launch the ball more slowly, so the region of
good strike delays moves, in one direction, and (as wear levels off) by less and less. A
MultiDonut sees only outcomes; this filter turns those outcomes into an estimate of how far the
region has moved, so the learner can keep its successes and holes in a frame that moves with it
(`MultiDonutOptions.track_wear`, docs/learning.md).

The model, all in standardised units (1 = the parameter's range):

* the region is an interval of half-width ``half_width`` centred at ``c``; a trial at ``x``
  hits with probability ``hit_rate · P(|x − c + e| ≤ half_width)``, ``e ~ N(0, edge_sd²)``;
* after each trial ``c`` moves by a step ``s ~ N(λ, (step_sd·λ)²)`` truncated at 0, in the
  drift direction; the rate ``λ`` then shrinks to ``r·λ`` (wear levelling off);
* ``λ`` (between 0 and ``max_step``) and ``r`` (one of ``decays``) are unknown: the filter holds
  a joint posterior over (r, λ, c) on a grid and updates it exactly after each outcome.

Deterministic, no randomness, a few hundred microseconds per trial.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr

#: Candidate decay factors of the drift rate per trial. 1.0 (a drift that never levels off)
#: is left out on purpose: wear is bounded, and with it every miss the noise causes reads as
#: "the region ran further away", so the estimate runs off (in prototype runs on the
#: simulated robot: 7.2 of 10 with it, 7.3-7.4 without).
DEFAULT_DECAYS = (0.5, 0.6, 0.7, 0.8, 0.9)


class _Estimates:
    """Where a tracker put the region at each told trial and where it expects it next."""

    _estimates: list[float]
    _next: float

    @property
    def n_told(self) -> int:
        return len(self._estimates)

    @property
    def centre(self) -> float:
        """Expected centre of the region at the next trial."""
        return self._next

    def centre_at(self, i: int) -> float:
        """Expected centre when told trial ``i`` ran, from the outcomes up to that trial."""
        return self._estimates[i]


class WearTracker(_Estimates):
    """Grid Bayes filter of a drifting success interval along one axis (standardised units)."""

    def __init__(
        self,
        centre: float,
        centre_sd: float,
        half_width: float,
        *,
        max_step: float,
        hit_rate: float = 0.8,
        edge_sd: float = 0.035,
        step_sd: float = 0.5,
        decays: Sequence[float] = DEFAULT_DECAYS,
        n_rates: int = 16,
        cell: float = 0.01,
        still_prior: float = 0.0,
    ) -> None:
        if not (max_step != 0.0 and abs(max_step) <= 1.0):
            raise ValueError("max_step must be non-zero and within [-1, 1]")
        if not (0.0 < hit_rate <= 1.0):
            raise ValueError("hit_rate must be in (0, 1]")
        if not 0.0 <= still_prior < 1.0:
            raise ValueError("still_prior must be in [0, 1)")
        if not (half_width > 0 and edge_sd > 0 and centre_sd > 0 and step_sd > 0):
            raise ValueError("half_width, edge_sd, centre_sd and step_sd must be > 0")
        self.direction = 1.0 if max_step > 0 else -1.0
        self.half_width = float(half_width)
        self.hit_rate = float(hit_rate)
        self.edge_sd = float(edge_sd)
        # The centre may leave the box (a region half outside it still has hits inside).
        reach = half_width + 4.0 * edge_sd
        self._c = np.arange(-reach, 1.0 + reach + cell / 2, cell)
        self._rates = np.linspace(0.0, abs(max_step), n_rates)
        self._decays = np.asarray(decays, dtype=float)
        prior_c = np.exp(-0.5 * ((self._c - centre) / centre_sd) ** 2)
        # Prior over the rate: ``still_prior`` on "the region does not move" (rate 0), the rest
        # spread evenly over the other rates.
        rate_prior = np.full(self._rates.size, (1.0 - still_prior) / max(self._rates.size - 1, 1))
        rate_prior[0] = still_prior
        post = np.ones((self._decays.size, 1, 1)) * rate_prior[None, :, None] * prior_c
        self._post = post / post.sum()
        # One step kernel per rate (truncated normal on [0, inf), in cells), applied by FFT;
        # mass pushed past the grid's end piles up in its last cell.
        kernels = []
        for lam in self._rates:
            sd = max(step_sd * lam, cell)
            k = np.arange(int(np.ceil((lam + 4.0 * sd) / cell)) + 1) * cell
            w = np.exp(-0.5 * ((k - lam) / sd) ** 2)
            kernels.append(w / w.sum())
        n = self._c.size
        self._n_fft = int(2 ** np.ceil(np.log2(n + max(k.size for k in kernels))))
        padded = np.zeros((self._rates.size, self._n_fft))
        for i, w in enumerate(kernels):
            padded[i, : w.size] = w
        self._kernel_fft = np.fft.rfft(padded, axis=1)
        # Where each rate goes after one decay (linear interpolation on the rate grid), as
        # one (rates x rates) matrix per decay factor.
        step = self._rates[1] - self._rates[0] if self._rates.size > 1 else 1.0
        self._decay_mats = np.zeros((self._decays.size, self._rates.size, self._rates.size))
        for j, r in enumerate(self._decays):
            pos = self._rates * r / step
            lo = np.minimum(np.floor(pos).astype(np.int64), self._rates.size - 1)
            frac = pos - lo
            hi = np.minimum(lo + 1, self._rates.size - 1)
            for i in range(self._rates.size):
                self._decay_mats[j, lo[i], i] += 1.0 - frac[i]
                self._decay_mats[j, hi[i], i] += frac[i]
        self._estimates: list[float] = []  # E[c_i | outcomes up to i], per told trial
        self._next = self._mean()
        self._table: NDArray[np.float64] | None = None
        self._q: NDArray[np.float64] | None = None  # likelihood of a hit, (x cell, centre cell)

    # ------------------------------------------------------------------ read-only
    def hit_probability(self, x: ArrayLike) -> NDArray[np.float64]:
        """Predicted hit probability of the next trial at each of ``x`` (standardised),
        interpolated from a table on the filter's cells (exact at cell centres)."""
        if self._table is None:
            if self._q is None:
                self._q = self._likelihood(self._c[:, None] - self._c[None, :])
            self._table = self._q @ self._post.sum(axis=(0, 1))
        return np.interp(np.asarray(x, dtype=float), self._c, self._table)

    # ------------------------------------------------------------------ updates
    def tell(self, x: float, success: bool) -> None:
        """One outcome at ``x`` along the axis; then one trial of wear."""
        lik = self._likelihood(np.asarray([x - self._c]))[0]
        if not success:
            lik = 1.0 - lik
        post = self._post * lik[None, None, :]
        total = post.sum()
        if not total > 0:  # impossible under the model: keep the prior's shape
            post, total = self._post, 1.0
        post = post / total
        self._estimates.append(self._mean_of(post))
        self._post = self._predict(post)
        self._next = self._mean()
        self._table = None

    def _likelihood(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        h, e = self.half_width, self.edge_sd
        return self.hit_rate * (ndtr((d + h) / e) - ndtr((d - h) / e))

    def _predict(self, post: NDArray[np.float64]) -> NDArray[np.float64]:
        n = self._c.size
        rows = post[..., ::-1] if self.direction < 0 else post
        f = np.fft.rfft(rows, n=self._n_fft, axis=-1) * self._kernel_fft[None, :, :]
        full = np.fft.irfft(f, n=self._n_fft, axis=-1)
        moved = np.maximum(full[..., :n], 0.0)
        moved[..., -1] += np.maximum(full[..., n:], 0.0).sum(axis=-1)
        if self.direction < 0:
            moved = moved[..., ::-1]
        decayed = np.matmul(self._decay_mats, moved)
        return decayed / decayed.sum()

    def _mean_of(self, post: NDArray[np.float64]) -> float:
        return float(np.sum(post.sum(axis=(0, 1)) * self._c))

    def _mean(self) -> float:
        return self._mean_of(self._post)


class WearMixture(_Estimates):
    """Bayesian model averaging over the direction of wear, for a robot nobody has told us
    about: one `WearTracker` for "the region moves to higher values", one for "to lower
    values" and one for "it stays", weighted by how well each predicted the outcomes so far.

    The same interface as `WearTracker`. The predicted hit probability is the weighted mixture
    of the three; the estimated centre is the most probable model's (a mean over "moved up"
    and "moved down" would lie where neither puts the region).
    """

    def __init__(
        self,
        centre: float,
        centre_sd: float,
        half_width: float,
        *,
        max_step: float,
        still_weight: float = 1.0 / 3.0,
        **options: Any,
    ) -> None:
        if not 0.0 < still_weight < 1.0:
            raise ValueError("still_weight must be in (0, 1)")
        step = abs(max_step)
        common: dict[str, Any] = dict(options, still_prior=0.0)
        self._models = (
            WearTracker(centre, centre_sd, half_width, max_step=step, **common),
            WearTracker(centre, centre_sd, half_width, max_step=-step, **common),
            # "It stays": steps of at most a tenth of a cell, i.e. none.
            WearTracker(centre, centre_sd, half_width, max_step=1e-3, **common),
        )
        moving = 0.5 * (1.0 - still_weight)
        self._log_w = np.log(np.array([moving, moving, still_weight]))
        self._estimates: list[float] = []
        self._next = centre

    @property
    def weights(self) -> NDArray[np.float64]:
        """Posterior probabilities of (up, down, still)."""
        w = np.exp(self._log_w - self._log_w.max())
        return w / w.sum()

    def hit_probability(self, x: ArrayLike) -> NDArray[np.float64]:
        w = self.weights
        parts = [wk * m.hit_probability(x) for wk, m in zip(w, self._models, strict=True)]
        return np.sum(parts, axis=0)

    def tell(self, x: float, success: bool) -> None:
        for k, m in enumerate(self._models):
            p = float(np.clip(m.hit_probability(np.array([x]))[0], 1e-9, 1.0 - 1e-9))
            self._log_w[k] += math.log(p if success else 1.0 - p)
        # Each model's estimate of where the region was at this trial, from its own filter.
        for m in self._models:
            m.tell(x, success)
        best = int(np.argmax(self._log_w))
        self._estimates.append(self._models[best].centre_at(self.n_told))
        self._next = self._models[best].centre
