"""The honest peers (issue 16): discounted grid Thompson sampling and the probit-surrogate GP,
and the sweep that runs them beside the MultiDonut on every wear model, in order, on any
executor. All seeded."""

from __future__ import annotations

import numpy as np
import pytest

from robota_gui.experiments.peers import GridThompson, Peer, ProbitGP, make_peer, prior_probit
from robota_gui.experiments.sweep_executor import DaskUnavailable, dask_client, map_cells
from robota_gui.experiments.wear_sweep import (
    Cell,
    Learner,
    paired_margin,
    run_cell,
    scores,
    sweep,
)
from robota_gui.learning import table1_fitness
from robota_gui.learning.oracles import TABLE1_BOUNDS_1D, TABLE1_BOUNDS_2D

FG1 = table1_fitness(1)


def test_prior_probit_is_positive_inside_the_success_region_only() -> None:
    x = np.array([[298.0], [298.0 + 300.0], [298.0 + 400.0], [1500.0]])
    p = prior_probit(FG1, x)
    assert p[0] == pytest.approx(1.0) and p[1] > 0 > p[2] > p[3] >= -3.0


def test_grid_thompson_follows_hits_and_forgets_old_misses() -> None:
    tg = GridThompson(TABLE1_BOUNDS_1D, FG1, seed=1, discount=1.0)
    for _ in range(8):
        tg.tell([1510.0], True)  # a cell the Fitness Gaussian rates as hopeless
    for d in np.arange(20.0, 700.0, 40.0):
        tg.tell([d], False)  # one miss in each cell it rates well
    picks = np.array([tg.ask()[0] for _ in range(300)])
    # Thompson sampling over 50 cells keeps exploring; the hit cell gets ten times its share.
    assert np.mean((picks >= 1480) & (picks < 1520)) > 0.15

    def misses_weight(discount: float) -> float:
        g = GridThompson(TABLE1_BOUNDS_1D, FG1, seed=1, discount=discount)
        for _ in range(3):
            g.tell([300.0], False)
        for _ in range(5):
            g.tell([1900.0], False)
        return float(g._misses[g._cell([300.0])])

    assert misses_weight(1.0) == 3.0
    assert misses_weight(0.7) == pytest.approx((1 + 0.7 + 0.7**2) * 0.7**5, rel=1e-9)


def test_gp_rises_where_it_hit_and_forgetting_lets_old_outcomes_fade() -> None:
    gp = ProbitGP(TABLE1_BOUNDS_1D, FG1, seed=2, acquisition="expected")
    gp.tell([1200.0], True)
    gp.tell([1200.0], True)
    p_hit, p_prior = gp.hit_probability([[1200.0], [1700.0]])
    assert p_hit > 0.6 > p_prior
    assert abs(gp.ask()[0] - 1200.0) < 60.0  # greedy: where it hit

    def after_other_trials(forget: float | None) -> float:
        g = ProbitGP(TABLE1_BOUNDS_1D, FG1, seed=2, forget_half_life_trials=forget)
        g.tell([300.0], False)
        for _ in range(6):
            g.tell([1800.0], False)
        return float(g.hit_probability([[300.0]])[0])

    fresh = float(ProbitGP(TABLE1_BOUNDS_1D, FG1, seed=2).hit_probability([[300.0]])[0])
    assert after_other_trials(None) < after_other_trials(2.0) < fresh + 1e-9
    assert fresh - after_other_trials(2.0) < 0.3 * (fresh - after_other_trials(None))


def test_gp_thompson_draws_spread_where_it_is_unsure() -> None:
    gp = ProbitGP(TABLE1_BOUNDS_2D, table1_fitness(2), seed=3)
    picks = np.array([gp.ask() for _ in range(30)])
    assert np.ptp(picks[:, 0]) > 100.0  # not one point
    fg = table1_fitness(2)
    assert fg.is_success(picks).mean() > 0.5  # mostly where the prior says hits are


@pytest.mark.parametrize("peer", list(Peer))
def test_every_peer_finds_ten_successes_on_the_table1_oracle(peer: Peer) -> None:
    fg = table1_fitness(2)
    learner = make_peer(peer, TABLE1_BOUNDS_2D, fg, seed=4)
    n = 0
    for _ in range(300):
        x = learner.ask()
        ok = bool(fg.is_success(x)[0])
        learner.tell(x, ok)
        n += ok
        if n >= 10:
            break
    assert n >= 10 and learner.n_trials <= 300
    lo, hi = np.array(TABLE1_BOUNDS_2D).T
    assert np.all(lo <= x) and np.all(x <= hi)


def test_run_cell_is_deterministic_and_the_clairvoyant_bounds_the_others() -> None:
    a = run_cell(Cell("fast-saturation", Learner.GP_EXPECTED.value, 3))
    b = run_cell(Cell("fast-saturation", Learner.GP_EXPECTED.value, 3))
    assert a == b and len(a.outcomes) == 10 and a.n_training >= 1
    seeds = range(6)
    res = list(sweep(["sudden-break"], [Learner.CLAIRVOYANT, Learner.REPEAT_FIRST], seeds))
    sc = scores(res)
    clair = sc[("sudden-break", Learner.CLAIRVOYANT.value)]
    rep = sc[("sudden-break", Learner.REPEAT_FIRST.value)]
    assert clair.mean >= 7.0 and rep.mean <= 3.5  # repetition dies at the break
    margin, se = paired_margin(res, "sudden-break", Learner.CLAIRVOYANT, Learner.REPEAT_FIRST)
    assert margin == pytest.approx(clair.mean - rep.mean) and se > 0


def test_the_wear_scale_sets_every_robots_wear_rate() -> None:
    """A robot that never wears (scale 0) plays exactly like the `none` model of the same seed
    (every model draws the same noise), and repetition then keeps hitting past the break of
    `sudden-break`, which it does not at the default rate."""
    rep = Learner.REPEAT_FIRST.value
    still = run_cell(Cell("sudden-break", rep, 3, (), 0.0))
    assert still.outcomes == run_cell(Cell("none", rep, 3)).outcomes
    worn = [run_cell(Cell("sudden-break", rep, s)) for s in range(4)]
    unworn = list(sweep(["sudden-break"], [rep], range(4), wear_scale=0.0))
    assert sum(r.n_successes for r in unworn) > sum(r.n_successes for r in worn) + 8
    with pytest.raises(ValueError, match="wear_scale"):
        list(sweep(["none"], [rep], [0], wear_scale=-1.0))


def _square(x: int) -> int:
    return x * x


def test_local_processes_give_the_same_results_in_the_same_order() -> None:
    cells = [
        Cell(m, Learner.GRID_THOMPSON.value, s) for m in ("none", "sudden-break") for s in (0, 1)
    ]
    here = list(map_cells(run_cell, cells, workers=1))
    pool = list(map_cells(run_cell, cells, workers=2))
    assert repr(here) == repr(pool)
    assert list(map_cells(_square, range(7), workers=2)) == [i * i for i in range(7)]
    with pytest.raises(ValueError, match="workers"):
        list(map_cells(_square, [1], workers=0))


def test_dask_cluster_gives_the_same_results() -> None:
    try:
        from dask.distributed import LocalCluster
    except ImportError:
        with pytest.raises(DaskUnavailable, match="robota-gui\\[dask\\]"):
            dask_client("tcp://127.0.0.1:1")
        pytest.skip("dask.distributed is not installed (optional extra 'dask')")
    cells = [Cell("none", Learner.GRID_THOMPSON.value, s) for s in (0, 1)]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True) as cluster:
        remote = list(map_cells(run_cell, cells, dask=cluster.scheduler_address))
    assert repr(remote) == repr(list(map_cells(run_cell, cells)))
