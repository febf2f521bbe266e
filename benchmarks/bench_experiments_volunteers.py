"""Calibration of the simulated volunteers against the paper's human data (section II-B,
Table I): many 13 × 20 cohorts on bare physics, the experiments' 13 × 20 cohort on a virtual
clock, plus one short cohort through the real teleop path (its wall time per trial and its
statistics).

    python benchmarks/bench_experiments_volunteers.py [--cohorts 20] [--teleop-subjects 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from robota_gui.experiments.session_stats import compare_with_paper, decided_trials, table1
from robota_gui.experiments.volunteers import (
    make_profiles,
    physics_subjects,
    record_virtual_sessions,
    record_volunteer_sessions,
)
from robota_gui.storage import SessionStore


def _report(title: str, records) -> None:
    t = decided_trials(records)
    print(f"{title}: {t.n} decided trials, {t.n_hits} hits ({t.hit_rate:.1%}; paper 19.9 %)")
    for c in compare_with_paper(table1(t), t.hit_rate):
        flag = "ok " if c.is_within else "OFF"
        print(
            f"  {flag} {c.what:22s} ours {c.ours:9.3f}  paper {c.paper:9.3f}  (± {c.tolerance:g})"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cohorts", type=int, default=20)
    parser.add_argument("--teleop-subjects", type=int, default=3)
    parser.add_argument("--time-scale", type=float, default=4.0)
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    records, per_block = [], np.zeros(4)
    for seed in range(args.cohorts):
        for s in physics_subjects(13, 20, seed):
            records += s.trials
            hits = [t.outcome == "hit" for t in s.trials]
            per_block += [np.mean(hits[i : i + 5]) for i in range(0, 20, 5)]
    _report(f"bare physics, {args.cohorts} cohorts of 13 × 20", records)
    print("  hit rate by block of 5 trials:", np.round(per_block / (13 * args.cohorts), 3))
    print(f"  ({time.perf_counter() - t0:.1f} s)")

    with tempfile.TemporaryDirectory() as root:
        # The experiments' volunteers: the same model on the simulator's firmware on a
        # virtual clock (issue 25), 13 × 20 as the paper, seed 0.
        store = SessionStore(root)
        t1 = time.perf_counter()
        list(record_virtual_sessions(store, make_profiles(13, seed=0), 20))
        wall = time.perf_counter() - t1
        virtual = [t for s in store.list() for t in store.load(s.session_id).trials]
        _report("virtual clock (the experiments' volunteers), 13 × 20", virtual)
        print(f"  wall {wall:.1f} s for {len(virtual)} trials")

    with tempfile.TemporaryDirectory() as root:
        store = SessionStore(root)
        t1 = time.perf_counter()
        profiles = make_profiles(args.teleop_subjects, seed=0)
        list(record_volunteer_sessions(store, profiles, 20, time_scale=args.time_scale))
        wall = time.perf_counter() - t1
        loaded = [store.load(s.session_id) for s in store.list()]
        all_trials = [t for x in loaded for t in x.trials]
        _report(f"teleop path, {args.teleop_subjects} × 20, time scale {args.time_scale:g}",
                all_trials)  # fmt: skip
        n = len(all_trials)
        print(
            f"  wall {wall:.1f} s for {n} trials (aborted included): {1000 * wall / n:.0f} ms/trial"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
