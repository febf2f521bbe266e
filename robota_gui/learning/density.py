"""Vectorised pieces of the MultiDonut log-density, in standardised (unit-box) coordinates.

Pure functions on arrays; `MultiDonut` and `DensityGrid` hold the state.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

#: A hole's factor is treated as exactly 1 where ``h·exp(-q/2)`` is below this: the log term is
#: then below 1e-9 in magnitude, far under anything a heatmap or a sampler can see.
HOLE_TOLERANCE = 1e-9

#: Upper bound on (points × holes) evaluated in one numpy call, to bound memory (~32 MB).
_CHUNK_ELEMENTS = 1 << 21

_LOG_2PI = float(np.log(2.0 * np.pi))


def hole_reach_sd(heights: NDArray[np.float64]) -> NDArray[np.float64]:
    """Radius, in the hole's own SDs, beyond which its log term is below `HOLE_TOLERANCE`."""
    h = np.maximum(np.asarray(heights, dtype=float), HOLE_TOLERANCE)
    return np.sqrt(2.0 * np.log(h / HOLE_TOLERANCE))


def log_positive(
    u: NDArray[np.float64],
    weights: NDArray[np.float64],
    means: NDArray[np.float64],
    chol: NDArray[np.float64],
) -> NDArray[np.float64]:
    """log Σ_c w_c N(u | m_c, S) with a shared covariance S = chol cholᵀ; (n,) from (n, d)."""
    n = u.shape[0]
    d = u.shape[1]
    chol_inv = np.linalg.inv(chol)
    log_det = 2.0 * float(np.sum(np.log(np.diag(chol))))
    log_w = np.log(weights / weights.sum())
    const = -0.5 * (d * _LOG_2PI + log_det)
    # Whiten once: Mahalanobis distances become Euclidean ones.
    zu = u @ chol_inv.T
    zm = means @ chol_inv.T
    out = np.empty(n)
    step = max(1, _CHUNK_ELEMENTS // max(1, means.shape[0]))
    for a in range(0, n, step):
        zb = zu[a : a + step]
        sq = (
            np.einsum("ij,ij->i", zb, zb)[:, None]
            + np.einsum("ij,ij->i", zm, zm)[None, :]
            - 2.0 * zb @ zm.T
        )
        np.maximum(sq, 0.0, out=sq)
        out[a : a + step] = logsumexp(log_w[None, :] - 0.5 * sq, axis=1)
    return out + const


def log_holes(
    u: NDArray[np.float64],
    centres: NDArray[np.float64],
    sds: NDArray[np.float64],
    heights: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Σ_k log1p(-h_k exp(-½ Σ_j ((u_j - c_kj)/s_kj)²)) for (n, d) points; (n,)."""
    n = u.shape[0]
    k = centres.shape[0]
    out = np.zeros(n)
    if k == 0 or n == 0:
        return out
    inv_sd = 1.0 / sds
    step = max(1, _CHUNK_ELEMENTS // (k * u.shape[1]))
    for a in range(0, n, step):
        diff = (u[a : a + step, None, :] - centres[None, :, :]) * inv_sd[None, :, :]
        q = np.einsum("nkj,nkj->nk", diff, diff)
        out[a : a + step] = np.log1p(-heights[None, :] * np.exp(-0.5 * q)).sum(axis=1)
    return out


def positive_sample(
    rng: np.random.Generator,
    n: int,
    weights: NDArray[np.float64],
    means: NDArray[np.float64],
    chol: NDArray[np.float64],
) -> NDArray[np.float64]:
    """n draws from the (untruncated) positive mixture."""
    comp = rng.choice(means.shape[0], size=n, p=weights / weights.sum())
    z = rng.standard_normal((n, means.shape[1]))
    return means[comp] + z @ chol.T
