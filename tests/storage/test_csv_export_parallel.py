"""CSV export in worker processes: the same bytes and report as in one process, problems still
block it, progress, cancelling, and the fall-back when workers cannot run."""

from __future__ import annotations

import multiprocessing
import multiprocessing.spawn
import random
import resource
import subprocess
import sys
import textwrap

import pytest

from robota_gui.storage import (
    ExportFilters,
    ExportProgress,
    ExportReport,
    csv_export,
    export_csv,
    iter_export_csv,
    read_csv,
)
from robota_gui.storage.session_store import LOG_FILE


@pytest.fixture
def four_sessions(store, make_meta, add_trial):
    """Four sessions of seeded values: quoting, discards, extras, None fitness, one pilot."""
    rng = random.Random(11)
    writer = store.create(make_meta("a", operator='Dr. "Quote", PhD', subject_id="S01"))
    add_trial(writer, 0, fitness=None, reason="")
    add_trial(writer, 1, outcome="aborted", reason="ball jammed,\nrobot reset", fitness=None)
    add_trial(writer, 2, extra={"override": "hit", "note": 'ünïcødé, "x"'}, fitness=0.1 + 0.2)
    writer.discard(2, 'volunteer said "oops"')
    writer.close()
    for sid, subject, pilot in (("b", "S02", False), ("c", "S03", True), ("d", "S02", False)):
        writer = store.create(make_meta(sid, subject_id=subject, kind="learning", pilot=pilot))
        for i in range(rng.randrange(20, 40)):
            fitness = None if rng.random() < 0.3 else rng.random()
            extra = {"k": i} if i % 5 == 0 else {}
            add_trial(writer, i, speed=rng.random(), delay_ms=rng.uniform(0, 1000),
                      fitness=fitness, extra=extra)  # fmt: skip
        writer.discard(3, "distracted")
        writer.close()
    return store


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def test_worker_processes_write_the_same_bytes_and_report(four_sessions, tmp_path):
    serial, parallel = tmp_path / "serial.csv", tmp_path / "parallel.csv"
    for filters in (ExportFilters(include_pilot=True), ExportFilters(subjects=("S02", "S01"))):
        one = export_csv(four_sessions, None, serial, filters, overwrite=True, workers=1)
        calls: list[tuple[int, int]] = []
        cpu_before = _children_cpu_s()
        two = export_csv(four_sessions, None, parallel, filters, overwrite=True, workers=2,
                         progress=lambda d, n, calls=calls: calls.append((d, n)))  # fmt: skip
        assert _children_cpu_s() > cpu_before  # worker processes really ran (and were reaped)
        assert one.ok and two.ok and one.warnings == two.warnings == ()
        assert two == ExportReport(True, parallel, one.session_ids, one.n_rows, (), (), one.skipped)
        assert parallel.read_bytes() == serial.read_bytes()
        assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    # the second round: the pilot session "c" and subject S03 are filtered out in the workers too
    assert two.skipped == (("c", "pilot session (use --include-pilot)"),)
    assert {r["session_id"] for r in read_csv(parallel)} == {"a", "b", "d"}
    assert multiprocessing.active_children() == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parallel.csv", "serial.csv", "sessions"]


def test_a_gap_in_one_session_blocks_the_parallel_export(four_sessions, tmp_path):
    log = four_sessions.folder("d") / LOG_FILE
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:4] + lines[5:]))  # one trial row vanished (hand edit)
    out = tmp_path / "x.csv"
    steps = list(iter_export_csv(four_sessions, None, out, workers=2))
    report = steps[-1]
    assert isinstance(report, ExportReport) and not report.ok and report.n_rows == 0
    assert any(p.startswith("d: trial index 5 where 4 was expected") for p in report.problems)
    assert [s.n_sessions_done for s in steps[:-1]] == [1, 2, 3, 4]
    assert all(isinstance(s, ExportProgress) for s in steps[:-1])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sessions"]  # no file, no temp file


def test_closing_the_generator_cancels_and_stops_the_workers(four_sessions, tmp_path):
    out = tmp_path / "x.csv"
    steps = iter_export_csv(four_sessions, None, out, ExportFilters(include_pilot=True), workers=2)
    first = next(steps)
    assert first == ExportProgress(1, 4, 3)  # session "a": three rows written so far
    steps.close()
    assert multiprocessing.active_children() == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sessions"]


def test_workers_that_cannot_start_fall_back_to_one_process(four_sessions, tmp_path, monkeypatch):
    serial = tmp_path / "serial.csv"
    assert export_csv(four_sessions, None, serial, workers=1).ok
    # A real failure: every worker process is /bin/false, which exits at once.
    monkeypatch.setattr(multiprocessing.spawn, "_python_exe", "/bin/false")
    out = tmp_path / "x.csv"
    report = export_csv(four_sessions, None, out, workers=2)
    assert report.ok and out.read_bytes() == serial.read_bytes()
    (warning,) = report.warnings
    assert "could not use worker processes" in warning and "in the main process" in warning


def test_an_unguarded_script_still_exports_once(four_sessions, tmp_path):
    # spawn re-runs the main script in each worker; one that exports at import time must not
    # export again there: the workers stop, the script's own process does the export.
    script = tmp_path / "unguarded.py"
    out = tmp_path / "x.csv"
    script.write_text(textwrap.dedent(f"""\
        from robota_gui.storage import SessionStore, export_csv
        report = export_csv(SessionStore({str(four_sessions.root)!r}), None, {str(out)!r},
                            workers=2)
        print("RESULT", report.ok, report.n_rows, report.warnings)
    """))  # fmt: skip
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)  # fmt: skip
    results = [line for line in done.stdout.splitlines() if line.startswith("RESULT")]
    assert len(results) == 1 and results[0].startswith("RESULT True")
    assert 'if __name__ == "__main__":' in results[0]
    serial = tmp_path / "serial.csv"
    assert export_csv(four_sessions, None, serial, workers=1).ok
    assert out.read_bytes() == serial.read_bytes()


def test_auto_uses_workers_only_for_big_exports(four_sessions, monkeypatch):
    ids = four_sessions.session_ids()
    assert csv_export._n_export_workers(four_sessions, ids, None) == 1  # a few kB: in-process
    assert csv_export._n_export_workers(four_sessions, ids, 1) == 1
    assert csv_export._n_export_workers(four_sessions, ids[:1], None) == 1
    monkeypatch.setattr(csv_export, "PARALLEL_MIN_LOG_BYTES", 1)
    monkeypatch.setattr(csv_export, "WORKER_START_LOG_BYTES", 0)
    monkeypatch.setattr(csv_export, "_usable_cpus", lambda: 2)
    monkeypatch.setattr(csv_export, "_idle_cpus", lambda: 1.6)
    assert csv_export._n_export_workers(four_sessions, ids, None) == 2
    monkeypatch.setattr(csv_export, "_idle_cpus", lambda: 0.7)  # the other CPU is busy
    assert csv_export._n_export_workers(four_sessions, ids, None) == 1
    assert csv_export._n_export_workers(four_sessions, ids, 2) == 2  # asked for: given
    monkeypatch.setattr(csv_export, "_usable_cpus", lambda: 1)
    monkeypatch.setattr(csv_export, "_idle_cpus", lambda: 1.0)
    assert csv_export._n_export_workers(four_sessions, ids, None) == 1


def test_auto_never_gives_workers_an_export_they_would_lose(four_sessions, monkeypatch):
    """One session holding most of the rows cannot be split: the busiest worker would take
    about as long as one process, plus starting. Nor is a start worth a small export."""
    ids = four_sessions.session_ids()
    monkeypatch.setattr(csv_export, "_usable_cpus", lambda: 2)
    monkeypatch.setattr(csv_export, "_idle_cpus", lambda: 2.0)
    mb = 1024 * 1024
    sizes = {"balanced": [30 * mb] * 4, "one big": [100 * mb, mb, mb, mb], "small": [5 * mb] * 4}
    chosen = {}
    for name, given in sizes.items():
        monkeypatch.setattr(csv_export, "_log_sizes", lambda store, ids, given=given: given)
        chosen[name] = csv_export._n_export_workers(four_sessions, ids, None)
    assert chosen == {"balanced": 2, "one big": 1, "small": 1}


def test_batches_keep_the_sessions_in_order_and_cover_them_all():
    mb = 1024 * 1024
    sizes = [mb // 10] * 1000 + [50 * mb] + [mb] * 7
    batches = csv_export._batches(sizes, 2)
    assert [k for b in batches for k in b] == list(range(len(sizes)))
    assert len(batches) < 60  # a thousand small sessions go in a few tasks, not a thousand
    assert any(b.stop == 1001 for b in batches)  # the big one ends a batch: the rest go on
