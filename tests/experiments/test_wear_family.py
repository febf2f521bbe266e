"""The wear family (issue 28): instances drawn from a seed, their physics checked against the
ground truth, the tuned and held-out seeds kept apart, the time-varying GP peer, and the harness
that scores every learner on them. All seeded; bare physics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robota_gui.experiments.peer_tvgp import TimeVaryingGP, TvgpPeer, make_tvgp_peer
from robota_gui.experiments.wear_family_sweep import (
    FAMILY,
    FamilyCell,
    FamilyLearner,
    family_cells,
    group_scores,
    initial_points,
    named_cells,
    paired_margin,
    run_cell,
    space_of,
    sweep,
)
from robota_gui.learning import table1_fitness
from robota_gui.learning.oracles import TABLE1_BOUNDS_2D
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.robot.wear_family import (
    SPLIT_SEEDS,
    FamilyPhysics,
    Shape,
    Split,
    WearInstance,
    draw_instance,
    instance_seeds,
    split_of,
)

T1, T2 = HITTING_THETA1_DEG, HITTING_THETA2_DEG
DELAYS = np.arange(0.0, 2001.0, 10.0)
SPEEDS = np.arange(0.5, 1.0001, 0.01)


def _worn(inst: WearInstance, level: float = 1.0) -> FamilyPhysics:
    robot = FamilyPhysics(inst, seed=3)
    robot.wear = level
    return robot


def _best(robot: FamilyPhysics, t1: float = T1, t2: float = T2) -> tuple[float, float, float]:
    """(P, ΔT, v) of the best point of the robot's wear now."""
    g = robot.hit_probability_grid(SPEEDS, DELAYS, t1, t2)
    i, j = np.unravel_index(int(np.argmax(g)), g.shape)
    return float(g[i, j]), float(DELAYS[j]), float(SPEEDS[i])


def _speed_range(robot: FamilyPhysics, p_min: float = 0.5) -> tuple[float, float]:
    """The commanded speeds at which some ΔT hits with P >= p_min."""
    ok = SPEEDS[robot.hit_probability_grid(SPEEDS, DELAYS, T1, T2).max(axis=1) >= p_min]
    return float(ok.min()), float(ok.max())


def _instance(shape: Shape, **kw) -> WearInstance:
    base = {"seed": 0, "dims": "delay,speed", "shape": shape, "shift_ms": 0.0, "speed_shift": 0.0}
    return WearInstance(**{**base, **kw})


# --- the family ----------------------------------------------------------------------------


def test_an_instance_is_the_same_for_a_seed_and_differs_between_seeds() -> None:
    for dims in ("delay,speed", "all"):
        assert draw_instance(7, dims) == draw_instance(7, dims)
        assert len({draw_instance(s, dims) for s in range(50)}) == 50
    # The same robot seed and instance give the same outcomes, trial for trial.
    inst = draw_instance(1234, "all")
    runs = []
    for _ in range(2):
        robot = FamilyPhysics(inst, seed=5)
        runs.append([robot.play_trial(0.95, 400.0, T1, T2) for _ in range(30)])
    assert runs[0] == runs[1]


def test_every_shape_and_both_ways_on_every_axis_occur_in_each_split() -> None:
    for split in Split:
        insts = [draw_instance(s, "all") for s in instance_seeds(split, 400)]
        assert {i.shape for i in insts} == set(Shape)
        wearing = [i for i in insts if i.shape is not Shape.NONE]
        for axis in range(3):  # ΔT, v and θ1 move both ways
            assert any(i.direction[axis] > 0.5 * _max(axis) for i in wearing)
            assert any(i.direction[axis] < -0.5 * _max(axis) for i in wearing)
        # θ2's fresh pose is at its workspace limit: it moves only into the workspace.
        assert all(i.theta2_shift_deg <= 0 for i in insts)
        assert any(i.theta2_shift_deg < -1.0 for i in insts)
        # A later strike and a harder launch together, a share of the instances.
        later_harder = [i for i in wearing if i.shift_ms > 300 and i.speed_shift > 0.05]
        assert len(later_harder) >= 0.05 * len(insts)
        assert any(i.window_scale < 1 for i in wearing)
        assert any(i.fault_share > 0 for i in wearing)
        assert any(i.fault_share > 0 and i.shape is Shape.NONE for i in insts)
    # 2-D instances never move the joints; the 4-D form of a seed adds them to its 2-D move.
    for s in range(100):
        two, four = draw_instance(s), draw_instance(s, "all")
        assert len(two.direction) == 2 and four.direction[:2] == two.direction
        assert (
            dataclasses.replace(four, dims=two.dims, theta1_shift_deg=0.0, theta2_shift_deg=0.0)
            == two
        )


def _max(axis: int) -> float:
    return {0: 250.0, 1: 0.2, 2: 2.0}[axis]


def test_a_later_strike_and_a_harder_launch_move_the_ground_truths_best_point() -> None:
    inst = _instance(Shape.SATURATING, shift_ms=500.0, speed_shift=0.2, rate=0.5)
    fresh, worn = _worn(inst, 0.0), _worn(inst, 1.0)
    lo0, _ = _speed_range(fresh)
    lo1, _ = _speed_range(worn)
    assert lo1 - lo0 == pytest.approx(0.2, abs=0.02)
    # At a speed both can hit, the best ΔT moved 500 ms later.
    v = 0.99
    g0 = fresh.hit_probability_grid([v], DELAYS, T1, T2)[0]
    g1 = worn.hit_probability_grid([v], DELAYS, T1, T2)[0]
    assert DELAYS[g1.argmax()] - DELAYS[g0.argmax()] == pytest.approx(500.0, abs=20.0)
    # The Table I speed (0.91) all but never reaches the worn racket.
    assert worn.hit_probability(0.91, float(DELAYS[g1.argmax()]), T1, T2) < 0.02


def test_an_earlier_strike_is_a_slower_swing_and_a_softer_launch_a_speed_ceiling() -> None:
    inst = _instance(Shape.SATURATING, shift_ms=-200.0, speed_shift=-0.15, rate=0.5)
    fresh, worn = _worn(inst, 0.0), _worn(inst, 1.0)
    v = 0.8  # hittable on both
    g0 = fresh.hit_probability_grid([v], DELAYS, T1, T2)[0]
    g1 = worn.hit_probability_grid([v], DELAYS, T1, T2)[0]
    assert DELAYS[g1.argmax()] - DELAYS[g0.argmax()] == pytest.approx(-200.0, abs=20.0)
    lo0, hi0 = _speed_range(fresh)
    lo1, hi1 = _speed_range(worn)
    assert hi0 == pytest.approx(1.0) and hi1 == pytest.approx(0.85, abs=0.02)
    assert lo1 - lo0 == pytest.approx(-0.15, abs=0.02)
    # The sampler agrees: the fresh top speed flies over the worn racket.
    flight = worn.launch(1.0)
    assert not flight.reaches_racket and flight.lands_at_m > 1.0


def test_in_4d_the_hitting_pose_moves_with_both_joints() -> None:
    inst = dataclasses.replace(
        _instance(Shape.JUMP, jump_after=0, shift_ms=100.0, speed_shift=0.0),
        dims="all",
        theta1_shift_deg=1.8,
        theta2_shift_deg=-1.6,
    )
    worn = _worn(inst, 5.0)
    p_fresh_pose, _, _ = _best(worn)
    p_worn_pose, _, _ = _best(worn, T1 + 1.8, T2 - 1.6)
    assert p_fresh_pose < 0.1 < 0.8 < p_worn_pose


def test_shapes_move_the_level_as_named() -> None:
    sat = FamilyPhysics(_instance(Shape.SATURATING, shift_ms=800.0, rate=0.5), seed=1)
    lin = FamilyPhysics(_instance(Shape.LINEAR, shift_ms=800.0, rate=0.1), seed=1)
    jump = FamilyPhysics(_instance(Shape.JUMP, shift_ms=800.0, jump_after=3), seed=1)
    none = FamilyPhysics(_instance(Shape.NONE, fault_share=0.2), seed=1)
    levels: dict[str, list[float]] = {"sat": [], "lin": [], "jump": [], "none": []}
    shifts: dict[str, list[float]] = {"jump": [], "none": []}
    for _ in range(12):
        for name, robot in (("sat", sat), ("lin", lin), ("jump", jump), ("none", none)):
            levels[name].append(robot.wear)
            flight = robot.launch(0.91)
            if name in shifts:
                shifts[name].append(flight.state.release_extra_ms)
    steps = np.diff(levels["sat"])
    assert np.all(steps > 0) and np.all(np.diff(steps) < 0) and levels["sat"][-1] > 0.99
    assert np.allclose(np.diff(levels["lin"])[:10], 0.1) and max(levels["lin"]) <= 1.5
    assert shifts["jump"] == [0.0] * 3 + [800.0] * 9
    assert shifts["none"] == [0.0] * 12
    # Harder launches wear more (× v²/0.91²).
    a = FamilyPhysics(_instance(Shape.LINEAR, rate=0.1), seed=1)
    a.launch(1.0)
    assert a.wear == pytest.approx(0.1 / 0.91**2)


def test_the_random_walk_goes_both_ways_and_keeps_the_motor_noise() -> None:
    ends = []
    for seed in range(20):
        inst = _instance(Shape.RANDOM_WALK, shift_ms=600.0, speed_shift=0.1, rate=0.3)
        robot = FamilyPhysics(inst, seed=seed)
        plain = FamilyPhysics(_instance(Shape.NONE), seed=seed)
        for _ in range(10):
            # The walk draws from a stream of its own: the motor noise is the plain robot's.
            assert robot.launch(0.9).effective_speed == plain.launch(0.9).effective_speed
        ends.append(robot.wear)
    assert min(ends) < -0.2 and max(ends) > 0.2


def test_faults_do_not_depend_on_the_parameters() -> None:
    for shape in (Shape.NONE, Shape.SATURATING):
        inst = _instance(shape, shift_ms=400.0, rate=0.4, fault_share=0.25)
        jams = []
        for speed in (0.3, 0.91, 1.0):
            robot = FamilyPhysics(inst, seed=9)
            jams.append([robot.n_faults for _ in range(400) if robot.launch(speed)])
        assert jams[0] == jams[1] == jams[2]
        assert jams[0][-1] / 400 == pytest.approx(0.25, abs=0.06)
    # The ground truth counts the jams: a quarter less everywhere.
    jam = FamilyPhysics(_instance(Shape.NONE, fault_share=0.25), seed=0)
    clean = FamilyPhysics(_instance(Shape.NONE), seed=0)
    for v, d in ((0.91, 250.0), (0.8, 400.0), (1.0, 100.0)):
        assert jam.hit_probability(v, d, T1, T2) == pytest.approx(
            0.75 * clean.hit_probability(v, d, T1, T2)
        )


def test_the_ground_truth_matches_the_sampler_on_a_worn_instance() -> None:
    inst = _instance(
        Shape.JUMP, jump_after=0, shift_ms=-150.0, speed_shift=-0.1, window_scale=0.6,
        fault_share=0.2,
    )  # fmt: skip
    for v, d in ((0.86, 150.0), (0.89, 250.0)):
        robot = FamilyPhysics(inst, seed=11)
        p = robot.hit_probability(v, d, T1, T2)
        n = 3000
        freq = sum(robot.play_trial(v, d, T1, T2) for _ in range(n)) / n
        assert 0.1 < p < 0.9
        assert freq == pytest.approx(p, abs=3.5 * math.sqrt(p * (1 - p) / n))


# --- tuned and held out ---------------------------------------------------------------------


def test_tuned_and_held_out_seeds_never_mix() -> None:
    tuned, held = SPLIT_SEEDS[Split.TUNED], SPLIT_SEEDS[Split.HELD_OUT]
    assert set(tuned).isdisjoint(held) and (tuned.start, held.start, held.stop) == (0, 1000, 2000)
    assert all(split_of(s) is Split.HELD_OUT for s in instance_seeds("held-out", 50))
    with pytest.raises(ValueError):
        instance_seeds(Split.TUNED, 10, start=995)
    with pytest.raises(ValueError):
        draw_instance(2000)
    cells = family_cells(["delay,speed"], [Split.TUNED], ["uniform-random"], 1000)
    assert max(c.seed for c in cells) == 999
    cells = family_cells(
        ["delay,speed"], [Split.TUNED, Split.HELD_OUT], ["uniform-random", "clairvoyant"], 3
    )
    results = list(sweep(cells, workers=1))
    assert [(r.seed, r.learner) for r in results] == [(c.seed, c.learner) for c in cells]
    assert {(r.split, r.seed < 1000) for r in results} == {("tuned", True), ("held-out", False)}
    sc = group_scores(results)
    assert {g for g, _ in sc} == {
        (FAMILY, "tuned", "delay,speed"),
        (FAMILY, "held-out", "delay,speed"),
    }
    assert all(s.n_runs == 3 for s in sc.values())
    # The named models' split is their own.
    named = [
        run_cell(c)
        for c in named_cells(["rising-threshold"], ["delay,speed"], ["uniform-random"], 1)
    ]
    assert named[0].split == "held-out"


# --- the harness ------------------------------------------------------------------------------


def test_every_learner_runs_on_the_same_instance_and_the_bound_leads() -> None:
    results = {
        lrn.value: run_cell(FamilyCell(FAMILY, "delay,speed", lrn.value, 1))
        for lrn in FamilyLearner
    }
    assert all(len(r.outcomes) == 10 and not r.defect for r in results.values())
    told = results[FamilyLearner.CLAIRVOYANT].n_successes
    assert told >= max(r.n_successes for r in results.values()) - 1
    # Deterministic: a cell again gives the same outcomes.
    again = run_cell(FamilyCell(FAMILY, "delay,speed", "tvgp-expected", 1))
    assert again == results["tvgp-expected"]


def test_a_training_phase_without_a_success_is_a_defect_not_a_zero() -> None:
    cell = FamilyCell(FAMILY, "all", "uniform-random", 1)
    r = run_cell(cell)
    assert r.defect and r.outcomes == "" and r.n_training == 305
    ok = run_cell(dataclasses.replace(cell, learner="clairvoyant"))
    sc = group_scores([r, ok])
    g = (FAMILY, "tuned", "all")
    assert sc[(g, "uniform-random")].n_defects == 1
    assert math.isnan(sc[(g, "uniform-random")].score.mean)  # no trained run: no score
    assert sc[(g, "clairvoyant")].score.mean == ok.n_successes
    assert math.isnan(paired_margin([r, ok], g, "clairvoyant", "uniform-random")[0])


def test_4d_initial_points_sit_at_the_hitting_pose() -> None:
    pts = np.array([p.x for p in initial_points(space_of("all"), 0)])
    assert pts.shape == (5, 4)
    assert np.all(np.abs(pts[:, 2] - T1) < 4.0) and np.all(np.abs(pts[:, 3] - T2) < 4.0)
    assert np.all(pts[:, 3] <= T2)


# --- the time-varying GP peer ------------------------------------------------------------------


def test_tvgp_keeps_its_evidence_on_a_robot_that_does_not_change() -> None:
    peer = TimeVaryingGP(TABLE1_BOUNDS_2D, table1_fitness(2), seed=0)
    rng = np.random.default_rng(0)
    for _ in range(12):
        peer.tell((300.0 + 30 * rng.normal(), 0.95), True, wearing=True)
    assert peer.fit_rate() == 0.0


def test_tvgp_forgets_at_the_rate_its_misses_say_and_follows_the_move() -> None:
    peer = make_tvgp_peer(TvgpPeer.TVGP_EXPECTED, TABLE1_BOUNDS_2D, table1_fitness(2), seed=0)
    assert isinstance(peer, TimeVaryingGP) and peer.acquisition == "expected"
    for _ in range(8):  # training on the Fitness Gaussian: no launches, no time
        peer.tell((300.0, 0.95), True)
    assert peer.fit_rate() == 0.0
    for _ in range(4):  # the robot moved: misses where it hit, hits 700 ms later
        peer.tell((300.0, 0.95), False, wearing=True)
        peer.tell((1000.0, 0.95), True, wearing=True)
    assert peer.fit_rate() > 0.0
    p_old, p_new = peer.hit_probability([[300.0, 0.95], [1000.0, 0.95]])
    assert p_new > 0.5 > p_old
    assert abs(peer.ask()[0] - 1000.0) < 200.0
    with pytest.raises(ValueError):
        TimeVaryingGP(TABLE1_BOUNDS_2D, rates=(1.0,))
