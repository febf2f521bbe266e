"""Calibration of the simulated Robota's physics to the paper (issue 3's table), and its API.

All seeded; sizes chosen so each check is decisive yet the file runs in a few seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robota_gui.robot.physics import (
    DEFAULT_WEAR_PER_LAUNCH,
    HITTING_THETA1_DEG,
    HITTING_THETA2_DEG,
    BallFlight,
    PhysicsParams,
    RobotaPhysics,
)

POSE = (HITTING_THETA1_DEG, HITTING_THETA2_DEG)
DELAY_GRID_MS = np.arange(0.0, 2001.0, 20.0)  # the robot's delay range (JointLimits)


def best_delay(robot: RobotaPhysics, speed: float, wear: float) -> tuple[float, float]:
    probs = [robot.hit_probability(speed, d, *POSE, wear=wear) for d in DELAY_GRID_MS]
    i = int(np.argmax(probs))
    return float(DELAY_GRID_MS[i]), float(probs[i])


def human_like_play(n_trials: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Table I's overall distribution, on a robot that does not wear (docs/simulator.md)."""
    robot = RobotaPhysics(seed, wear_per_launch=0.0)
    rng = np.random.default_rng(seed + 1)
    speeds = np.clip(rng.normal(0.81, 0.24, n_trials), 0.0, 1.0)
    delays = rng.normal(695.0, 637.0, n_trials)
    while (neg := delays < 0).any():  # truncated at 0: redraw the negatives
        delays[neg] = rng.normal(695.0, 637.0, neg.sum())
    hits = np.array([robot.play_trial(v, d, *POSE) for v, d in zip(speeds, delays, strict=True)])
    return speeds, delays, hits


# --- the calibration table ----------------------------------------------------------------


def test_human_like_play_hits_about_a_fifth_where_table_i_says() -> None:
    speeds, delays, hits = human_like_play(4000, seed=11)
    # Paper: 53 of 266 (0.20). Our tolerance +-0.05 covers the paper's own sampling error.
    assert 0.15 <= hits.mean() <= 0.25
    # Table I, successes: speed 0.91 (SD 0.08); dT 298 ms (SD 325).
    assert 0.88 <= speeds[hits].mean() <= 0.94
    assert 0.05 <= speeds[hits].std() <= 0.11
    assert 220.0 <= delays[hits].mean() <= 380.0
    # Our hits are more concentrated in dT than the paper's (documented deviation).
    assert 130.0 <= delays[hits].std() <= 400.0
    # And hits really concentrate: fast launches and short delays.
    assert speeds[hits].mean() > speeds.mean() + 0.05
    assert delays[hits].mean() < delays.mean() - 300.0


def test_slow_launches_never_reach_the_racket() -> None:
    robot = RobotaPhysics(3)
    rng = np.random.default_rng(3)
    for v, d in zip(rng.uniform(0.0, 0.6, 1500), rng.uniform(0, 2000, 1500), strict=True):
        flight = robot.launch(v)
        assert not flight.reaches_racket
        assert flight.lands_at_m < robot.params.flight_distance_m
        assert not robot.is_hit(flight, d, *POSE)
    robot.maintenance()
    assert all(robot.hit_probability(0.6, d, *POSE) == 0.0 for d in DELAY_GRID_MS)
    # ...while fast ones do reach.
    steady = RobotaPhysics(3, wear_per_launch=0.0)
    assert all(steady.launch(0.95).reaches_racket for _ in range(200))


def test_hits_only_at_the_hitting_pose_at_the_workspace_edge() -> None:
    robot = RobotaPhysics(4)
    _, p_pose = best_delay(robot, 0.95, 0.0)
    assert p_pose > 0.6
    for theta1, theta2 in [(0.0, 16.27), (5.0, 21.27), (-3.5, 17.7), (-60.0, -20.0), (21.27, 0)]:
        worst = max(robot.hit_probability(0.95, d, theta1, theta2, wear=0.0) for d in DELAY_GRID_MS)
        assert worst < 1e-6, (theta1, theta2)
    # A degree off still hits sometimes (the racket has a width), just less often.
    d0, _ = best_delay(robot, 0.95, 0.0)
    assert 0.2 < robot.hit_probability(0.95, d0, 0.0, 20.27, wear=0.0) < p_pose
    # Sampled: the arm anywhere else in its workspace never hits.
    rng = np.random.default_rng(4)
    robot = RobotaPhysics(4, wear_per_launch=0.0)
    n_far = 0
    for _ in range(1500):
        t1, t2 = rng.uniform(-105.0, 21.27, 2)
        if math.hypot(t1, t2 - 21.27) < 5.0:
            continue
        n_far += 1
        assert not robot.play_trial(0.95, d0, t1, t2)
    assert n_far > 1400


def test_best_fixed_strategy_on_a_fresh_robot_hits_often_but_not_always() -> None:
    robot = RobotaPhysics(5)
    best = max(best_delay(robot, v, 0.0)[1] for v in (0.85, 0.9, 0.95, 1.0))
    assert 0.6 <= best <= 0.9
    # Sampled on a robot that does not wear, the same strategy keeps that rate.
    d, p = best_delay(robot, 0.95, 0.0)
    steady = RobotaPhysics(5, wear_per_launch=0.0)
    rate = np.mean([steady.play_trial(0.95, d, *POSE) for _ in range(600)])
    assert abs(rate - p) < 0.06
    assert rate < 0.95


def test_one_strategy_repeated_stops_hitting_after_about_four_repeats() -> None:
    """Fig 3: 8 starting points, successes and failures, each repeated 7 times from fresh."""
    robot = RobotaPhysics(6)
    starts = []
    for v in (0.9, 0.95, 1.0):
        d, _ = best_delay(robot, v, 0.0)
        starts += [(v, d), (v, d + 200.0)]
    starts += [(0.85, 300.0), (0.92, 800.0)]  # the last one fails on a fresh robot
    n_runs = 25
    hits = np.zeros((len(starts), n_runs, 7), dtype=bool)
    for i, (v, d) in enumerate(starts):
        for r in range(n_runs):
            robot.maintenance()
            for k in range(7):
                hits[i, r, k] = robot.play_trial(v, d, *POSE)
    # The fresh best strategies do start by hitting...
    assert hits[[0, 2, 4], :, 0].mean() > 0.7
    # ...but those that started as successes (almost) no longer hit on repeats 6 and 7, and
    # the fresh best delays not after the 4th repeat; a delay 200 ms after the best rides
    # the moving window longest (docs/simulator.md)...
    assert hits[:7, :, 5:].mean() <= 0.04
    assert hits[:7, :, 6].mean() <= 0.03
    assert hits[[0, 2, 4, 6], :, 4:].mean() <= 0.02
    # ...and for any starting point a run of five hits is uncommon, of seven never.
    runs = []
    for seq in hits.reshape(-1, 7):
        run = longest = 0
        for h in seq:
            run = run + 1 if h else 0
            longest = max(longest, run)
        runs.append(longest)
    assert max(runs) <= 6
    assert np.mean(np.array(runs) >= 5) <= 0.15
    # A starting point that failed at first can succeed later (as in Fig 3); this one lies in
    # the worn robot's window, so it keeps hitting once the robot is worn (a deviation).
    assert hits[7, :, 0].mean() < 0.1 and hits[7, :, 2:].mean() > 0.6


def miss_then_later(robot: RobotaPhysics, speed: float, delay_ms: float, n: int, step_ms: float):
    """An adaptive strategy that learns from outcomes only: after a miss, strike later."""
    outcomes = []
    for _ in range(n):
        hit = robot.play_trial(speed, delay_ms, *POSE)
        outcomes.append(hit)
        if not hit:
            delay_ms = min(delay_ms + step_ms, 2000.0)
    return outcomes


def test_an_adaptive_strategy_keeps_hitting_on_the_wearing_robot() -> None:
    """Section IV: a strategy that moves its delay on failures keeps hitting, repetition not.

    No oracle: the strategy knows nothing of the wear, it only strikes 300 ms later after
    each miss, starting from the fresh robot's best delay (v = 0.91, the 1-D learner's speed).
    """
    robot = RobotaPhysics(7)
    d0, _ = best_delay(robot, 0.91, 0.0)
    adaptive, repeated = [], []
    for _ in range(60):
        robot.maintenance()
        adaptive.append(sum(miss_then_later(robot, 0.91, d0, 10, 300.0)))
        robot.maintenance()
        repeated.append(sum(robot.play_trial(0.91, d0, *POSE) for _ in range(10)))
    assert np.mean(adaptive) >= 6.3  # measured 7.0 (benchmark, 400 runs)
    assert np.mean(np.array(adaptive) >= 7) >= 0.4
    assert np.mean(repeated) <= 3.0  # repeating the fresh best: about 2.5


#: The MultiDonut options for the section IV runs on the wearing robot (docs/learning.md).
SECTION_IV_OPTIONS = {
    "success_half_life_trials": 0.5,
    "adaptation_retract": 0.01,
    "few_successes_cov_scale": 0.2,
    "adaptation_hole_sd": 0.1,
    "adaptation_hole_height": 0.97,
    "success_fills_holes": 0.0,
    "success_fills_holes_sd": 3.0,
}


def section_iv(seed: int, options: dict) -> tuple[int, int]:
    """Section IV on bare physics: 1-D MultiDonut trained on the Fitness Gaussian until a
    success, then 10 robot trials; and repeating that first success on a serviced robot."""
    from robota_gui.learning import MultiDonut, MultiDonutOptions, table1_fitness
    from robota_gui.learning.run_loop import (
        Execution,
        InitialPoint,
        LearningRun,
        OutcomeSource,
        Phase,
        RunSettings,
    )

    robot = RobotaPhysics(seed + 1000)
    rng = np.random.default_rng([seed, 5])
    init = [InitialPoint(x=(float(rng.random() * 2000.0),)) for _ in range(5)]
    md = MultiDonut(
        [(0.0, 2000.0)], table1_fitness(1), seed=seed, options=MultiDonutOptions(**options)
    )
    run = LearningRun(
        md,
        RunSettings(source=OutcomeSource.FITNESS_THEN_ROBOT, n_trials=10),
        execute=lambda x: Execution(robot.play_trial(0.91, float(x[0]), *POSE)),
        init=init,
    )
    run.run()
    robot_trials = [e for e in run.events if e.phase is Phase.ROBOT]
    robot.maintenance()
    first = robot_trials[0].x[0]
    repeated = sum(robot.play_trial(0.91, first, *POSE) for _ in range(10))
    return sum(bool(e.success) for e in robot_trials), repeated


def test_the_multidonut_adapts_to_the_wearing_robot_with_its_wear_options() -> None:
    """Section IV: with the wear options the learner follows the worn robot's window; with
    the paper's defaults it does about as badly as repeating its first success."""
    seeds = range(40)
    tuned = np.array([section_iv(s, SECTION_IV_OPTIONS) for s in seeds])
    plain = np.array([section_iv(s, {})[0] for s in seeds])
    assert tuned[:, 0].mean() >= 5.0  # measured 5.9 over 300 seeds (docs/simulator.md)
    assert tuned[:, 1].mean() <= 3.0  # repetition: 1.9
    assert tuned[:, 0].mean() >= tuned[:, 1].mean() + 2.5
    assert plain.mean() <= 3.0  # the defaults: 2.0


def test_the_multidonut_with_the_wear_tracker_keeps_hitting_on_the_wearing_robot() -> None:
    """Section IV with the one-way preset (a WearTracker told "later" moves the MultiDonut's
    frame): at least 7 of 10, where repeating the first success gets about 2."""
    from robota_gui.experiments.wear_sweep import ONE_WAY_PRESET_OPTIONS

    runs = np.array([section_iv(s, ONE_WAY_PRESET_OPTIONS) for s in range(40)])
    assert runs[:, 0].mean() >= 6.8  # measured 7.35 here, 7.6 over 200 more seeds
    assert np.mean(runs[:, 0] >= 7) >= 0.6  # measured 0.78
    assert runs[:, 1].mean() <= 3.0  # repetition: 1.9
    assert runs[:, 0].mean() >= runs[:, 1].mean() + 4.0


def test_wear_levels_off_so_the_worn_robot_has_a_fixed_hit_window() -> None:
    robot = RobotaPhysics(8)
    wear, delays, probs, wears = 0.0, [], [], []
    for _ in range(15):
        d, p = best_delay(robot, 0.92, wear)
        delays.append(d)
        probs.append(p)
        wears.append(wear)
        wear = robot.wear_after(wear, 0.92)
    steps = np.diff(delays)
    # The best delay moves later fast at first (about 200 ms on the first launch)...
    assert 140.0 <= steps[0] <= 260.0
    assert np.all(steps >= 0.0)
    # ...then settles: after 8 launches it moves less than 50 ms a launch, and the worn
    # robot's window stays inside the robot's 2 s delay range.
    assert np.all(steps[8:] <= 50.0), steps
    assert 600.0 <= delays[-1] - delays[0] <= 900.0
    assert delays[-1] <= 1500.0
    # Wear approaches the worn state and never passes it.
    worn = robot.params.worn_wear
    assert wears[-1] == pytest.approx(worn, rel=0.05) and max(wears) <= worn
    # The worn robot is about as hittable as the fresh one.
    assert min(probs) >= 0.8
    # The first launch adds about wear_per_launch * v^2 (harder launches wear more).
    assert robot.wear_after(0.0, 1.0) == pytest.approx(DEFAULT_WEAR_PER_LAUNCH, rel=0.2)
    assert robot.wear_after(0.0, 0.6) < 0.5 * robot.wear_after(0.0, 1.0)
    # A higher speed also compensates: the ball arrives earlier than at the same wear and v 0.9.
    worn2 = robot.wear_after(robot.wear_after(0.0, 0.92), 0.92)
    assert best_delay(robot, 1.0, worn2)[0] < best_delay(robot, 0.9, worn2)[0]


def test_maintenance_resets_wear_and_the_fresh_behaviour_returns() -> None:
    robot = RobotaPhysics(9)
    assert robot.wear == 0.0
    fresh = robot.launch(0.95).arrival_ms
    for _ in range(8):
        robot.launch(0.95)
    worn_state = robot.params.worn_wear
    rate = DEFAULT_WEAR_PER_LAUNCH * 0.95**2 / worn_state
    assert robot.wear == pytest.approx(worn_state * (1.0 - math.exp(-9 * rate)))
    worn = robot.launch(0.95)
    assert worn.arrival_ms > fresh + 600.0
    assert worn.effective_speed < 0.95 * 0.99
    robot.maintenance()
    assert robot.wear == 0.0
    assert abs(robot.launch(0.95).arrival_ms - fresh) < 100.0


def test_a_robot_without_wear_never_wears() -> None:
    robot = RobotaPhysics(10, wear_per_launch=0.0)
    for _ in range(200):
        robot.launch(1.0)
    assert robot.wear == 0.0
    assert robot.n_launches == 200


def test_a_faster_wear_rate_still_levels_off_at_the_worn_state() -> None:
    robot = RobotaPhysics(10, wear_per_launch=0.5)
    for _ in range(20):
        robot.launch(1.0)
    assert 0.0 < robot.wear <= robot.params.worn_wear


@pytest.mark.parametrize(
    ("speed", "delay_ms", "theta", "wear"),
    [
        (0.92, 300.0, POSE, 0.0),  # near the best
        (0.95, 560.0, POSE, 0.0),  # the late edge of the window
        (0.80, 400.0, POSE, 0.0),  # slow ball near the reach limit
        (0.92, 900.0, POSE, 0.02),  # worn robot, later delay
        (0.95, 260.0, (0.0, 20.5), 0.0),  # slightly off the pose
    ],
)
def test_hit_probability_matches_the_sampler(speed, delay_ms, theta, wear) -> None:
    robot = RobotaPhysics(12, wear_per_launch=0.0)
    robot.wear = wear
    truth = robot.hit_probability(speed, delay_ms, *theta)
    n = 3000
    freq = np.mean([robot.play_trial(speed, delay_ms, *theta) for _ in range(n)])
    se = math.sqrt(max(truth * (1 - truth), 0.01) / n)
    assert abs(freq - truth) < 4 * se, (truth, freq)


def test_deterministic_for_a_seed() -> None:
    def run(seed: int) -> list[tuple[float, bool]]:
        robot = RobotaPhysics(seed)
        out = []
        for i in range(30):
            flight = robot.launch(0.8 + 0.2 * (i % 3) / 2)
            out.append((flight.effective_speed, robot.is_hit(flight, 250.0, *POSE)))
        return out

    assert run(21) == run(21)
    assert run(21) != run(22)


def test_strike_duration_is_constant_speed_travel_from_rest() -> None:
    robot = RobotaPhysics()
    p = robot.params
    at_pose = robot.strike_duration_ms(*POSE)
    expected = p.strike_latency_ms + 1000.0 * (21.27 - p.rest_theta2_deg) / p.strike_speed_deg_per_s
    assert at_pose == pytest.approx(expected)
    assert robot.strike_duration_ms(p.rest_theta1_deg, p.rest_theta2_deg) == p.strike_latency_ms
    assert robot.strike_duration_ms(0.0, -105.0) > robot.strike_duration_ms(0.0, -80.0)


def test_ball_position_flies_from_the_catapult_to_the_racket_plane() -> None:
    robot = RobotaPhysics(13)
    flight = robot.launch(0.95)
    assert isinstance(flight, BallFlight) and flight.reaches_racket
    assert robot.ball_position(flight, 0.0) == (0.0, 0.0)
    x_mid, y_mid = robot.ball_position(flight, 0.5 * (flight.release_ms + flight.arrival_ms))
    assert 0.4 < x_mid < 0.6 and y_mid > 0.1
    x_end, _ = robot.ball_position(flight, flight.arrival_ms)
    assert x_end == pytest.approx(robot.params.flight_distance_m, rel=1e-6)
    short = robot.launch(0.5)
    assert not short.reaches_racket and math.isinf(short.arrival_ms)
    assert robot.ball_position(short, 5000.0) == (short.lands_at_m, 0.0)
    assert short.lands_at_m < 1.0


def test_bad_wear_rate_is_refused_in_words() -> None:
    with pytest.raises(ValueError, match="wear_per_launch"):
        RobotaPhysics(0, wear_per_launch=-0.1)
    with pytest.raises(ValueError, match="wear_per_launch"):
        RobotaPhysics(0, wear_per_launch=float("nan"))
    with pytest.raises(ValueError, match="worn_wear"):
        RobotaPhysics(0, params=PhysicsParams(worn_wear=0.0))
