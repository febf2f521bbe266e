"""The Fitness Gaussian of the paper (section II.F): a Gaussian over successful trials whose
Mahalanobis distance to its mean gives a fitness in (0, 1] and, with a threshold, a binary success.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Default success radius, in Mahalanobis units (standard deviations) around the mean. With
#: Table I's success mean and SD over ΔT ∈ [0, 2000] ms, v ∈ [0, 1] this region covers about
#: 4 % of the box, so uniform random search needs about 250 trials for 10 successes, the figure
#: the issue quotes. The paper does not give its threshold.
DEFAULT_RADIUS_SD = 1.0


def radius_to_threshold(radius_sd: float) -> float:
    """Fitness threshold equivalent to a success radius in standard deviations."""
    return float(np.exp(-0.5 * radius_sd**2))


DEFAULT_THRESHOLD = radius_to_threshold(DEFAULT_RADIUS_SD)


def _as_points(points: ArrayLike, dim: int, name: str = "points") -> NDArray[np.float64]:
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 0 and dim == 1:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(-1, 1) if dim == 1 else arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(
            f"{name} must have shape (n, {dim}) for a {dim}-D model, got shape {arr.shape}"
        )
    return arr


class FitnessGaussian:
    """Gaussian fitness model over trial parameters, in the user's units.

    ``fitness(x) = exp(-½ (x-μ)ᵀ Σ⁻¹ (x-μ))``: 1 at the mean, falling with the Mahalanobis
    distance (which is the paper's Euclidean distance once each axis is scaled by its SD).
    ``is_success(x)`` is ``fitness(x) >= threshold``.
    """

    def __init__(
        self, mean: ArrayLike, cov: ArrayLike, threshold: float = DEFAULT_THRESHOLD
    ) -> None:
        mean_arr = np.atleast_1d(np.asarray(mean, dtype=float))
        if mean_arr.ndim != 1 or mean_arr.size == 0:
            raise ValueError(f"mean must be a non-empty vector, got shape {mean_arr.shape}")
        dim = mean_arr.size
        cov_arr = np.asarray(cov, dtype=float)
        if cov_arr.ndim == 0:
            cov_arr = cov_arr.reshape(1, 1)
        if cov_arr.shape != (dim, dim):
            raise ValueError(f"cov must have shape ({dim}, {dim}), got {cov_arr.shape}")
        if not (np.all(np.isfinite(mean_arr)) and np.all(np.isfinite(cov_arr))):
            raise ValueError("mean and cov must be finite")
        cov_arr = 0.5 * (cov_arr + cov_arr.T)
        try:
            chol = np.linalg.cholesky(cov_arr)
        except np.linalg.LinAlgError:
            raise ValueError(
                "cov must be positive definite (every SD > 0); give min_sd to fit() "
                "or use from_mean_sd()"
            ) from None
        if not 0.0 < threshold <= 1.0:
            raise ValueError(f"threshold must be in (0, 1], got {threshold}")
        self._mean = mean_arr
        self._cov = cov_arr
        self._chol_inv = np.linalg.inv(chol)
        self._threshold = float(threshold)

    @classmethod
    def from_mean_sd(
        cls, mean: ArrayLike, sd: ArrayLike, threshold: float = DEFAULT_THRESHOLD
    ) -> FitnessGaussian:
        """Axis-aligned Gaussian from a mean and per-axis standard deviations (Table I style)."""
        sd_arr = np.atleast_1d(np.asarray(sd, dtype=float))
        if np.any(~np.isfinite(sd_arr)) or np.any(sd_arr <= 0):
            raise ValueError(f"every SD must be a positive number, got {sd_arr.tolist()}")
        return cls(mean, np.diag(sd_arr**2), threshold=threshold)

    @classmethod
    def fit(
        cls,
        successes: ArrayLike,
        failures: ArrayLike | None = None,
        threshold: float | None = None,
        min_sd: float | Sequence[float] | None = None,
    ) -> FitnessGaussian:
        """Fit mean and covariance to successful trials, shape (n, d).

        threshold: given explicitly, or (with ``failures``) the fitness that best separates
        the recorded successes from the failures (highest accuracy, ties to the middle of the
        widest gap), otherwise ``DEFAULT_THRESHOLD`` (1 SD radius).
        min_sd: per-axis SD floor, needed when there are fewer than d + 1 distinct successes.
        """
        succ = np.asarray(successes, dtype=float)
        if succ.ndim == 1:
            succ = succ.reshape(-1, 1)
        if succ.ndim != 2 or succ.shape[0] == 0:
            raise ValueError("successes must be a non-empty (n, d) array")
        if not np.all(np.isfinite(succ)):
            raise ValueError("successes contain NaN or infinite values")
        dim = succ.shape[1]
        mean = succ.mean(axis=0)
        if succ.shape[0] > 1:
            cov = np.atleast_2d(np.cov(succ, rowvar=False))
        else:
            cov = np.zeros((dim, dim))
        if min_sd is not None:
            floor = np.broadcast_to(np.asarray(min_sd, dtype=float), (dim,))
            sd = np.sqrt(np.diag(cov))
            raise_to = np.maximum(sd, floor)
            # Raise the diagonal only; keeps the correlation of well-sampled axes.
            cov = cov + np.diag(raise_to**2 - sd**2)
        if np.linalg.matrix_rank(cov) < dim or np.min(np.linalg.eigvalsh(cov)) <= 0:
            raise ValueError(
                f"cannot fit a {dim}-D Fitness Gaussian to {succ.shape[0]} success(es): the "
                "covariance is singular; give min_sd (per-axis SD floor, user units)"
            )
        model = cls(mean, cov)
        if threshold is None and failures is not None:
            fail = _as_points(failures, dim, "failures")
            if fail.shape[0]:
                threshold = model.best_threshold(succ, fail)
        return cls(mean, cov, threshold=DEFAULT_THRESHOLD if threshold is None else threshold)

    def best_threshold(self, successes: ArrayLike, failures: ArrayLike) -> float:
        """Threshold on fitness that classifies the given trials with the fewest errors."""
        f_s = self.fitness(successes)
        f_f = self.fitness(failures)
        values = np.concatenate([f_s, f_f])
        labels = np.concatenate([np.ones(f_s.size, bool), np.zeros(f_f.size, bool)])
        order = np.argsort(values)
        v, lab = values[order], labels[order]
        # Threshold between v[i-1] and v[i]: successes at or above i are correct, failures below.
        n = v.size
        correct_fail_below = np.concatenate([[0], np.cumsum(~lab)])
        correct_succ_above = np.concatenate([np.cumsum(lab[::-1])[::-1], [0]])
        score = correct_fail_below + correct_succ_above
        best = np.flatnonzero(score == score.max())
        lo = np.concatenate([[0.0], v])
        hi = np.concatenate([v, [1.0]])
        gaps = hi[best] - lo[best]
        i = best[np.argmax(gaps)]
        thr = 0.5 * (lo[i] + hi[i]) if i < n else 0.5 * (v[-1] + 1.0)
        return float(min(max(thr, 1e-300), 1.0))

    @property
    def mean(self) -> NDArray[np.float64]:
        return self._mean.copy()

    @property
    def cov(self) -> NDArray[np.float64]:
        return self._cov.copy()

    @property
    def sd(self) -> NDArray[np.float64]:
        return np.sqrt(np.diag(self._cov))

    @property
    def dim(self) -> int:
        return int(self._mean.size)

    @property
    def threshold(self) -> float:
        return self._threshold

    @property
    def radius_sd(self) -> float:
        """Success radius in Mahalanobis units equivalent to the threshold."""
        return float(np.sqrt(-2.0 * np.log(self._threshold)))

    def with_threshold(self, threshold: float) -> FitnessGaussian:
        return FitnessGaussian(self._mean, self._cov, threshold=threshold)

    def mahalanobis(self, points: ArrayLike) -> NDArray[np.float64]:
        """(n,) Mahalanobis distances to the mean."""
        x = _as_points(points, self.dim)
        z = (x - self._mean) @ self._chol_inv.T
        return np.sqrt(np.einsum("ij,ij->i", z, z))

    def fitness(self, points: ArrayLike) -> NDArray[np.float64]:
        """(n,) fitness in (0, 1] (it may underflow to 0 very far away), 1 at the mean."""
        return np.exp(-0.5 * self.mahalanobis(points) ** 2)

    def is_success(self, points: ArrayLike) -> NDArray[np.bool_]:
        """(n,) True inside the threshold region (an ellipse in 2-D, an interval in 1-D)."""
        return self.mahalanobis(points) <= self.radius_sd * (1.0 + 1e-12)

    def __repr__(self) -> str:
        return (
            f"FitnessGaussian(mean={self._mean.tolist()}, sd={self.sd.tolist()}, "
            f"threshold={self._threshold:.4g})"
        )
