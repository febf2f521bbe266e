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

#: Upper bound on (points × components) evaluated in one numpy call, to bound memory (~16 MB).
_CHUNK_ELEMENTS = 1 << 21
#: Hole blocks: (points × holes) per call kept cache-sized (2 MB), at most 256 points so the
#: distances go through the small (single-threaded) BLAS products.
_HOLE_BLOCK_ELEMENTS = 1 << 18
_HOLE_BLOCK_ROWS = 256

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


def hole_coefficients(
    centres: NDArray[np.float64], sds: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Precomputed (a, c·a, Σ c²a) with a = 1/s², so q = (u²)aᵀ − 2u(c·a)ᵀ + Σc²a is two BLAS
    products instead of an (n, K, d) temporary."""
    a = 1.0 / (sds * sds)
    ca = centres * a
    return a, ca, np.einsum("kj,kj->k", centres, ca)


def _hole_q(u: NDArray[np.float64], coeffs: tuple) -> NDArray[np.float64]:
    a, ca, cc = coeffs
    if u.shape[0] > 256:
        # Large blocks: plain per-axis passes. OpenBLAS goes multi-threaded on big products,
        # which for d <= 4 is slower than this on a busy 2-core machine.
        centres = ca / a
        q = np.zeros((u.shape[0], a.shape[0]))
        for j in range(u.shape[1]):
            t = u[:, j, None] - centres[None, :, j]
            t *= t
            t *= a[None, :, j]
            q += t
        return q
    q = (u * u) @ a.T
    q -= 2.0 * (u @ ca.T)
    q += cc[None, :]
    # The expansion can go a rounding error below zero at a hole's centre.
    np.maximum(q, 0.0, out=q)
    return q


def log_holes(
    u: NDArray[np.float64],
    centres: NDArray[np.float64],
    sds: NDArray[np.float64],
    heights: NDArray[np.float64],
    coeffs: tuple | None = None,
) -> NDArray[np.float64]:
    """Σ_k log1p(-h_k exp(-½ Σ_j ((u_j - c_kj)/s_kj)²)) for (n, d) points; (n,)."""
    n = u.shape[0]
    k = centres.shape[0]
    out = np.zeros(n)
    if k == 0 or n == 0:
        return out
    if coeffs is None:
        coeffs = hole_coefficients(centres, sds)
    step = max(1, min(_HOLE_BLOCK_ROWS, _HOLE_BLOCK_ELEMENTS // k))
    for a in range(0, n, step):
        q = _hole_q(u[a : a + step], coeffs)
        q *= -0.5
        np.exp(q, out=q)
        q *= -heights[None, :]
        np.log1p(q, out=q)
        out[a : a + step] = q.sum(axis=1)
    return out


def hole_factor(
    u: NDArray[np.float64], heights: NDArray[np.float64], coeffs: tuple
) -> NDArray[np.float64]:
    """Π_k (1 − h_k e_k) in linear space, for rejection tests only: a product that
    underflows to 0 means an acceptance probability below 1e-308, i.e. a rejection. The
    distances are float64; exp and the factors are float32 (relative error ~1e-6)."""
    n = u.shape[0]
    if heights.size == 0:
        return np.ones(n)
    out = np.empty(n)
    h32 = heights.astype(np.float32)
    step = max(1, min(_HOLE_BLOCK_ROWS, _HOLE_BLOCK_ELEMENTS // heights.size))
    for a in range(0, n, step):
        q = _hole_q(u[a : a + step], coeffs).astype(np.float32)
        q *= np.float32(-0.5)
        np.exp(q, out=q)
        q *= h32[None, :]
        np.subtract(np.float32(1.0), q, out=q)
        out[a : a + step] = np.prod(q, axis=1, dtype=np.float64)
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
