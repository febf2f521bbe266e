"""Benchmarks of the session store: append+fsync latency (with and without its index entry),
100k-trial load, CSV exports of 100k rows (one session, and 1 000 small ones) and 1M rows (ten
sessions): the automatic choice of worker processes beside workers=1, in rows/s.

Run: `python benchmarks/bench_storage_trials.py [--quick]`; prints the measured figures.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import os
import resource
import statistics
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from robota_gui.storage import (
    ExportFilters,
    ExportReport,
    SessionMeta,
    SessionStore,
    csv_export,
    export_csv,
)
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line, parse_log, scan_records


def log_row(i: int) -> list:
    """Trial `i`'s row in LOG_TRIAL_COLUMNS order, as SessionWriter.append_trial writes it."""
    return [
        i,
        uuid.uuid4().hex,
        "2026-12-13T05:24:32.123Z",
        "2026-12-13T05:24:33.456Z",
        0.5 + (i % 97) / 200,
        250.0 + (i % 89),
        -50.0 + (i % 13) * 0.731,
        21.27 - (i % 7) * 0.125,
        ("hit", "miss", "miss", "aborted")[i % 4],
        "sensor",
        None if i % 4 == 3 else (i % 1000) / 1000,
        "robot timeout" if i % 4 == 3 else "",
        "",
        {"stage": "explore"} if i % 10 == 0 else {},
    ]


def _fill_log(store: SessionStore, session_id: str, n_trials: int) -> None:
    """Append `n_trials` rows in the writer's exact line format, without an fsync per row."""
    writer = store.create(SessionMeta(session_id=session_id, kind="learning", subject_id="S01"))
    writer.release()
    lines = [encode_log_line(log_row(i)) for i in range(1, n_trials + 1)]
    with open(store.folder(session_id) / LOG_FILE, "ab") as fh:
        fh.writelines(lines)
    store.close_session(session_id)


def bench_line_check(log: Path, repeats: int = 3) -> tuple[float, float]:
    """Best-of time to parse and check the same log with a CRC32 per line (schema 2) and as
    schema 1 (no checks): what the line check costs a load."""
    checked = log.read_bytes()
    records = parse_log(checked)[0]
    records[0] = {**records[0], "schema_version": 1}
    records[0].pop("line_check", None)
    plain = b"".join(encode_log_line(r, checked=False) for r in records)
    times = []
    for data in (checked, plain):
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            parsed, line_problems, _, _ = parse_log(data)
            rows, problems, _, _ = scan_records(parsed)
            best = min(best, time.perf_counter() - t0)
            problems += line_problems
            assert not problems and len(rows) == len(records) - 2, problems[:3]  # header, close
        times.append(best)
    return times[0], times[1]


def bench_append(store: SessionStore, n: int, *, with_index: bool = True) -> tuple[float, float]:
    """p50 and p99 of one trial's commit, with its index entry or (before the index) without."""
    sid = "append" if with_index else "append-no-index"
    writer = store.create(SessionMeta(session_id=sid, kind="human", subject_id="S01"))
    if not with_index:
        writer._keeper = None
    times_ms = []
    for i in range(n):
        t0 = time.perf_counter()
        writer.append_trial(
            started_at="2026-12-13T05:24:32.123Z",
            ended_at="2026-12-13T05:24:33.456Z",
            speed=0.8,
            delay_ms=300.0 + i,
            theta1_deg=0.01,
            theta2_deg=21.27,
            outcome="miss",
            outcome_source="sensor",
            fitness=0.3,
        )
        times_ms.append((time.perf_counter() - t0) * 1e3)
    writer.close()
    q = statistics.quantiles(times_ms, n=100)
    return q[49], q[98]


def bench_keep_index(store: SessionStore, n: int) -> tuple[float, float]:
    """p50 and p99 of what keeping the index entry adds to each commit (no fsync in it)."""
    writer = store.create(SessionMeta(session_id="keep", kind="human", subject_id="S01"))
    times_ms = []
    for _ in range(n):
        t0 = time.perf_counter()
        writer._keep_index()
        times_ms.append((time.perf_counter() - t0) * 1e3)
    writer.close()
    q = statistics.quantiles(times_ms, n=100)
    return q[49], q[98]


def _idle() -> float:
    return csv_export._idle_cpus()


def _load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # worker processes, once reaped
    return usage.ru_utime + usage.ru_stime


@dataclass(frozen=True)
class ExportRun:
    report: ExportReport
    how: str
    wall_s: float
    cpu_s: float  # this process
    workers_cpu_s: float  # the worker processes
    size_mb: float

    def __str__(self) -> str:
        return (
            f"{self.report.n_rows} rows from {len(self.report.session_ids)} sessions "
            f"(load + validate + write, {self.size_mb:.0f} MB): {self.wall_s:.3f} s wall, "
            f"CPU {self.cpu_s:.3f} s here + {self.workers_cpu_s:.3f} s in workers, "
            f"{self.report.n_rows / self.wall_s:,.0f} rows/s"
        )


def _bench_export(
    store: SessionStore, out: Path, workers: int | None, ids: list[str] | None = None
) -> ExportRun:
    ids = ids if ids is not None else store.session_ids()
    n_workers = csv_export._n_export_workers(store, ids, workers)
    how = "in this process" if n_workers == 1 else f"{n_workers} worker processes"
    gc.collect()
    children0 = _children_cpu_s()
    t0, cpu0 = time.perf_counter(), time.process_time()
    report = export_csv(
        store, ids, out, ExportFilters(kinds=("learning",)), overwrite=True, workers=workers
    )
    wall_s = time.perf_counter() - t0
    cpu_s = time.process_time() - cpu0  # beside the wall time: shows how much others slowed it
    assert report.ok, report.problems
    assert not report.warnings, report.warnings
    size_mb = out.stat().st_size / 1e6
    return ExportRun(report, how, wall_s, cpu_s, _children_cpu_s() - children0, size_mb)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="10x smaller sizes")
    parser.add_argument("--dir", help="folder to benchmark in (default: a temporary folder)")
    parser.add_argument("--rounds", type=int, default=2, help="export rounds of each choice")
    args = parser.parse_args(argv)
    scale = 10 if args.quick else 1
    rounds = args.rounds
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        store = SessionStore(Path(tmp) / "sessions")
        n_append = 500 // scale
        for with_index in (False, True):
            p50, p99 = bench_append(store, n_append, with_index=with_index)
            print(
                f"append+fsync of one trial ({n_append} trials, "
                f"{'with its index entry' if with_index else 'no index entry'}): "
                f"p50 {p50:.2f} ms, p99 {p99:.2f} ms"
            )
        p50, p99 = bench_keep_index(store, 10 * n_append)
        print(f"  of which the index entry alone: p50 {p50:.3f} ms, p99 {p99:.3f} ms")

        n_load = 100_000 // scale
        _fill_log(store, "big-0", n_load)
        t0 = time.perf_counter()
        session = store.load("big-0")
        load_s = time.perf_counter() - t0
        assert len(session.trials) == n_load and not session.problems, session.problems[:3]
        print(f"load a {n_load}-trial session: {load_s:.3f} s")
        checked_s, plain_s = bench_line_check(store.folder("big-0") / LOG_FILE)
        print(
            f"parse + check the {n_load}-trial log: {checked_s:.3f} s with a CRC32 per line, "
            f"{plain_s:.3f} s as schema 1 (no checks); ratio {checked_s / plain_s:.2f}"
        )
        del session  # measure the export as the CLI runs it, without 100k records alive
        gc.collect()

        out = Path(tmp) / "export.csv"

        def compare(what: str, ids: list[str], *, also: tuple[int, ...] = ()) -> ExportRun:
            """The automatic choice beside one process (and `also` those numbers of workers),
            on the same sessions, same bytes."""
            print(f"{what} (load average {_load_average()}, idle CPUs {_idle():.1f}):")
            choices = [("auto", None), ("workers=1", 1)] + [(f"workers={n}", n) for n in also]
            runs: dict[str, list[ExportRun]] = {name: [] for name, _ in choices}
            digests = set()
            for r in range(rounds):  # alternating, the best of each: others load this machine
                for name, workers in choices if r % 2 == 0 else choices[::-1]:
                    runs[name].append(_bench_export(store, out, workers, ids))
                    digests.add(hashlib.sha256(out.read_bytes()).digest())
            assert len(digests) == 1, "the exports differ"
            best = {name: min(r, key=lambda run: run.wall_s) for name, r in runs.items()}
            for name, run in best.items():
                print(f"  {name} ({run.how}), best of {rounds}: {run}")
            ratio = best["auto"].wall_s / best["workers=1"].wall_s
            print(f"  auto / workers=1 wall time: {ratio:.2f}")
            return best["workers=1"]

        compare(f"export of one {n_load}-row session", ["big-0"])
        n_small = 1000 // scale
        for k in range(n_small):
            _fill_log(store, f"small-{k:04d}", n_load // n_small)
        compare(
            f"export of {n_small} sessions x {n_load // n_small} rows",
            [f"small-{k:04d}" for k in range(n_small)],
        )
        for k in range(1, 10):
            _fill_log(store, f"big-{k}", n_load)
        big = [f"big-{k}" for k in range(10)]
        serial = compare(f"export of 10 sessions x {n_load} rows", big, also=(2,))
        report = serial.report
        t0 = time.perf_counter()
        for sid in report.session_ids:
            store.read_raw(sid)
        read_s = time.perf_counter() - t0
        print(
            f"  in one process, reading + checking the logs alone takes {read_s:.3f} s; "
            f"formatting + writing the CSV about {serial.wall_s - read_s:.3f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
