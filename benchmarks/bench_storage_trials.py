"""Benchmarks of the session store: append+fsync latency, 100k-trial load, 1M-row CSV export.

Run: `python benchmarks/bench_storage_trials.py [--quick]`; prints the measured figures.
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path

from robota_gui.storage import ExportFilters, SessionMeta, SessionStore, export_csv
from robota_gui.storage.session_store import LOG_FILE


def _fill_log(store: SessionStore, session_id: str, n_trials: int) -> None:
    """Append `n_trials` rows in the writer's exact line format, without an fsync per row."""
    writer = store.create(SessionMeta(session_id=session_id, kind="learning", subject_id="S01"))
    writer.release()
    lines = []
    for i in range(1, n_trials + 1):
        row = [  # LOG_TRIAL_COLUMNS order, as SessionWriter.append_trial writes it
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
        lines.append(json.dumps(row, separators=(",", ":")) + "\n")
    with open(store.folder(session_id) / LOG_FILE, "a", encoding="utf-8") as fh:
        fh.writelines(lines)
    store.close_session(session_id)


def bench_append(store: SessionStore, n: int) -> tuple[float, float]:
    writer = store.create(SessionMeta(session_id="append", kind="human", subject_id="S01"))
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="10x smaller sizes")
    parser.add_argument("--dir", help="folder to benchmark in (default: a temporary folder)")
    args = parser.parse_args(argv)
    scale = 10 if args.quick else 1
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        store = SessionStore(Path(tmp) / "sessions")
        n_append = 500 // scale
        p50, p99 = bench_append(store, n_append)
        print(f"append+fsync of one trial ({n_append} trials): p50 {p50:.2f} ms, p99 {p99:.2f} ms")

        n_load = 100_000 // scale
        _fill_log(store, "big-0", n_load)
        t0 = time.perf_counter()
        session = store.load("big-0")
        load_s = time.perf_counter() - t0
        assert len(session.trials) == n_load and not session.problems, session.problems[:3]
        print(f"load a {n_load}-trial session: {load_s:.3f} s")
        del session  # measure the export as the CLI runs it, without 100k records alive
        gc.collect()

        for k in range(1, 10):
            _fill_log(store, f"big-{k}", n_load)
        out = Path(tmp) / "export.csv"
        t0, cpu0 = time.perf_counter(), time.process_time()
        report = export_csv(store, None, out, ExportFilters(kinds=("learning",)))
        export_s = time.perf_counter() - t0
        export_cpu_s = time.process_time() - cpu0  # shows how much other programs slowed it
        assert report.ok, report.problems
        size_mb = out.stat().st_size / 1e6
        print(
            f"export {report.n_rows} rows from {len(report.session_ids)} sessions "
            f"(load + validate + write, {size_mb:.0f} MB): {export_s:.3f} s "
            f"(CPU {export_cpu_s:.3f} s)"
        )
        t0 = time.perf_counter()
        for sid in report.session_ids:
            store.read_raw(sid)
        read_s = time.perf_counter() - t0
        print(
            f"  of which reading + checking the logs alone takes {read_s:.3f} s; "
            f"formatting + writing the CSV about {export_s - read_s:.3f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
