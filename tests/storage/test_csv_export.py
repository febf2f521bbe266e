"""CSV export: round trip of values, filters, validation before writing, atomic output."""

from __future__ import annotations

import csv
import json
import logging
import math
import tempfile
from datetime import date
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robota_gui.storage import (
    CSV_COLUMNS,
    ExportFilters,
    ExportReport,
    SessionMeta,
    SessionStore,
    StorageError,
    export_csv,
    iter_export_csv,
    read_csv,
)
from robota_gui.storage.csv_export import CSV_DECIMALS, FORMULA_CHARS, guard_formula
from robota_gui.storage.records import LOG_TRIAL_COLUMNS
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line, parse_log

ISSUE_COLUMNS = [
    "session_id",
    "subject_id",
    "operator",
    "kind",
    "pilot",
    "trial_index",
    "trial_uid",
    "started_at",
    "speed",
    "delay_ms",
    "theta1_deg",
    "theta2_deg",
    "outcome",
    "outcome_source",
    "fitness",
    "discarded",
    "reason",
    "synthetic",
]


@pytest.fixture
def two_sessions(store, make_meta, add_trial):
    writer = store.create(
        make_meta("a", operator='Dr. "Quote", PhD', created_at="2026-12-01T09:00:00Z")
    )
    add_trial(writer, 0, speed=0.1 + 0.2, fitness=1 / 3)
    add_trial(writer, 1, outcome="aborted", reason="ball jammed,\nrobot reset", fitness=None)
    add_trial(
        writer,
        2,
        outcome_source="operator",
        reason="sensor missed; operator: hit",
        extra={"override": "hit", "t_launch_ms": 12.5, "note": "ünïcødé"},
    )
    writer.discard(3, 'volunteer said "oops"')
    writer.close()
    writer = store.create(
        make_meta(
            "b",
            subject_id="S08",
            kind="learning",
            synthetic=True,
            created_at="2026-12-05T09:00:00Z",
        )
    )
    for i in range(4):
        add_trial(writer, i, outcome_source="fitness", fitness=i * 0.125)
    writer.close()
    writer = store.create(make_meta("p", pilot=True, created_at="2026-12-03T09:00:00Z"))
    add_trial(writer)
    writer.close()
    return store


def _at_resolution(t, name: str):
    """What the CSV holds for `t.name`: numbers rounded as CSV_DECIMALS says, nothing for an
    aborted trial's ΔT when it never struck."""
    value = getattr(t, name)
    if name not in CSV_DECIMALS or value is None:
        return value
    if name == "delay_ms" and t.outcome == "aborted" and not value:
        return None
    return round(value, CSV_DECIMALS[name]) + 0.0


def test_round_trip_reads_back_the_same_values(two_sessions, tmp_path):
    store = two_sessions
    out = tmp_path / "all.csv"
    report = export_csv(store, None, out, ExportFilters(include_pilot=True))
    assert report.ok and report.n_rows == 8 and report.problems == ()
    assert set(report.session_ids) == {"a", "b", "p"}
    rows = read_csv(out)
    assert len(rows) == 8
    by_uid = {r["trial_uid"]: r for r in rows}
    for sid in ("a", "b", "p"):
        session = store.load(sid)
        for t in session.trials:
            row = by_uid[t.trial_uid]
            assert row["session_id"] == sid
            assert row["subject_id"] == session.meta.subject_id
            assert row["operator"] == session.meta.operator
            assert row["kind"] == session.meta.kind
            assert row["pilot"] is session.meta.pilot
            assert row["synthetic"] is session.meta.synthetic
            assert row["session_created_at"] == session.meta.created_at
            for name in (
                "trial_index",
                "started_at",
                "ended_at",
                "speed",
                "delay_ms",
                "theta1_deg",
                "theta2_deg",
                "outcome",
                "outcome_source",
                "fitness",
                "discarded",
                "reason",
                "discard_reason",
            ):
                assert row[name] == _at_resolution(t, name), name
            assert row["extra"] == dict(t.extra)
    a2 = by_uid[store.load("a").trials[1].trial_uid]
    assert a2["reason"] == "ball jammed,\nrobot reset" and a2["fitness"] is None
    a1 = by_uid[store.load("a").trials[0].trial_uid]
    assert a1["speed"] == 0.3 and a1["fitness"] == 0.333333  # 0.1 + 0.2 and 1 / 3, rounded


def test_file_is_standard_csv_with_the_contract_columns(two_sessions, tmp_path):
    out = tmp_path / "x.csv"
    assert export_csv(two_sessions, ["a"], out).ok
    with open(out, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert set(ISSUE_COLUMNS) <= set(CSV_COLUMNS)
    assert [r["trial_index"] for r in rows] == ["1", "2", "3"]
    assert rows[2]["discarded"] == "true" and rows[2]["discard_reason"] == 'volunteer said "oops"'
    assert json.loads(rows[2]["extra"])["note"] == "ünïcødé"
    assert rows[0]["started_at"].endswith("Z")


@pytest.mark.parametrize(
    ("filters", "expected"),
    [
        (ExportFilters(), {"a", "b"}),
        (ExportFilters(include_pilot=True), {"a", "b", "p"}),
        (ExportFilters(subjects=("S08",)), {"b"}),
        (ExportFilters(kinds=("human",), include_pilot=True), {"a", "p"}),
        (ExportFilters(since=date(2026, 12, 2), include_pilot=True), {"b", "p"}),
        (ExportFilters(until=date(2026, 12, 3), include_pilot=True), {"a", "p"}),
        (ExportFilters(since=date(2026, 12, 5), until=date(2026, 12, 5)), {"b"}),
    ],
)
def test_filters_select_sessions(two_sessions, tmp_path, filters, expected):
    report = export_csv(two_sessions, None, tmp_path / "f.csv", filters)
    assert report.ok
    assert set(report.session_ids) == expected
    assert {r["session_id"] for r in read_csv(tmp_path / "f.csv")} == expected
    assert {sid for sid, _ in report.skipped} == {"a", "b", "p"} - expected


def test_named_pilot_session_is_skipped_with_a_reason(two_sessions, tmp_path):
    report = export_csv(two_sessions, ["a", "p"], tmp_path / "x.csv")
    assert report.ok and report.session_ids == ("a",)
    assert report.skipped == (("p", "pilot session (use --include-pilot)"),)


def test_each_export_is_logged_with_what_how_many_and_where(two_sessions, tmp_path, caplog):
    out = tmp_path / "x.csv"
    with caplog.at_level(logging.INFO, logger="robota_gui.storage.csv_export"):
        report = export_csv(two_sessions, ["a", "b"], out)
        refused = export_csv(two_sessions, ["a"], out)  # exists: not written
    assert report.ok and not refused.ok
    done, not_done = [r.getMessage() for r in caplog.records]
    assert done.startswith(f"exported {report.n_rows} rows of 2 session(s) (a, b) to {out}")
    assert "rows/s" in done and "one process" in done
    assert not_done.startswith(f"export to {out} not written (1 problem(s)")


def test_gap_in_indices_blocks_the_export(two_sessions, tmp_path):
    log = two_sessions.folder("b") / LOG_FILE
    lines = log.read_text().splitlines(keepends=True)
    assert lines[0].startswith('{"type":"header"')
    log.write_text("".join(lines[:2] + lines[3:]))  # trial 2 vanished (hand edit)
    out = tmp_path / "x.csv"
    report = export_csv(two_sessions, None, out)
    assert not report.ok and not out.exists()
    assert any("b: trial index 3 where 2 was expected" in p for p in report.problems)
    assert export_csv(two_sessions, ["a"], out).ok  # the other session still exports


def test_missing_required_field_blocks_the_export(two_sessions, tmp_path):
    log = two_sessions.folder("a") / LOG_FILE
    records = parse_log(log.read_bytes())[0]
    # trial 1 rewritten by hand as an object without its start time
    records[1] = {"type": "trial", **dict(zip(LOG_TRIAL_COLUMNS, records[1], strict=True))}
    del records[1]["started_at"]
    log.write_bytes(b"".join(map(encode_log_line, records)))
    report = export_csv(two_sessions, ["a"], tmp_path / "x.csv")
    assert not report.ok and not (tmp_path / "x.csv").exists()
    assert "lacks required field(s) started_at" in report.problems[0]


def test_unreadable_metadata_blocks_the_export(two_sessions, tmp_path):
    (two_sessions.folder("a") / "session.json").write_text("[]")
    report = export_csv(two_sessions, None, tmp_path / "x.csv")
    assert not report.ok
    assert report.problems == ("a: session.json does not hold a JSON object",)


def test_refusals_write_nothing(two_sessions, tmp_path):
    existing = tmp_path / "old.csv"
    existing.write_text("keep me")
    report = export_csv(two_sessions, ["a"], existing)
    assert not report.ok and "already exists" in report.problems[0]
    assert existing.read_text() == "keep me"
    assert export_csv(two_sessions, ["a"], existing, overwrite=True).ok
    assert len(read_csv(existing)) == 3

    inside = two_sessions.root / "a" / "x.csv"
    assert "inside the sessions folder" in export_csv(two_sessions, ["a"], inside).problems[0]
    assert "no session nope" in export_csv(two_sessions, ["nope"], tmp_path / "y.csv").problems[0]
    report = export_csv(two_sessions, None, tmp_path / "z.csv", ExportFilters(subjects=("X",)))
    assert report.problems == ("no session matches the selection and filters",)
    assert "does not exist" in export_csv(two_sessions, ["a"], tmp_path / "no/x.csv").problems[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.csv", "sessions"]


def test_read_csv_refuses_foreign_files(tmp_path):
    path = tmp_path / "other.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(StorageError, match="not a robota-gui export"):
        read_csv(path)
    path.write_text(",".join(CSV_COLUMNS) + "\n" + "x," * 5 + "\n")
    with pytest.raises(StorageError, match="line 2: 6 values"):
        read_csv(path)
    with pytest.raises(StorageError, match=r"could not read .*missing\.csv: No such file"):
        read_csv(tmp_path / "missing.csv")


# Lone surrogates ("Cs") are left out: the store refuses them on write (tested there).
_awkward_text = st.text(
    alphabet=st.sampled_from(list(",\"\r\n\t ;'\\abcZ09éß漢😀\x00\x0b"))
    | st.characters(exclude_categories=("Cs",)),
    max_size=20,
)
# Names hold no control character at all (docs/data-format.md); a reason keeps tab, CR, LF.
_awkward_name = st.text(
    alphabet=st.sampled_from(list(",\" ;'\\abcZ09éß漢😀"))
    | st.characters(exclude_categories=("Cs", "Cc")),
    max_size=20,
)
_awkward_reason = st.text(
    alphabet=st.sampled_from(list(",\"\r\n\t ;'\\abcZ09éß漢😀"))
    | st.characters(exclude_categories=("Cs", "Cc")),
    max_size=20,
).filter(str.strip)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    operator=_awkward_name,
    subject=_awkward_name,
    reason=_awkward_reason,
    discard_reason=_awkward_reason,
    note=_awkward_text,
    speed=st.floats(0.0, 1.0),
    fitness=st.none() | st.floats(-1e6, 1e6),
)
def test_any_text_and_float_survive_the_round_trip(
    operator, subject, reason, discard_reason, note, speed, fitness
):
    with tempfile.TemporaryDirectory() as tmp:
        store = SessionStore(Path(tmp) / "sessions")
        meta = SessionMeta(session_id="h", kind="human", operator=operator, subject_id=subject)
        writer = store.create(meta)
        record = writer.append_trial(
            started_at="2026-12-13T05:00:00Z",
            ended_at="2026-12-13T05:00:01Z",
            speed=speed,
            delay_ms=math.nan,  # no strike
            theta1_deg=1e-300,
            theta2_deg=-179.99999999999997,
            outcome="aborted",
            outcome_source="operator",
            fitness=fitness,
            reason=reason,
            extra={"note": note, note: [note]},
        )
        writer.discard(1, discard_reason)
        writer.close()
        out = Path(tmp) / "x.csv"
        assert export_csv(store, None, out).ok
        (row,) = read_csv(out)
        assert row["operator"] == operator and row["subject_id"] == subject
        assert row["reason"] == reason and row["discard_reason"] == discard_reason
        assert row["extra"] == {"note": note, note: [note]}
        # Numbers at the robot's resolution; the ΔT of a trial without a strike does not exist.
        assert row["speed"] == round(speed, 3) + 0.0
        assert row["fitness"] == (None if fitness is None else round(fitness, 6) + 0.0)
        assert (row["delay_ms"], row["theta1_deg"]) == (None, 0.0)
        assert row["theta2_deg"] == round(record.theta2_deg, 2)
        # and the file agrees with Python's own csv module, field by field, but for the
        # guard that keeps a spreadsheet from running formula-like text
        with open(out, newline="", encoding="utf-8") as fh:
            (plain,) = list(csv.DictReader(fh))
        assert plain["reason"] == guard_formula(reason)
        assert plain["operator"] == guard_formula(operator)
        assert not plain["operator"].startswith(FORMULA_CHARS)


def test_progress_follows_the_sessions_in_one_process(two_sessions, tmp_path):
    calls: list[tuple[int, int]] = []
    report = export_csv(two_sessions, ["b", "p", "a"], tmp_path / "x.csv", workers=1,
                        progress=lambda done, total: calls.append((done, total)))  # fmt: skip
    assert report.ok and report.skipped == (("p", "pilot session (use --include-pilot)"),)
    assert calls == [(1, 3), (2, 3), (3, 3)]
    steps = list(iter_export_csv(two_sessions, ["b", "a"], tmp_path / "y.csv"))
    assert [(s.n_sessions_done, s.n_rows_done) for s in steps[:-1]] == [(1, 4), (2, 7)]
    assert steps[-1] == ExportReport(True, tmp_path / "y.csv", ("b", "a"), 7)
