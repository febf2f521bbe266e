"""`ask()` draws follow the MultiDonut density: chi-square goodness of fit against the density
integrated on a fine grid, in the rejection regime and in the fallback regime (1-D and 2-D),
plus a marginal check of the 3-D importance-resampling fallback."""

from __future__ import annotations

import numpy as np
from scipy.stats import chisquare

from robota_gui.learning import FitnessGaussian, MultiDonut, MultiDonutOptions, table1_fitness
from robota_gui.learning.oracles import TABLE1_BOUNDS_1D, TABLE1_BOUNDS_2D


def bin_probabilities(md: MultiDonut, fine: int, coarse: int) -> np.ndarray:
    """Probability of each of coarse^d equal boxes, by the midpoint rule on fine^d cells."""
    lo, hi = md.bounds.T
    axes = [lo[j] + (np.arange(fine) + 0.5) / fine * (hi[j] - lo[j]) for j in range(md.dim)]
    mesh = np.meshgrid(*axes, indexing="ij")
    pts = np.column_stack([m.ravel() for m in mesh])
    logp = md.log_density(pts)
    p = np.exp(logp - logp.max()).reshape((fine,) * md.dim)
    r = fine // coarse
    p = p.reshape(sum(((coarse, r) for _ in range(md.dim)), ())).sum(
        axis=tuple(range(1, 2 * md.dim, 2))
    )
    return p / p.sum()


def chi2_pvalue(md: MultiDonut, samples: np.ndarray, probs: np.ndarray) -> float:
    lo, hi = md.bounds.T
    coarse = probs.shape[0]
    idx = np.minimum(((samples - lo) / (hi - lo) * coarse).astype(int), coarse - 1)
    counts = np.zeros(probs.shape)
    np.add.at(counts, tuple(idx.T), 1)
    expected = probs.ravel() * samples.shape[0]
    counts = counts.ravel()
    big = expected >= 5
    # Cells expecting fewer than 5 draws are pooled, as the chi-square test requires.
    obs = np.r_[counts[big], counts[~big].sum()]
    exp = np.r_[expected[big], expected[~big].sum()]
    if exp[-1] < 5:
        obs[-2] += obs[-1]
        exp[-2] += exp[-1]
        obs, exp = obs[:-1], exp[:-1]
    return float(chisquare(obs, exp * obs.sum() / exp.sum()).pvalue)


def draw(md: MultiDonut, n: int) -> tuple[np.ndarray, dict[str, int]]:
    xs, used = [], {}
    for _ in range(n):
        xs.append(md.ask())
        used[md.last_sampler] = used.get(md.last_sampler, 0) + 1
    return np.array(xs), used


def holes_only_off(md: MultiDonut) -> MultiDonut:
    """The same positive part without holes (to show the test can tell them apart)."""
    succ = md.told_successes
    keep = md.told_points[succ]
    return MultiDonut.replay(keep, succ[succ], md.bounds, md.fitness, seed=0)


def test_1d_rejection_regime_fits():
    fg = table1_fitness(1)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=11)
    for x in (1200.0, 1600.0, 700.0, 900.0):
        md.tell([x], False)
    md.tell([250.0], True)
    md.tell([450.0], True)
    md.tell([340.0], False)  # an adaptation hole between the successes
    samples, used = draw(md, 3000)
    assert used.get("rejection", 0) == 3000
    probs = bin_probabilities(md, 4000, 40)
    assert chi2_pvalue(md, samples, probs) > 1e-3


def test_1d_fallback_regime_fits_and_the_test_has_power():
    fg = table1_fitness(1)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=12)
    md.tell([300.0], True)
    rng = np.random.default_rng(0)
    for x in rng.normal(300.0, 60.0, size=60):
        md.tell([float(np.clip(x, 0, 2000))], False)
    samples, used = draw(md, 3000)
    assert used.get("grid", 0) > 2500
    probs = bin_probabilities(md, 4000, 40)
    assert chi2_pvalue(md, samples, probs) > 1e-3
    wrong = bin_probabilities(holes_only_off(md), 4000, 40)
    assert chi2_pvalue(md, samples, wrong) < 1e-6


def test_2d_rejection_regime_fits():
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=13)
    for x in ([1500.0, 0.3], [900.0, 0.7], [600.0, 0.95], [200.0, 0.6]):
        md.tell(x, False)
    md.tell([300.0, 0.9], True)
    md.tell([500.0, 0.85], True)
    samples, used = draw(md, 4000)
    assert used.get("rejection", 0) == 4000
    probs = bin_probabilities(md, 400, 20)
    assert chi2_pvalue(md, samples, probs) > 1e-3


def test_2d_fallback_regime_fits_and_the_test_has_power():
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=14)
    for s in ([300.0, 0.9], [420.0, 0.88]):
        md.tell(s, True)
    rng = np.random.default_rng(1)
    for x in rng.normal([360.0, 0.89], [80.0, 0.03], size=(80, 2)):
        md.tell(np.clip(x, [0, 0], [2000, 1]), False)
    samples, used = draw(md, 4000)
    assert used.get("grid", 0) > 3000
    probs = bin_probabilities(md, 400, 20)
    assert chi2_pvalue(md, samples, probs) > 1e-3
    wrong = bin_probabilities(holes_only_off(md), 400, 20)
    assert chi2_pvalue(md, samples, wrong) < 1e-6


def test_3d_resampling_fallback_matches_the_marginals():
    fg = FitnessGaussian.from_mean_sd([0.5, 0.5, 0.5], [0.1, 0.1, 0.1])
    # A small rejection budget makes the collapse (and so the fallback) happen sooner.
    opts = MultiDonutOptions(
        rejection_max_proposals=16, collapsed_probe_proposals=4, resample_draws=1024
    )
    md = MultiDonut(bounds=[(0.0, 1.0)] * 3, fitness=fg, seed=15, options=opts)
    md.tell([0.5, 0.5, 0.5], True)
    md.tell([0.55, 0.45, 0.5], True)
    rng = np.random.default_rng(2)
    for x in rng.normal(0.5, 0.06, size=(150, 3)):
        md.tell(np.clip(x, 0, 1), False)
    samples, used = draw(md, 400)
    assert used.get("resample", 0) > 100
    probs = bin_probabilities(md, 48, 6)
    for axis in range(3):
        marginal = probs.sum(axis=tuple(j for j in range(3) if j != axis))
        counts = np.bincount(np.minimum((samples[:, axis] * 6).astype(int), 5), minlength=6)
        keep = marginal * 400 >= 5
        obs = np.r_[counts[keep], counts[~keep].sum()]
        exp = np.r_[marginal[keep], marginal[~keep].sum()] * 400
        if exp[-1] < 5:
            obs, exp = obs[:-1], exp[:-1]
        assert chisquare(obs, exp * obs.sum() / exp.sum()).pvalue > 1e-3
