import itertools
import math

import numpy as np
import pytest

from robota_gui.experiments.session_stats import (
    PAPER_TABLE1,
    StatsError,
    auc,
    compare_with_paper,
    decided_trials,
    fitness_separation,
    table1,
    youden_threshold,
)
from robota_gui.storage import TrialRecord


def _records(rng, n=80):
    out = []
    for i in range(n):
        hit = rng.random() < 0.3
        out.append(
            TrialRecord(
                i + 1, f"u{i}", "", "",
                float(rng.normal(0.92 if hit else 0.7, 0.05)),
                float(rng.normal(300 if hit else 800, 80)),
                float(rng.normal(0.0, 0.1)),
                21.27 if hit else float(rng.uniform(-20, 21.27)),
                "hit" if hit else "miss", "sensor",
            )
        )  # fmt: skip
    out.append(TrialRecord(n + 1, "a", "", "", 0.5, 0.0, 0.0, 0.0, "aborted", "none", None, "x"))
    out.append(out[0]._replace(trial_index=n + 2, discarded=True, discard_reason="bad"))
    return out


def test_table1_equals_independent_numpy(rng):
    records = _records(rng)
    kept = [r for r in records if r.outcome != "aborted" and not r.discarded]
    stats = {s.name: s for s in table1(decided_trials(records))}
    for name in PAPER_TABLE1:
        allv = np.array([getattr(r, name) for r in kept])
        hits = np.array([getattr(r, name) for r in kept if r.outcome == "hit"])
        s = stats[name]
        assert s.n_all == len(kept) and s.n_hits == hits.size
        assert s.mean_all == pytest.approx(allv.mean())
        assert s.sd_all == pytest.approx(allv.std(ddof=1))
        assert s.mean_hits == pytest.approx(hits.mean())
        assert s.sd_hits == pytest.approx(hits.std(ddof=1))
        assert (s.observed_min, s.observed_max) == (allv.min(), allv.max())


def test_auc_matches_pairwise_count(rng):
    pos, neg = rng.normal(1, 1, 30), rng.normal(0, 1, 40)
    pos[:3] = neg[:3]  # ties count a half
    pairs = [(p > q) + 0.5 * (p == q) for p, q in itertools.product(pos, neg)]
    assert auc(pos, neg) == pytest.approx(np.mean(pairs))


def test_separation_counts_and_threshold(rng):
    t = decided_trials(_records(rng))
    sep = fitness_separation(t, 2)
    assert sep.n_true_hit + sep.n_false_miss == t.n_hits
    assert sep.n_false_hit + sep.n_true_miss == t.n - t.n_hits
    inside = sep.fitness.is_success(t.points(2))
    assert sep.n_true_hit == int(np.sum(inside & t.is_hit))
    # well-separated clusters: the Youden threshold separates them nearly perfectly
    assert sep.sensitivity > 0.9 and sep.specificity > 0.9 and sep.auc > 0.95
    f = sep.fitness.fitness(t.points(2))
    j = np.mean(f[t.is_hit] >= sep.fitness.threshold) + np.mean(
        f[~t.is_hit] < sep.fitness.threshold
    )
    for cand in np.unique(f[t.is_hit]):
        assert np.mean(f[t.is_hit] >= cand) + np.mean(f[~t.is_hit] < cand) <= j + 1e-12


def test_youden_prefers_separation_to_all_miss():
    # 20 % hits: "everything is a miss" is 80 % accurate but has J = 0
    hits = np.array([0.9, 0.8, 0.85])
    misses = np.array([0.1, 0.2, 0.3, 0.05, 0.4, 0.15, 0.25, 0.35, 0.33, 0.5, 0.6, 0.12])
    assert 0.6 < youden_threshold(hits, misses) <= 0.8


def test_too_few_hits_is_said_in_words(rng):
    recs = [r._replace(outcome="miss") for r in _records(rng)[:20]]
    with pytest.raises(StatsError, match="at least 2 hits"):
        fitness_separation(decided_trials(recs), 1)
    assert math.isnan(table1(decided_trials(recs))[0].mean_hits)


def test_two_hits_on_one_line_are_said_in_words_not_raised(rng):
    """Two hits whose ΔT and speed both differ lie on a line: a 2-D Gaussian cannot be fitted
    (its covariance is singular). The Data tab logged that as a ValueError; it is words now."""
    recs = [r._replace(outcome="miss") for r in _records(rng)[:20]]
    recs[0] = recs[0]._replace(outcome="hit", speed=0.90, delay_ms=300.0)
    recs[1] = recs[1]._replace(outcome="hit", speed=0.95, delay_ms=600.0)
    with pytest.raises(StatsError, match=r"2-D.*2 hits"):
        fitness_separation(decided_trials(recs), 2)
    assert fitness_separation(decided_trials(recs), 1).n_true_hit >= 1  # 1-D still fits


def test_compare_with_paper_flags_values_outside_tolerance(rng):
    stats = table1(decided_trials(_records(rng)))
    checks = {c.what: c for c in compare_with_paper(stats, 0.5)}
    assert not checks["hit rate"].is_within
    assert checks["theta2_deg mean_hits"].is_within


def _youden_by_scanning(f_hits, f_misses):
    """The definition, one pass per candidate threshold (highest first; ties keep it)."""
    best_t, best_j = None, -np.inf
    for t in np.unique(f_hits)[::-1]:
        j = np.mean(f_hits >= t) + np.mean(f_misses < t) - 1.0
        if j > best_j + 1e-12:
            best_t, best_j = float(t), float(j)
    return best_t


@pytest.mark.parametrize("seed", range(6))
def test_youden_threshold_equals_the_scan_over_every_candidate(seed):
    rng = np.random.default_rng(seed)
    n_hits, n_misses = rng.integers(2, 300, size=2)
    # Rounded values make ties between hits and misses common, the hard case.
    hits = np.round(rng.beta(4, 2, n_hits), 2)
    misses = np.round(rng.beta(2, 4, n_misses), 2)
    assert youden_threshold(hits, misses) == _youden_by_scanning(hits, misses)


def _no_strike_misses(records, n=12):
    """`records` with `n` misses added whose ball passed before any strike: no ΔT, no angles."""
    base = len(records)
    return records + [
        TrialRecord(
            base + i + 1, f"n{i}", "", "", 0.6, math.nan, math.nan, math.nan, "miss", "sensor"
        )
        for i in range(n)
    ]


def test_statistics_leave_out_values_that_do_not_exist(rng):
    records = _records(rng)
    with_gaps = _no_strike_misses(records)
    plain, gapped = decided_trials(records), decided_trials(with_gaps)
    assert gapped.n == plain.n + 12  # they are decided trials: the hit rate counts them
    assert gapped.hit_rate < plain.hit_rate
    by_name = {s.name: s for s in table1(gapped)}
    for s_plain in table1(plain):
        s = by_name[s_plain.name]
        assert all(math.isfinite(v) for v in (s.mean_all, s.sd_all, s.observed_min,
                                              s.observed_max, s.mean_hits))  # fmt: skip
        if s.name == "speed":  # every decided trial has its speed
            assert s.n_all == plain.n + 12 and s.observed_min == pytest.approx(min(
                s_plain.observed_min, 0.6))  # fmt: skip
        else:
            assert (s.n_all, s.mean_all, s.sd_all) == (s_plain.n_all, s_plain.mean_all,
                                                       s_plain.sd_all)  # fmt: skip
    # The Fitness Gaussian lives in (ΔT) and (ΔT, v): a trial without a ΔT has no point there.
    for dims in (1, 2):
        a, b = fitness_separation(plain, dims), fitness_separation(gapped, dims)
        assert (b.n_true_hit, b.n_false_miss, b.n_false_hit, b.n_true_miss) == (
            a.n_true_hit, a.n_false_miss, a.n_false_hit, a.n_true_miss)  # fmt: skip
        assert b.auc == a.auc and np.isfinite(b.fitness.mean).all()
    assert gapped.with_delay().n == plain.n
