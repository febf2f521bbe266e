"""Section IV on the wear family (issue 28; docs/simulator.md, "The wear family"): every learner
and peer on the same instance seeds, the tuned instances (seeds 0-999) and the held-out ones
(1000-1999) apart, in 2-D and 4-D, beside the named wear models. Successes in the 10 robot
trials after training, mean ± standard error over the runs whose training found a success; a
training phase with no success in 300 trials is a defect, counted apart (never a 0). Then the
issue-28 targets for the robust mode with how far each is missed.

Run: python benchmarks/bench_wear_family.py [--seeds 6] [--dims delay,speed all]
     [--learners ...] [--named MODEL ...] [--named-4d MODEL ...] [--workers 2]
     [--dask tcp://HOST:PORT] [--csv PATH]
     (--seeds 200 is the issue's sweep; the default is about 10 minutes on a quiet 2-core
     machine with 2 workers)
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time

from robota_gui.experiments.wear_family_sweep import (
    FAMILY,
    UNTOLD_PEERS,
    FamilyLearner,
    FamilyResult,
    GroupScore,
    family_cells,
    group_scores,
    named_cells,
    paired_margin,
    sweep,
)
from robota_gui.learning.blas import one_blas_thread
from robota_gui.robot.physics import HELD_OUT_WEAR_MODELS, TUNED_WEAR_MODELS, WearModel
from robota_gui.robot.wear_family import Split

DIMS_TITLE = {"delay,speed": "2-D (ΔT, v)", "all": "4-D (ΔT, v, θ1, θ2)"}
#: Issue-28 targets for the robust mode on the held-out instances, and on `none` in 2-D.
TARGET_HELD_OUT = 6.5
TARGET_GAP_TO_TOLD = 1.5
TARGET_NOT_WEARING = 9.0
#: Named models beside the family by default: in 2-D all but pose-drift (which needs the joints);
#: in 4-D the one that moves the joints, and the robot that does not wear.
NAMED_2D = tuple(
    m.value for m in (*TUNED_WEAR_MODELS, *HELD_OUT_WEAR_MODELS) if m is not WearModel.POSE_DRIFT
)
NAMED_4D = (WearModel.NONE.value, WearModel.POSE_DRIFT.value)


def _cell(gs: GroupScore | None) -> str:
    if gs is None:
        return "–"
    s = gs.score
    text = (
        "no run trained"
        if s.n == 0
        else f"{s.mean:.2f} ± {s.se:.2f}"
        if s.n > 1
        else f"{s.mean:.2f}"
    )
    if gs.n_defects:
        text += f" ({gs.n_defects}/{gs.n_runs} defects)"
    return text


def _table(sc, groups: list[tuple[str, str, str]], titles: list[str], learners: list[str]) -> None:
    print("| learner | " + " | ".join(titles) + " |")
    print("| --- |" + " --- |" * len(groups))
    for lrn in learners:
        print(f"| {lrn} | " + " | ".join(_cell(sc.get((g, lrn))) for g in groups) + " |")


def _targets(
    results: list[FamilyResult], sc, group: tuple[str, str, str], learners: list[str]
) -> None:
    robust = FamilyLearner.ROBUST.value
    if robust not in learners or (group, robust) not in sc:
        return
    mine = sc[(group, robust)].score
    model, split, dims = group
    if model == FAMILY and split == Split.HELD_OUT:
        target, name = TARGET_HELD_OUT, f"family held out, {DIMS_TITLE[dims]}"
    elif model == WearModel.NONE and dims == "delay,speed":
        target, name = TARGET_NOT_WEARING, "not wearing, 2-D"
    else:
        return
    gap = mine.mean - target
    parts = [
        f"{mine.mean:.2f} (target ≥ {target}: {'met' if gap >= 0 else f'missed by {-gap:.2f}'})"
    ]
    all_ahead = True
    for peer in (p.value for p in UNTOLD_PEERS if p.value in learners):
        m, se = paired_margin(results, group, robust, peer)
        all_ahead = all_ahead and math.isfinite(se) and m > 2 * se
        if not math.isfinite(m):
            parts.append(f"vs {peer}: no seed where both trained")
        elif not math.isfinite(se):
            parts.append(f"vs {peer} {m:+.2f} (one seed: no SE)")
        elif m <= 2 * se:
            parts.append(
                f"vs {peer} {m:+.2f} (SE {se:.2f}): NOT ahead by 2 SE, short by {2 * se - m:.2f}"
            )
    if FamilyLearner.CLAIRVOYANT.value in learners and model == FAMILY:
        told = sc[(group, FamilyLearner.CLAIRVOYANT.value)].score.mean
        behind = told - mine.mean
        verdict = (
            "met"
            if behind <= TARGET_GAP_TO_TOLD
            else f"missed by {behind - TARGET_GAP_TO_TOLD:.2f}"
        )
        parts.append(
            f"{behind:.2f} behind the told learner (target ≤ {TARGET_GAP_TO_TOLD}: {verdict})"
        )
    if model == FAMILY:
        verdict = "met" if all_ahead else "NOT met (or not measurable: see above)"
        parts.append(f"ahead of every untold peer by more than 2 SE: {verdict}")
    print(f"- {name}: " + "; ".join(parts))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--seeds", type=int, default=6, help="instance seeds per split (issue: 200)"
    )
    parser.add_argument("--dims", nargs="+", default=["delay,speed", "all"])
    parser.add_argument("--learners", nargs="+", default=[m.value for m in FamilyLearner])
    parser.add_argument("--named", nargs="*", default=list(NAMED_2D), help="named models in 2-D")
    parser.add_argument("--named-4d", nargs="*", default=list(NAMED_4D), help="named models in 4-D")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--dask", default=None, metavar="tcp://HOST:PORT")
    parser.add_argument("--csv", default=None, metavar="PATH", help="write every cell here")
    args = parser.parse_args()
    one_blas_thread()
    learners = list(args.learners)
    cells = family_cells(args.dims, list(Split), learners, args.seeds)
    for dims in args.dims:
        named = args.named if dims == "delay,speed" else args.named_4d
        cells += named_cells(named, [dims], learners, args.seeds)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    results = list(sweep(cells, workers=args.workers, dask=args.dask))
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    sc = group_scores(results)
    print(
        f"# The wear family: successes in the 10 robot trials after training, mean ± SE over the "
        f"runs that trained\n\n{len(results)} cells, {args.seeds} instance seeds per split "
        f"(tuned: 0-{args.seeds - 1}, held out: 1000-{999 + args.seeds}), "
        f"{wall:.0f} s, {args.workers} worker(s), one BLAS thread, load {load0:.1f} → {load1:.1f} "
        f"on {os.cpu_count()} cores"
    )
    fam = [(FAMILY, split.value, d) for d in args.dims for split in Split]
    print("\n## The family, tuned and held out\n")
    _table(sc, fam, [f"{DIMS_TITLE[d]} {s}" for _, s, d in fam], learners)
    for dims in args.dims:
        named = args.named if dims == "delay,speed" else args.named_4d
        groups = [
            (m, s, d)
            for (m, s, d) in sorted({(r.model, r.split, r.dims) for r in results})
            if d == dims and m != FAMILY
        ]
        order = {m: i for i, m in enumerate(named)}
        groups.sort(key=lambda g: (g[1] != Split.TUNED.value, order.get(g[0], 99)))
        if groups:
            title = f"Named wear models beside them, {DIMS_TITLE[dims]}, seeds 0-{args.seeds - 1}"
            print(f"\n## {title}\n")
            _table(sc, groups, [f"{m} ({s})" for m, s, _ in groups], learners)
    n_def = {lrn: sum(r.defect for r in results if r.learner == lrn) for lrn in learners}
    print(
        "\nDefects (training with no Fitness Gaussian success in 300 trials), over all cells: "
        + ", ".join(f"{k} {v}" for k, v in n_def.items() if v)
        if any(n_def.values())
        else "\nNo training phase went without a success."
    )
    print(f"\n## Targets for {FamilyLearner.ROBUST.value} (issue 28)\n")
    for g in sorted({group for (group, _) in sc}):
        _targets(results, sc, g, learners)
    if args.csv:
        with open(args.csv, "w", encoding="utf-8", newline="") as f:
            w = csv.writer(f)
            w.writerow(
                [
                    "model",
                    "dims",
                    "split",
                    "learner",
                    "seed",
                    "n_successes",
                    "n_training",
                    "defect",
                    "outcomes",
                ]
            )
            for r in results:
                w.writerow(
                    [
                        r.model,
                        r.dims,
                        r.split,
                        r.learner,
                        r.seed,
                        r.n_successes,
                        r.n_training,
                        int(r.defect),
                        r.outcomes,
                    ]
                )
        print(f"\ncells written to {args.csv}")


if __name__ == "__main__":
    main()
