"""Learning quality, two parts, every learner and peer on the same seeds in one run.

1. The noise-free Table I oracle (section III): Measure 1 (trials to 10 successes) and the
   success rate of the 10 trials after the 10th success.
2. Section IV on every wear model of the simulator (docs/simulator.md): train on the Fitness
   Gaussian until a proposed success, then 10 trials on the wearing robot (bare physics);
   successes of 10, mean ± standard error, the tuned and the held-out wear models in separate
   tables, and the issue-16 targets for the robust adaptive mode with how far each is missed.

Run: python benchmarks/bench_learning_quality.py [--seeds 200] [--part oracle wear]
     [--workers 2] [--dask tcp://HOST:PORT] [--models ...] [--learners ...] [--csv PATH]
     [--option NAME=VALUE ...] [--wear-scale X]  (the robust mode's options; the wear rate)
     python benchmarks/bench_learning_quality.py --part wear --from-csv A.csv B.csv
       (the tables of cells written before with --csv; a later file's cell replaces an earlier
       one's with the same model, learner and seed: every cell is deterministic, so a learner
       re-run alone on the same seeds joins the others' cells)
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from robota_gui.experiments.peers import Peer, make_peer
from robota_gui.experiments.sweep_executor import map_cells
from robota_gui.experiments.wear_sweep import (
    ROBUST_ADAPT_OPTIONS,
    UNTOLD_PEERS,
    CellResult,
    Learner,
    paired_margin,
    read_results,
    scores,
    sweep,
)
from robota_gui.learning import MultiDonut, MultiDonutOptions, measure1, measure2, table1_fitness
from robota_gui.learning.metrics import success_rate_after
from robota_gui.learning.oracles import TABLE1_BOUNDS_1D, TABLE1_BOUNDS_2D
from robota_gui.robot.physics import HELD_OUT_WEAR_MODELS, TUNED_WEAR_MODELS, WearModel

N_INITIAL = 5
MAX_TRIALS = 2000
#: Learners of the Table I part (the robust mode only differs from the defaults on a robot's
#: outcomes, so on the oracle it is the defaults; it is listed to say so).
ORACLE_LEARNERS = (
    "multidonut",
    "multidonut-robust",
    "uniform-random",
    Peer.GRID_THOMPSON.value,
    Peer.GP_THOMPSON.value,
    Peer.GP_EXPECTED.value,
)
#: Wear models left out unless named with --models: in the 4-D space pose-drift needs, no
#: learner finds a success on the Fitness Gaussian (θ SD 1° over the joints' whole range) within
#: the 400 training trials, so there are no robot trials to score, at 20 s a cell.
NOT_SCORED = (WearModel.POSE_DRIFT,)
#: Issue-16 targets for the robust mode.
TARGET_WEARING = 7.0
TARGET_NOT_WEARING = 7.5
TARGET_M1_RATIO = 1.3
TARGET_AFTER_10TH = 0.9


def _oracle_learner(name: str, dims: int, seed: int):
    fg = table1_fitness(dims)
    bounds = TABLE1_BOUNDS_1D if dims == 1 else TABLE1_BOUNDS_2D
    if name == "multidonut":
        return MultiDonut(bounds=bounds, fitness=fg, seed=seed)
    if name == "multidonut-robust":
        return MultiDonut(
            bounds=bounds, fitness=fg, seed=seed, options=MultiDonutOptions(**ROBUST_ADAPT_OPTIONS)
        )
    return make_peer(name, bounds, fg, seed)


def oracle_run(cell: tuple[str, int, int]) -> np.ndarray:
    """Outcomes of one run: 5 uniform random points, then the learner until 10 trials after
    the 10th success (or MAX_TRIALS)."""
    name, dims, seed = cell
    fg = table1_fitness(dims)
    bounds = TABLE1_BOUNDS_1D if dims == 1 else TABLE1_BOUNDS_2D
    lo, hi = np.array(bounds).T
    if name == "uniform-random":
        rng = np.random.default_rng(20_000 + seed)
        return fg.is_success(lo + rng.random((MAX_TRIALS, dims)) * (hi - lo))
    learner = _oracle_learner(name, dims, seed)
    init_rng = np.random.default_rng(10_000 + seed)
    outcomes: list[bool] = []
    n_successes = 0
    tenth_at = None
    for t in range(MAX_TRIALS):
        x = lo + init_rng.random(dims) * (hi - lo) if t < N_INITIAL else learner.ask()
        ok = bool(fg.is_success(x)[0])
        learner.tell(x, ok)
        outcomes.append(ok)
        n_successes += ok
        if tenth_at is None and n_successes == 10:
            tenth_at = t
        if tenth_at is not None and t >= tenth_at + 10:
            break
    return np.array(outcomes)


def summarise_oracle(name: str, runs: list[np.ndarray]) -> float:
    m1 = np.array([np.nan if (m := measure1(r)) is None else m for r in runs], dtype=float)
    after = np.array([success_rate_after(r, 10, 10) for r in runs])
    m2 = np.array([measure2(r) for r in runs])
    q1, med, q3 = np.nanpercentile(m1, [25, 50, 75])
    print(
        f"  {name:<20} Measure 1 median {med:6.1f}  IQR [{q1:.1f}, {q3:.1f}]  "
        f"mean {np.nanmean(m1):6.1f}  never {int(np.isnan(m1).sum())}/{len(runs)}  "
        f"after 10th {100 * np.nanmean(after):5.1f} %  "
        f"Measure 2 {100 * np.nanmean(m2):5.1f} %"
    )
    return float(med)


def part_oracle(args: argparse.Namespace) -> None:
    print(
        f"\n## Table I oracle (noise-free), {N_INITIAL} uniform random initial points counted "
        f"as trials, {args.seeds} seeds"
    )
    for dims in (1, 2):
        t0 = time.perf_counter()
        cells = [(n, dims, s) for n in ORACLE_LEARNERS for s in range(args.seeds)]
        runs = list(map_cells(oracle_run, cells, workers=args.workers, dask=args.dask))
        print(f"{dims}-D ({time.perf_counter() - t0:.1f} s)")
        medians = {}
        for i, name in enumerate(ORACLE_LEARNERS):
            medians[name] = summarise_oracle(name, runs[i * args.seeds : (i + 1) * args.seeds])
        robust_after = np.nanmean(
            [
                success_rate_after(r, 10, 10)
                for r in runs[args.seeds : 2 * args.seeds]  # multidonut-robust
            ]
        )
        best_peer = min(v for k, v in medians.items() if k not in ("multidonut-robust",))
        ratio = medians["multidonut-robust"] / best_peer
        verdict = "met" if ratio <= TARGET_M1_RATIO else f"missed by {ratio - TARGET_M1_RATIO:.2f}"
        print(
            f"  target: robust Measure 1 within {TARGET_M1_RATIO}x of the best peer's "
            f"({best_peer:.1f}): {ratio:.2f}x, {verdict}; success after the 10th "
            f"{robust_after:.3f} (target {TARGET_AFTER_10TH}: "
            f"{'met' if robust_after >= TARGET_AFTER_10TH else 'missed'})"
        )


def part_wear(args: argparse.Namespace) -> None:
    if args.from_csv:
        merged: dict[tuple[str, str, int], CellResult] = {}
        for path in args.from_csv:
            merged.update({(r.model, r.learner, r.seed): r for r in read_results(path)})
        results = list(merged.values())
        learners = args.learners or [
            m.value for m in Learner if any(r.learner == m for r in results)
        ]
        models = args.models or [m.value for m in WearModel if any(r.model == m for r in results)]
        results = [r for r in results if r.learner in learners and r.model in models]
        all_seeds = sorted({r.seed for r in results})
        source = f"{len(results)} cells read from {', '.join(args.from_csv)}"
        seeds = range(all_seeds[0], all_seeds[-1] + 1)
    else:
        learners = args.learners or [m.value for m in Learner]
        models = args.models or [m.value for m in WearModel if m not in NOT_SCORED]
        seeds = range(args.seed0, args.seed0 + args.seeds)
        t0 = time.perf_counter()
        results = list(
            sweep(
                models,
                learners,
                seeds,
                workers=args.workers,
                dask=args.dask,
                options=dict(args.option),
                wear_scale=args.wear_scale,
            )
        )
        source = f"{len(results)} cells, {time.perf_counter() - t0:.0f} s, {args.workers} worker(s)"
        if args.option or args.wear_scale != 1.0:
            source += f"; robust mode's options {dict(args.option)}, wear rate x{args.wear_scale:g}"
    sc = scores(results)
    print(
        f"\n## Section IV on every wear model: successes in the 10 robot trials after "
        f"training, mean ± standard error, seeds {seeds.start}-{seeds.stop - 1} ({source})"
    )
    for title, subset in (("tuned", TUNED_WEAR_MODELS), ("held out", HELD_OUT_WEAR_MODELS)):
        shown = [m for m in subset if m.value in models]
        if not shown:
            continue
        print(f"\n### {title} wear models\n")
        print("| learner | " + " | ".join(m.value for m in shown) + " |")
        print("| --- |" + " --- |" * len(shown))
        for lrn in learners:
            cells = [sc.get((m.value, lrn)) for m in shown]
            text = [f"{c.mean:.2f} ± {c.se:.2f}" if c else "–" for c in cells]
            print(f"| {lrn} | " + " | ".join(text) + " |")
        if Learner.ROBUST.value in learners:
            print(f"\nTargets for {Learner.ROBUST.value} ({title}):\n")
            for m in shown:
                _print_targets(results, sc, m, learners)
        _print_claims(results, sc, shown, learners)
    if args.csv and not args.from_csv:
        with open(args.csv, "w", encoding="utf-8") as f:
            f.write("model,learner,seed,n_successes,n_training,outcomes\n")
            for r in results:
                f.write(
                    f"{r.model},{r.learner},{r.seed},{r.n_successes},{r.n_training},{r.outcomes}\n"
                )
        print(f"\ncells written to {args.csv}")


def _print_claims(results, sc, shown, learners) -> None:
    """Section IV's claims, holds / does not hold, per wear model."""
    need = (Learner.DEFAULTS.value, Learner.REPEAT_FIRST.value)
    if not all(n in learners for n in need):
        return
    md_names = [n for n in (Learner.DEFAULTS.value, Learner.ROBUST.value) if n in learners]
    print("\nSection IV claims (holds / does not hold):\n")
    print("| wear model | claim | learner | holds | figures |")
    print("| --- | --- | --- | --- | --- |")
    for m in shown:
        rep = sc[(m.value, Learner.REPEAT_FIRST.value)]
        reps = [r for r in results if r.model == m.value and r.learner == Learner.REPEAT_FIRST]
        after4 = float(np.mean([r.outcomes[4:].count("H") for r in reps]))
        print(
            f"| {m.value} | repeating the first success stops hitting after about 4 "
            f"| repeat-first-success | {'holds' if after4 <= 0.5 else 'does not hold'} "
            f"| {after4:.2f} hits per run after the 4th trial; {rep.mean:.2f} of 10 |"
        )
        for name in md_names:
            s_ = sc[(m.value, name)]
            in_range = 5.0 <= s_.mean <= 8.0
            print(
                f"| {m.value} | scores about 6 of 10 (5–8) | {name} "
                f"| {'holds' if in_range else 'does not hold'} "
                f"| {s_.mean:.2f} ± {s_.se:.2f} |"
            )
            margin, se = paired_margin(results, m.value, name, Learner.REPEAT_FIRST.value)
            beats = margin > 2 * se
            print(
                f"| {m.value} | beats repeating the first success | {name} "
                f"| {'holds' if beats else 'does not hold'} "
                f"| {margin:+.2f} (paired SE {se:.2f}) |"
            )


def _print_targets(results, sc, model: WearModel, learners) -> None:
    robust = sc[(model.value, Learner.ROBUST.value)]
    target = TARGET_NOT_WEARING if model is WearModel.NONE else TARGET_WEARING
    gap = robust.mean - target
    level = "met" if gap >= 0 else f"missed by {-gap:.2f}"
    peers = [p.value for p in UNTOLD_PEERS if p.value in learners]
    line = f"- {model.value}: {robust.mean:.2f} (target ≥ {target}: {level})"
    if peers:
        best = max(peers, key=lambda p: sc[(model.value, p)].mean)
        line += f"; best peer {best} {sc[(model.value, best)].mean:.2f}, " + _ahead(
            results, model, best
        )
    if Learner.PRESET.value in learners:
        line += "; over the preset told the direction, " + _ahead(results, model, Learner.PRESET)
    print(line)


def _ahead(results, model: WearModel, peer: str) -> str:
    margin, se = paired_margin(results, model.value, Learner.ROBUST.value, peer)
    if not math.isfinite(se):
        return f"paired margin {margin:+.2f} (one seed: no standard error)"
    verdict = (
        "ahead by more than 2 SE"
        if margin > 2 * se
        else f"NOT ahead by 2 SE (short by {2 * se - margin:.2f})"
    )
    return f"paired margin {margin:+.2f} (SE {se:.2f}): {verdict}"


def _option(text: str) -> tuple[str, float]:
    name, _, value = text.partition("=")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=NUMBER, got {text!r}") from None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=200)
    parser.add_argument("--seed0", type=int, default=0, help="first seed of the wear part")
    parser.add_argument("--part", nargs="+", default=["oracle", "wear"])
    parser.add_argument("--models", nargs="+", default=None)
    parser.add_argument("--learners", nargs="+", default=None)
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--dask", default=None, metavar="tcp://HOST:PORT")
    parser.add_argument("--csv", default=None, metavar="PATH", help="write every cell here")
    parser.add_argument(
        "--from-csv", nargs="+", default=None, metavar="PATH", help="tables of cells written before"
    )
    parser.add_argument(
        "--option",
        type=_option,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override one of the robust mode's options (wear part), e.g. track_plan=0",
    )
    parser.add_argument(
        "--wear-scale",
        type=float,
        default=1.0,
        help="every robot's wear rate over the simulator's default (wear part)",
    )
    args = parser.parse_args()
    if "oracle" in args.part:
        part_oracle(args)
    if "wear" in args.part:
        part_wear(args)


if __name__ == "__main__":
    main()
