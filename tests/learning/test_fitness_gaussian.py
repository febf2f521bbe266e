"""FitnessGaussian: the fitness formula, the threshold region, fitting and input errors."""

from __future__ import annotations

import numpy as np
import pytest

from robota_gui.learning import DEFAULT_THRESHOLD, FitnessGaussian, table1_fitness


def test_fitness_is_gaussian_kernel_of_mahalanobis_distance():
    cov = np.array([[4.0, 1.0], [1.0, 2.0]])
    fg = FitnessGaussian([1.0, -2.0], cov)
    pts = np.array([[1.0, -2.0], [3.0, 0.0], [-1.0, 5.0]])
    diff = pts - [1.0, -2.0]
    q = np.einsum("ij,jk,ik->i", diff, np.linalg.inv(cov), diff)
    np.testing.assert_allclose(fg.fitness(pts), np.exp(-0.5 * q), rtol=1e-12)
    assert fg.fitness(pts)[0] == pytest.approx(1.0)


def test_is_success_is_the_threshold_region():
    fg = table1_fitness(2)
    sd = fg.sd
    inside = fg.mean + 0.99 * np.array([sd[0], 0.0])
    outside = fg.mean + 1.01 * np.array([0.0, sd[1]])
    assert fg.is_success(np.array([inside, outside])).tolist() == [True, False]
    assert fg.threshold == pytest.approx(np.exp(-0.5))
    assert pytest.approx(np.exp(-0.5)) == DEFAULT_THRESHOLD


def test_table1_oracle_uses_sds():
    fg = table1_fitness(2)
    np.testing.assert_allclose(fg.mean, [298.04, 0.91])
    np.testing.assert_allclose(fg.sd, [325.43, 0.08])
    fg1 = table1_fitness(1)
    assert fg1.dim == 1
    assert fg1.is_success(np.array([[298.04], [2000.0]])).tolist() == [True, False]


def test_fit_recovers_mean_and_cov(rng):
    true_cov = np.array([[9.0, 1.5], [1.5, 1.0]])
    pts = rng.multivariate_normal([5.0, 1.0], true_cov, size=4000)
    fg = FitnessGaussian.fit(pts)
    np.testing.assert_allclose(fg.mean, [5.0, 1.0], atol=0.15)
    np.testing.assert_allclose(fg.cov, true_cov, rtol=0.1, atol=0.1)
    assert fg.threshold == DEFAULT_THRESHOLD


def test_fit_with_failures_picks_separating_threshold(rng):
    succ = rng.normal(0.0, 1.0, size=(200, 1))
    fail = np.concatenate([rng.uniform(2.5, 6, size=(100, 1)), rng.uniform(-6, -2.5, (100, 1))])
    fg = FitnessGaussian.fit(succ, fail)
    predicted = fg.is_success(np.concatenate([succ, fail]))
    truth = np.r_[np.ones(200, bool), np.zeros(200, bool)]
    assert np.mean(predicted == truth) > 0.97
    assert fg.threshold != DEFAULT_THRESHOLD


def test_fit_singular_needs_min_sd():
    with pytest.raises(ValueError, match="min_sd"):
        FitnessGaussian.fit([[1.0, 2.0]])
    fg = FitnessGaussian.fit([[1.0, 2.0]], min_sd=[0.5, 0.1])
    np.testing.assert_allclose(fg.sd, [0.5, 0.1])


@pytest.mark.parametrize(
    ("mean", "cov", "message"),
    [
        ([0.0, 0.0], [[1.0, 0.0], [0.0, 0.0]], "positive definite"),
        ([0.0, 0.0], [[1.0]], "shape"),
        ([np.nan], [[1.0]], "finite"),
    ],
)
def test_bad_parameters_raise_in_words(mean, cov, message):
    with pytest.raises(ValueError, match=message):
        FitnessGaussian(mean, cov)


def test_bad_points_shape_raises_in_words():
    with pytest.raises(ValueError, match="shape"):
        table1_fitness(2).fitness(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="SD"):
        FitnessGaussian.from_mean_sd([0.0], [0.0])
