"""Benchmark of listing sessions: every log parsed (before the index) against the session
index, for 1 000 and 10 000 closed sessions of 20 trials, then after one session changed.

Run: `python benchmarks/bench_session_index.py [--quick] [--trials N]`; prints the figures.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from bench_storage_trials import log_row

from robota_gui.storage import SessionMeta, SessionStore
from robota_gui.storage.session_folder import dir_mode
from robota_gui.storage.session_store import META_FILE, SAMPLES_DIR, _meta_bytes
from robota_gui.storage.trial_log import LOG_FILE, encode_log_line, log_header_bytes


def _log_bytes(n_trials: int) -> bytes:
    lines = [log_header_bytes()] + [encode_log_line(log_row(i)) for i in range(1, n_trials + 1)]
    lines.append(encode_log_line({"type": "close", "at": "2026-12-13T06:00:00.000Z"}))
    return b"".join(lines)


def _fill(root: Path, n_sessions: int, n_trials: int) -> None:
    """Closed sessions in the store's exact file formats, written without fsyncs (as an
    archive copied from another machine: no index entries yet)."""
    root.mkdir(parents=True, exist_ok=True)
    log = _log_bytes(n_trials)
    for k in range(n_sessions):
        sid = f"s{k:05d}"
        folder = root / sid
        os.mkdir(folder, dir_mode())
        os.mkdir(folder / SAMPLES_DIR, dir_mode())
        meta = SessionMeta(
            session_id=sid,
            kind="human",
            subject_id=f"S{k % 40:02d}",
            created_at=f"2026-12-{1 + k % 28:02d}T05:00:00.000Z",
        )
        (folder / META_FILE).write_bytes(_meta_bytes(meta))
        (folder / LOG_FILE).write_bytes(log)


def _time(fn, repeats: int) -> tuple[tuple[float, float], object]:
    """((median wall ms, its CPU ms), the result). The CPU time beside the wall time shows how
    much of the wall time other programs took: on a loaded machine the wall time is theirs."""
    runs, result = [], None
    for _ in range(repeats):
        t0, cpu0 = time.perf_counter(), time.process_time()
        result = fn()
        runs.append(((time.perf_counter() - t0) * 1000, (time.process_time() - cpu0) * 1000))
    runs.sort()
    return runs[len(runs) // 2], result


def _change_one(store: SessionStore, sid: str) -> None:
    with store.resume(sid) as writer:
        writer.append_trial(
            started_at="2026-12-13T07:00:00Z", ended_at="2026-12-13T07:00:01Z", speed=0.6,
            delay_ms=300.0, theta1_deg=-20.0, theta2_deg=10.0, outcome="hit",
            outcome_source="sensor",
        )  # fmt: skip


def bench(
    root: Path, n_sessions: int, n_trials: int, repeats: int
) -> dict[str, tuple[float, float]]:
    _fill(root, n_sessions, n_trials)
    store = SessionStore(root)
    figures = {}
    figures["logs"], old = _time(store._list_from_logs, 1 if n_sessions > 2000 else repeats)
    figures["first (builds the index)"], _ = _time(store.list, 1)  # builds the entries
    figures["index, new process"], new = _time(lambda: SessionStore(root).list(), repeats)
    assert new == old, "the index lists something else than the logs"
    store.list()
    _change_one(store, f"s{n_sessions // 2:05d}")
    other = SessionStore(root)
    other.list()
    _change_one(store, f"s{n_sessions // 3:05d}")  # changed by another process
    figures["index, one changed"], _ = _time(other.list, 1)
    figures["index, nothing changed"], _ = _time(other.list, repeats)
    figures["logs, one changed"], again = _time(store._list_from_logs, 1)
    assert other.list() == again
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="100 and 1 000 sessions")
    parser.add_argument("--trials", type=int, default=20, help="trials per session")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    sizes = (100, 1000) if args.quick else (1000, 10_000)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for n in sizes:
        with tempfile.TemporaryDirectory(prefix="bench-index-") as tmp:
            figures = bench(Path(tmp) / "sessions", n, args.trials, args.repeats)
        print(f"{n} sessions x {args.trials} trials:")
        for what, (wall_ms, cpu_ms) in figures.items():
            print(f"  {what:<26} {wall_ms:9.1f} ms wall, {cpu_ms:9.1f} ms CPU")
        ratio = figures["logs, one changed"][0] / figures["index, one changed"][0]
        print(f"  logs / index (one changed) {ratio:8.1f}x wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
