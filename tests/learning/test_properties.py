"""Property tests (hypothesis) over random bounds, holes and dimensions 1-4."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robota_gui.learning import FitnessGaussian, MultiDonut, MultiDonutOptions


@st.composite
def learners(draw):
    dims = draw(st.integers(1, 4))
    lows = draw(st.lists(st.floats(-1e4, 1e4), min_size=dims, max_size=dims))
    widths = draw(st.lists(st.floats(1e-3, 1e4), min_size=dims, max_size=dims))
    lo = np.array(lows)
    hi = lo + np.array(widths)
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    use_fitness = draw(st.booleans())
    fg = None
    if use_fitness:
        mean = lo + rng.random(dims) * (hi - lo)
        fg = FitnessGaussian.from_mean_sd(mean, (hi - lo) * (0.02 + 0.3 * rng.random(dims)))
    forget = draw(st.sampled_from([None, 3.0]))
    md = MultiDonut(
        bounds=list(zip(lo, hi, strict=True)),
        fitness=fg,
        seed=seed,
        options=MultiDonutOptions(forget_half_life_trials=forget, resample_draws=256),
    )
    n = draw(st.integers(0, 60))
    p_success = draw(st.floats(0.0, 1.0))
    # Points slightly beyond the bounds too: demonstrations need not respect them.
    pts = lo - 0.1 * (hi - lo) + rng.random((n, dims)) * 1.2 * (hi - lo)
    for p in pts:
        md.tell(p, bool(rng.random() < p_success))
    return md


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(learners())
def test_asks_are_inside_bounds_and_density_is_sound(md):
    lo, hi = md.bounds.T
    for _ in range(3):
        x = md.ask()
        assert x.shape == (md.dim,)
        assert np.all(x >= lo) and np.all(x <= hi)
        assert np.isfinite(md.log_density(x[None, :])[0])
    rng = np.random.default_rng(0)
    pts = lo + rng.random((50, md.dim)) * (hi - lo)
    vals = md.log_density(pts)
    assert not np.any(np.isnan(vals))
    assert np.any(np.isfinite(vals))
    outside = hi + 0.5 * (hi - lo)
    assert np.isneginf(md.log_density(outside[None, :])[0])
    assert all(0.0 <= h.height < 1.0 for h in md.holes)
    assert 0.0 <= md.acceptance_rate <= 1.0 or md.n_trials == 0


@settings(max_examples=25, deadline=None)
@given(learners(), st.integers(0, 10))
def test_replay_reproduces_the_density(md, cut):
    n = min(cut, md.n_trials)
    early = md.at_trial(n)
    again = MultiDonut.replay(
        md.told_points[:n],
        md.told_successes[:n],
        md.bounds,
        fitness=md.fitness,
        options=md.options,
    )
    lo, hi = md.bounds.T
    pts = lo + np.random.default_rng(1).random((20, md.dim)) * (hi - lo)
    np.testing.assert_array_equal(early.log_density(pts), again.log_density(pts))
