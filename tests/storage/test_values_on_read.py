"""Values checked on read (issue 29, item 3): each field in its documented range.

A hand-made row whose line check is valid but whose values are impossible is a problem of
its session (in `sessions list/show`, the export's refusal) and never a trial; a duplicated
row is never counted; text is bounded and reaches the terminal without control characters.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from robota_gui.cli import main
from robota_gui.storage import SessionStore, StorageError, export_csv
from robota_gui.storage.records import (
    ANGLE_RANGE_DEG,
    DELAY_RANGE_MS,
    MAX_REASON_CHARS,
    SPEED_RANGE,
    printable,
)
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import MAX_LINE_BYTES, TrialColumn, encode_log_line, parse_log

ANSI = "\x1b[2J\x1b[31mred\rover\nwritten"


@pytest.fixture
def three(store, make_meta, add_trial) -> SessionStore:
    writer = store.create(make_meta("s1"))
    for i in range(3):
        add_trial(writer, i)
    writer.release()  # open: a hand-made row is appended at its end
    return store


def _append_row(store: SessionStore, sid: str, **values) -> None:
    """Append trial 4 as a hand-made row (a copy of trial 3 with `values`), its check valid."""
    log = store.folder(sid) / LOG_FILE
    row = list(parse_log(log.read_bytes())[0][-1])
    row[0], row[1] = 4, "hand-made-4"
    for name, value in values.items():
        row[TrialColumn[name.upper()]] = value
    with open(log, "ab") as fh:
        fh.write(encode_log_line(row))


IMPOSSIBLE = {
    "delay -500": {"delay_ms": -500.0},
    "delay 1e300": {"delay_ms": 1e300},
    "speed 10": {"speed": 10.0},
    "speed -0.1": {"speed": -0.1},
    "theta1 -1e6": {"theta1_deg": -1e6},
    "theta2 200": {"theta2_deg": 200.0},
    "fitness 1e9": {"fitness": 1e9},
    "started not a date": {"started_at": "not-a-date"},
    "ended without a zone": {"ended_at": "2026-12-13T05:00:00"},
    "started as a number": {"started_at": 20261213},
    "reason with ANSI": {"reason": ANSI},
    "reason too long": {"reason": "x" * (MAX_REASON_CHARS + 1)},
    "uid empty": {"trial_uid": ""},
    "uid with escape": {"trial_uid": "u\x1b[0m"},
    "samples outside": {"samples_file": "../other/samples/trial_000001.npz"},
    "samples absolute": {"samples_file": "/etc/passwd"},
    "speed missing for a hit": {"speed": None, "outcome": "hit"},
}


@pytest.mark.parametrize("values", IMPOSSIBLE.values(), ids=IMPOSSIBLE.keys())
def test_an_impossible_value_is_a_problem_never_a_trial(three, values, tmp_path, capsys):
    _append_row(three, "s1", **values)
    session = three.load("s1")
    assert [t.trial_index for t in session.trials] == [1, 2, 3]
    (problem,) = session.problems
    assert problem.startswith("trial 4: ") and problem.endswith("not counted"), problem
    field = next(iter(values))
    assert field in problem or (field == "speed" and "needs its speed" in problem), problem
    assert len(problem) < 300  # a 2001-character reason is not quoted back
    (summary,) = three.list()
    assert summary.n_trials == 3 and summary.problems == session.problems
    root = str(three.root)
    assert main(["--sessions", root, "sessions", "show", "s1", "--trials"]) == 1
    shown = capsys.readouterr().out
    assert "PROBLEM   trial 4" in shown and "\x1b" not in shown and "\r" not in shown
    assert main(["--sessions", root, "sessions", "list"]) == 0
    assert "1 problem(s)" in capsys.readouterr().out
    report = export_csv(three, None, tmp_path / "x.csv", workers=1)
    assert not report.ok and report.problems[0].startswith("s1: trial 4")


BOUNDS = {
    "lowest": {"speed": SPEED_RANGE[0], "delay_ms": DELAY_RANGE_MS[0],
               "theta1_deg": ANGLE_RANGE_DEG[0], "theta2_deg": ANGLE_RANGE_DEG[0]},
    "highest": {"speed": SPEED_RANGE[1], "delay_ms": DELAY_RANGE_MS[1],
                "theta1_deg": ANGLE_RANGE_DEG[1], "theta2_deg": ANGLE_RANGE_DEG[1]},
    "no strike": {"delay_ms": None, "theta1_deg": None, "theta2_deg": None},
    "never launched": {"speed": None, "delay_ms": None, "theta1_deg": None,
                       "theta2_deg": None, "outcome": "aborted", "outcome_source": "none",
                       "reason": "link lost"},
    "offset time": {"started_at": "2026-12-13T06:00:00.5+01:00"},
    "reason on two lines": {"reason": "sensor said hit,\r\nthe operator saw a miss"},
}  # fmt: skip


@pytest.mark.parametrize("values", BOUNDS.values(), ids=BOUNDS.keys())
def test_values_at_their_bounds_and_no_value_are_trials(three, values):
    _append_row(three, "s1", **values)
    session = three.load("s1")
    assert session.problems == ()
    assert [t.trial_index for t in session.trials] == [1, 2, 3, 4]


@pytest.mark.parametrize(
    "values",
    [{"speed": 1.5}, {"delay_ms": -1.0}, {"theta1_deg": 181.0}, {"theta2_deg": -1e6}],
    ids=["speed", "delay", "theta1", "theta2"],
)
def test_the_writer_refuses_what_the_reader_would(store, make_meta, add_trial, values):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    size = (store.folder("s1") / LOG_FILE).stat().st_size
    with pytest.raises(StorageError, match="outside its range"):
        add_trial(writer, 1, **values)
    assert (store.folder("s1") / LOG_FILE).stat().st_size == size  # nothing written
    assert writer.next_trial_index == 2
    writer.close()


def test_the_writer_cleans_a_reason_rather_than_lose_the_trial(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    first = add_trial(writer, 0, reason=ANSI)
    second = add_trial(writer, 1, reason="y" * 100_000)
    writer.close()
    assert "\x1b" not in first.reason and first.reason.endswith("red\rover\nwritten")
    assert len(second.reason) == MAX_REASON_CHARS and second.reason.endswith("…")
    session = store.load("s1")
    assert session.problems == () and len(session.trials) == 2
    with pytest.raises(StorageError, match="control characters"):
        store.discard("s1", 1, "bad \x1b[0m")


def test_a_duplicated_row_is_never_counted(store, make_meta, add_trial, tmp_path):
    writer = store.create(make_meta("s1"))
    for i in range(20):  # 4 hits and 16 misses: 20 %
        add_trial(writer, i, outcome="hit" if i % 5 == 0 else "miss")
    writer.close()
    log = store.folder("s1") / LOG_FILE
    lines = log.read_bytes().splitlines(keepends=True)
    log.write_bytes(b"".join([*lines[:2], lines[1], *lines[2:]]))  # trial 1 (a hit) twice
    (summary,) = store.list()
    assert (summary.n_trials, summary.n_hits, summary.hit_rate) == (20, 4, 0.2)
    assert any("not counted" in p for p in summary.problems)
    assert not export_csv(store, None, tmp_path / "x.csv").ok


def test_the_same_uid_twice_is_counted_once(three):
    log = three.folder("s1") / LOG_FILE
    uid = parse_log(log.read_bytes())[0][1][1]
    _append_row(three, "s1", trial_uid=uid)
    session = three.load("s1")
    assert len(session.trials) == 3
    assert any("duplicate trial_uid" in p and "not counted" in p for p in session.problems)


def _checked_row_line(row_text: bytes) -> bytes:
    covered = row_text[:-1]
    return covered + b',"' + b"%08x" % zlib.crc32(covered) + b'"]\n'


def test_a_100_mb_reason_is_skipped_unread(three):
    log = three.folder("s1") / LOG_FILE
    row = parse_log(log.read_bytes())[0][-1]
    head = encode_log_line([4, "big", *row[2:11]])[:-12]  # the row up to its reason
    big = head + b',"' + b"r" * 100_000_000 + b'","",{}]'
    with open(log, "ab") as fh:
        fh.write(_checked_row_line(big))
    del big
    session = three.load("s1")
    assert len(session.trials) == 3
    (problem,) = session.problems
    # Skipped by its length, before any JSON parse of it (which took the Data tab 48 s).
    assert f"more than any record ({MAX_LINE_BYTES // 1024} kB at most)" in problem
    assert all(len(t.reason) < 1000 for t in session.trials)


def test_an_impossible_discard_reason_still_discards(three):
    log = three.folder("s1") / LOG_FILE
    with open(log, "ab") as fh:
        fh.write(encode_log_line({"type": "discard", "trial_index": 2, "reason": ANSI}))
    session = three.load("s1")
    assert session.trials[1].discarded and "\x1b" not in session.trials[1].discard_reason
    assert any("discard record" in p for p in session.problems)


def test_names_with_controls_are_refused_at_create(store, make_meta):
    for field in ("operator", "subject_id", "app_version"):
        with pytest.raises(StorageError, match="control characters"):
            store.create(make_meta("s1", **{field: "x\ty"}))
    with pytest.raises(StorageError, match="more than 200"):
        store.create(make_meta("s1", operator="o" * 201))
    writer = store.create(make_meta("s1", notes="two\nlines"))  # notes may span lines
    writer.close()


def test_printable_shows_no_control_and_no_direction_mark():
    assert printable(ANSI) == "\ufffd[2J\ufffd[31mred over written"
    assert printable("abc\u202edcba") == "abc\ufffddcba"
    assert printable("x" * 10, 5) == "xxxx…"


def test_a_crafted_session_json_prints_nothing_raw(three, capsys):
    meta = three.folder("s1") / "session.json"
    meta.write_text(meta.read_text().replace('"op-a"', '"op-\\u001b[2Ja"'))
    assert main(["--sessions", str(three.root), "sessions", "show", "s1"]) == 1
    out = capsys.readouterr().out
    assert "control characters" in out and "\x1b" not in out
    np.testing.assert_array_equal([t.trial_index for t in three.load("s1").trials], [1, 2, 3])
