"""Section IV of the paper on the simulated, wearing robot: the 1-D MultiDonut trained on the
Fitness Gaussian until a success, then 10 trials on the robot, against repeating that first
success 10 times. Prints the successes in the 10 robot trials over many seeds.

    python benchmarks/bench_learn_robot.py [--seeds 100] [--wear 0.01] [--option name=value]

Why the paper's defaults score about 2 here: the simulator's hit window moves about 800 ms later
within a handful of launches before it settles (docs/simulator.md, calibrated so a repeated
strategy dies by about the fifth launch, Fig 3), while the paper's MultiDonut samples around its
old successes and digs wide holes where the window is going. `--adapt` uses the options for a
wearing robot (ADAPT_TO_WEAR_OPTIONS: a wear tracker moves the learner's frame with the window,
docs/learning.md). `--wear 0` shows what the preset costs on a robot that does not wear.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from robota_gui.experiments.baselines import repeat_point
from robota_gui.experiments.learning_session import (
    ADAPT_TO_WEAR_OPTIONS,
    LearningSession,
    LearnSettings,
)
from robota_gui.learning.run_loop import Phase
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import start_embedded_simulator


def _option(text: str) -> tuple[str, float]:
    name, _, value = text.partition("=")
    return name.strip(), float(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--init", choices=("random",), default="random")
    parser.add_argument("--dims", choices=("delay", "delay,speed"), default="delay")
    parser.add_argument("--wear", type=float, default=None, help="wear per launch (sim default)")
    parser.add_argument("--option", type=_option, action="append", default=[])
    parser.add_argument(
        "--adapt", action="store_true", help="start from ADAPT_TO_WEAR_OPTIONS (then --option)"
    )
    parser.add_argument("--verbose", action="store_true")
    args = parser.parse_args(argv)
    options = {**(ADAPT_TO_WEAR_OPTIONS if args.adapt else {}), **dict(args.option)}

    handle = start_embedded_simulator(seed=1234, realtime=False, wear_per_launch=args.wear)
    robot = SerialRobot(handle.url, timeout_s=0.5)
    robot.connect()
    md_hits: list[int] = []
    rep_hits: list[int] = []
    rep_last: list[int] = []
    training: list[int] = []
    n_untrained = 0
    per_trial_md = np.zeros(args.trials)
    per_trial_rep = np.zeros(args.trials)
    t0 = time.perf_counter()
    try:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            settings = LearnSettings(
                dims=args.dims,
                init=args.init,
                oracle="fitness-then-robot",
                n_trials=args.trials,
                seed=seed,
                options=options,
            )
            robot.maintenance()  # every run starts on a freshly serviced robot
            session = LearningSession.start(settings, None, robot)
            for _snapshot in session.steps():
                pass
            robot_events = [e for e in session.run.events if e.phase is Phase.ROBOT]
            if not robot_events:  # training never proposed a success
                n_untrained += 1
                md_hits.append(0)
                continue
            outcomes = [bool(e.success) for e in robot_events]
            md_hits.append(sum(outcomes))
            per_trial_md[: len(outcomes)] += outcomes
            training.append(sum(1 for e in session.run.events if e.phase is Phase.FITNESS))
            first = robot_events[0].x
            robot.maintenance()
            rep = repeat_point(session.executor, first, args.trials)
            rep_hits.append(rep.n_successes)
            rep_last.append(rep.last_success_trial or 0)
            per_trial_rep += [bool(o) for o in rep.outcomes]
            if args.verbose:
                print(
                    seed,
                    "md",
                    "".join("x" if o else "." for o in outcomes),
                    [round(e.x[0]) for e in robot_events],
                    "rep",
                    "".join("x" if o else "." for o in rep.outcomes),
                )
    finally:
        robot.disconnect()
        handle.close()
    elapsed = time.perf_counter() - t0
    n = len(md_hits)
    print(f"section IV, {args.dims}, {n} seeds, {args.trials} robot trials each ({elapsed:.1f} s)")
    print(f"  options: {options or 'defaults'}; wear/launch: {args.wear or 'sim default'}")
    print(
        f"  MultiDonut successes in {args.trials}: mean {statistics.mean(md_hits):.2f}, "
        f"median {statistics.median(md_hits)}, sd {statistics.pstdev(md_hits):.2f}, "
        f"min {min(md_hits)}, max {max(md_hits)}; runs >= 7: {sum(h >= 7 for h in md_hits)}"
    )
    print(
        f"  repeat first success: mean {statistics.mean(rep_hits):.2f}, "
        f"median {statistics.median(rep_hits)}, last hit at trial (mean) "
        f"{statistics.mean(rep_last):.2f}, max {max(rep_last)}"
    )
    print(
        f"  training trials on the Fitness Gaussian: mean {statistics.mean(training):.1f}; "
        f"runs that never found a success: {n_untrained}"
    )
    print("  hit rate per robot trial, MultiDonut:", np.round(per_trial_md / n, 2).tolist())
    n_rep = max(len(rep_hits), 1)
    print("  hit rate per robot trial, repeat:    ", np.round(per_trial_rep / n_rep, 2).tolist())
    print(f"  target mean >= 7: {'met' if statistics.mean(md_hits) >= 7 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
