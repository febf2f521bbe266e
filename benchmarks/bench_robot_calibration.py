"""Prints the simulated Robota's calibration table: paper target vs what the model measures.

Run: python benchmarks/bench_robot_calibration.py [--trials N]. Takes a few seconds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robota_gui.robot.physics import (
    DEFAULT_WEAR_PER_LAUNCH,
    HITTING_THETA1_DEG,
    HITTING_THETA2_DEG,
    RobotaPhysics,
)

POSE = (HITTING_THETA1_DEG, HITTING_THETA2_DEG)


def human_like_play(n_trials: int, seed: int, wear_per_launch: float, per_subject: int = 20):
    """v ~ N(0.81, 0.24^2) clipped, dT ~ N(695, 637^2) ms truncated at 0, arm at the pose."""
    robot = RobotaPhysics(seed, wear_per_launch)
    rng = np.random.default_rng(seed + 1)
    speeds, delays, hits = [], [], []
    for i in range(n_trials):
        if i % per_subject == 0:
            robot.maintenance()  # a new subject starts on a serviced robot
        v = float(np.clip(rng.normal(0.81, 0.24), 0.0, 1.0))
        d = rng.normal(695.0, 637.0)
        while d < 0:
            d = rng.normal(695.0, 637.0)
        speeds.append(v)
        delays.append(float(d))
        hits.append(robot.play_trial(v, d, *POSE))
    return np.array(speeds), np.array(delays), np.array(hits)


def best_delay_ms(robot: RobotaPhysics, speed: float, wear: float) -> tuple[float, float]:
    grid = np.arange(0.0, 2001.0, 10.0)
    probs = [robot.hit_probability(speed, d, *POSE, wear=wear) for d in grid]
    i = int(np.argmax(probs))
    return float(grid[i]), float(probs[i])


def repeated_strategy(seed: int, n_runs: int) -> tuple[float, float, float, int]:
    """Fig 3: 8 starting points, each repeated 7 times from a fresh robot, n_runs times."""
    robot = RobotaPhysics(seed)
    starts = []
    for v in (0.9, 0.95, 1.0):
        d, _ = best_delay_ms(robot, v, 0.0)
        starts += [(v, d), (v, d + 200.0)]
    starts += [(0.85, 300.0), (0.92, 800.0)]  # the last one fails on a fresh robot
    hits = np.zeros((len(starts), n_runs, 7), bool)
    for i, (v, d) in enumerate(starts):
        for r in range(n_runs):
            robot.maintenance()
            for k in range(7):
                hits[i, r, k] = robot.play_trial(v, d, *POSE)
    runs = []
    for seq in hits.reshape(-1, 7):
        run = longest = 0
        for h in seq:
            run = run + 1 if h else 0
            longest = max(longest, run)
        runs.append(longest)
    late = hits[:7, :, 5:].mean()  # repeats 6 and 7 of the starts that hit when fresh
    first = hits[:7, :, 0].mean()
    return float(first), float(late), float(np.mean(np.array(runs) >= 5)), max(runs)


def oracle_adaptive(seed: int, speed: float, n_warmup: int, n_trials: int, n_runs: int):
    """Upper bound: the best dT for the current wear (from the ground truth), v fixed."""
    scores = []
    robot = RobotaPhysics(seed)
    for _ in range(n_runs):
        robot.maintenance()
        for _ in range(n_warmup):
            robot.launch(speed)
        n_hits = 0
        for _ in range(n_trials):
            d, _ = best_delay_ms(robot, speed, robot.wear)
            n_hits += robot.play_trial(speed, d, *POSE)
        scores.append(n_hits)
    return float(np.mean(scores)), int(np.min(scores)), float(np.mean(np.array(scores) >= 7))


def outcome_adaptive(seed: int, speed: float, step_ms: float, n_trials: int, n_runs: int):
    """Realistic: from the fresh best dT, strike `step_ms` later after each miss (no wear
    knowledge); against repeating the fresh best. Mean hits, P(>= 7), repetition's mean."""
    robot = RobotaPhysics(seed)
    d0, _ = best_delay_ms(robot, speed, 0.0)
    scores, repeated = [], []
    for _ in range(n_runs):
        robot.maintenance()
        d, n_hits = d0, 0
        for _ in range(n_trials):
            hit = robot.play_trial(speed, d, *POSE)
            n_hits += hit
            if not hit:
                d = min(d + step_ms, 2000.0)
        scores.append(n_hits)
        robot.maintenance()
        repeated.append(sum(robot.play_trial(speed, d0, *POSE) for _ in range(n_trials)))
    return (
        float(np.mean(scores)),
        float(np.mean(np.array(scores) >= 7)),
        float(np.mean(repeated)),
    )


def wear_track(speed: float, n: int) -> tuple[list[float], list[float], list[float]]:
    """Wear, best dT and its P(hit) before each of n launches at one speed."""
    robot = RobotaPhysics(0)
    wear, wears, delays, probs = 0.0, [], [], []
    for _ in range(n):
        d, p = best_delay_ms(robot, speed, wear)
        wears.append(wear)
        delays.append(d)
        probs.append(p)
        wear = robot.wear_after(wear, speed)
    return wears, delays, probs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=20000, help="human-like trials")
    args = parser.parse_args()
    t0 = time.perf_counter()
    rows: list[tuple[str, str, str]] = []

    v, d, h = human_like_play(args.trials, 1, 0.0)
    rows.append(("human-like play, hit rate (no wear)", "0.20 (53/266)", f"{h.mean():.3f}"))
    rows.append(("  hits: speed mean (SD)", "0.91 (0.08)", f"{v[h].mean():.3f} ({v[h].std():.3f})"))
    rows.append(("  hits: dT mean (SD) ms", "298 (325)", f"{d[h].mean():.0f} ({d[h].std():.0f})"))
    vw, dw, hw = human_like_play(args.trials, 1, DEFAULT_WEAR_PER_LAUNCH)
    rows.append(
        (
            "  same, wearing robot, serviced every 20",
            "(for the record)",
            f"{hw.mean():.3f}; v {vw[hw].mean():.2f}; dT {dw[hw].mean():.0f} ({dw[hw].std():.0f})",
        )
    )
    slow = RobotaPhysics(2, 0.0)
    n_slow = sum(slow.play_trial(0.6, dd, *POSE) for dd in np.linspace(0, 2000, 4000))
    rows.append(("slow launches (v = 0.6), hits", "never", f"{n_slow} of 4000"))
    robot = RobotaPhysics(3)
    d0, p0 = best_delay_ms(robot, 0.95, 0.0)
    off = max(
        robot.hit_probability(0.95, dd, t1, t2, wear=0.0)
        for dd in np.arange(0, 2000, 20.0)
        for t1, t2 in ((0.0, 16.27), (5.0, 21.27), (-20.0, 0.0))
    )
    rows.append(("arm 5 deg or more off the pose, P(hit)", "never", f"{off:.2e}"))
    rows.append(
        ("best fixed strategy, fresh (v 0.95)", "often, not always", f"{p0:.3f} at dT {d0:.0f} ms")
    )
    first, late, frac5, longest = repeated_strategy(4, 40)
    rows.append(
        (
            "one strategy repeated 7x (Fig 3), 8 starts",
            "no hit after ~4",
            f"success starts: repeat 1 {first:.2f}, repeats 6-7 {late:.3f}",
        )
    )
    rows.append(
        ("  runs of >= 5 hits (all starts)", "none", f"{frac5:.3f} of runs; longest {longest}")
    )
    for step in (200.0, 300.0):
        mean, frac, rep = outcome_adaptive(5, 0.91, step, 10, 400)
        rows.append(
            (
                f"adaptive (after a miss +{step:.0f} ms, v 0.91), 10 from fresh",
                ">= 7 of 10 (paper 5-8)",
                f"mean {mean:.2f}, P(>=7) {frac:.2f}; repeating the fresh best {rep:.2f}",
            )
        )
    mean, lo, frac = oracle_adaptive(5, 0.91, 0, 10, 100)
    rows.append(
        (
            "  upper bound: oracle dT for the wear, 10 from fresh",
            "-",
            f"mean {mean:.2f}, min {lo}, P(>=7) {frac:.2f}",
        )
    )
    wears, delays, probs = wear_track(0.92, 15)
    steps = np.diff(delays)
    rows.append(
        (
            "wear levels off (v 0.92): best dT steps, ms",
            "worn regime in a handful",
            " ".join(f"{x:.0f}" for x in steps[:10]) + f" ... {steps[-1]:.0f}",
        )
    )
    rows.append(
        (
            "  wear before launches 1, 5, 15; best P min",
            "-",
            f"{wears[0]:.4f}, {wears[4]:.4f}, {wears[-1]:.4f}; {min(probs):.3f}",
        )
    )
    robot = RobotaPhysics(6)
    for _ in range(10):
        robot.launch(1.0)
    worn = robot.wear
    robot.maintenance()
    rows.append(("maintenance", "resets wear", f"{worn:.3f} -> {robot.wear:.3f}"))
    robot = RobotaPhysics(7, 0.0)  # no wear: every trial has the same ground truth
    d_ref = 300.0
    n = 20000
    mc = sum(robot.play_trial(0.92, d_ref, *POSE) for _ in range(n))
    truth = robot.hit_probability(0.92, d_ref, *POSE)
    rows.append(("hit_probability vs Monte Carlo", "agree", f"{truth:.3f} vs {mc / n:.3f} (n {n})"))

    width = max(len(r[0]) for r in rows)
    twidth = max(len(r[1]) for r in rows)
    print(f"{'property':<{width}}  {'target (paper)':<{twidth}}  measured")
    for name, target, measured in rows:
        print(f"{name:<{width}}  {target:<{twidth}}  {measured}")
    print(f"({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
