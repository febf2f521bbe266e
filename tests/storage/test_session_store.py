"""SessionStore and SessionWriter on a real folder: commit, ids, discard, damage, recovery."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime

import numpy as np
import pytest

from robota_gui.storage import (
    SCHEMA_VERSION,
    SessionStore,
    StorageError,
    new_session_id,
    sanitize_session_id,
)
from robota_gui.storage.records import LOG_TRIAL_COLUMNS
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line, parse_log


def test_trials_round_trip_with_gap_free_indices(store, make_meta, add_trial):
    writer = store.create(make_meta("s1", synthetic=True, extra={"learner": {"k": 3}}))
    records = [add_trial(writer, i) for i in range(5)]
    aborted = add_trial(writer, 5, outcome="aborted", reason="robot timeout", extra={"t": 1.5})
    writer.close()
    assert [r.trial_index for r in records] == [1, 2, 3, 4, 5]
    assert aborted.trial_index == 6
    assert len({r.trial_uid for r in [*records, aborted]}) == 6

    session = store.load("s1")
    assert session.problems == () and session.warnings == ()
    assert session.is_open is False and session.closed_at is not None
    assert list(session.trials) == [*records, aborted]
    assert session.trials[5].reason == "robot timeout" and session.trials[5].extra == {"t": 1.5}
    assert session.meta.synthetic is True and session.meta.extra == {"learner": {"k": 3}}
    assert session.meta.robot["serial_number"] == "R-1"
    assert session.meta.rng_seed == 7


def test_summary_counts_and_hit_rate(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    for outcome in ("hit", "miss", "miss", "hit"):
        add_trial(writer, outcome=outcome)
    add_trial(writer, outcome="aborted", reason="ball stuck")
    writer.discard(4, "volunteer sneezed")
    summary = store.list()[0]
    assert (summary.n_trials, summary.n_hits, summary.n_misses) == (5, 1, 2)
    assert (summary.n_aborted, summary.n_discarded) == (1, 1)
    assert summary.hit_rate == pytest.approx(1 / 3)
    assert summary.is_open and summary.is_active
    assert store.unclosed() == []  # a live writer is not a crash
    writer.close()


def test_times_are_normalised_to_utc(store, make_meta, add_trial):
    writer = store.create(make_meta("s1", created_at="2026-12-13T07:00:00+02:00"))
    when = datetime(2026, 12, 13, 5, 1, 2, 345678, tzinfo=UTC)
    record = add_trial(writer, started_at=when, ended_at="2026-12-13T06:01:03.5+01:00")
    assert record.started_at == "2026-12-13T05:01:02.345Z"
    assert record.ended_at == "2026-12-13T05:01:03.500Z"
    assert store.load("s1").meta.created_at == "2026-12-13T05:00:00.000Z"
    with pytest.raises(StorageError, match="no time zone"):
        add_trial(writer, started_at=datetime(2026, 12, 13, 5, 0))
    writer.close()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("outcome", "win", "outcome must be one of"),
        ("outcome_source", "guess", "outcome_source must be one of"),
        ("speed", float("nan"), "a hit needs its speed"),
        ("speed", None, "a hit needs its speed"),
        ("delay_ms", "300", "delay_ms must be a finite number or no value"),
        ("delay_ms", True, "delay_ms must be a finite number or no value"),
        ("theta1_deg", float("inf"), "theta1_deg must be a finite number or no value"),
        ("theta2_deg", float("-inf"), "theta2_deg must be a finite number or no value"),
        ("fitness", float("inf"), "fitness must be a finite number or None"),
    ],
)
def test_invalid_trial_is_refused_and_nothing_written(
    store, make_meta, add_trial, field, value, message
):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    size = (store.folder("s1") / LOG_FILE).stat().st_size
    with pytest.raises(StorageError, match=message):
        add_trial(writer, **{field: value})
    assert (store.folder("s1") / LOG_FILE).stat().st_size == size
    assert writer.next_trial_index == 2
    writer.close()


def test_aborted_needs_reason_and_extra_must_be_json(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    with pytest.raises(StorageError, match="aborted trial needs a reason"):
        add_trial(writer, outcome="aborted")
    with pytest.raises(StorageError, match="plain JSON"):
        add_trial(writer, extra={"when": datetime.now(UTC)})
    assert writer.next_trial_index == 1
    writer.close()


def test_existing_id_is_refused(store, make_meta):
    store.create(make_meta("s1")).close()
    with pytest.raises(StorageError, match="already exists"):
        store.create(make_meta("s1"))
    assert len(store.list()) == 1


@pytest.mark.parametrize(
    "bad_id", ["../escape", "..", "a/b", "/abs", ".hidden", "", "a\\b", "x" * 121, "a..b"]
)
def test_ids_that_could_escape_are_refused(store, make_meta, bad_id):
    with pytest.raises(StorageError, match="invalid session id"):
        store.create(make_meta(bad_id))
    with pytest.raises(StorageError, match="invalid session id"):
        store.load(bad_id)
    assert list(store.root.parent.iterdir()) == [store.root]
    assert list(store.root.iterdir()) == []


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("Anna Müller / run 2", "Anna-M-ller-run-2"),
        ("../../etc/passwd", "etc-passwd"),
        ("..a..b..", "a.b"),
        ("S07_2026-12-13", "S07_2026-12-13"),
    ],
)
def test_sanitize_session_id_gives_safe_ids(store, make_meta, text, expected):
    session_id = sanitize_session_id(text)
    assert session_id == expected
    store.create(make_meta(session_id)).close()
    assert (store.root / session_id).is_dir()


def test_sanitize_refuses_text_without_usable_characters():
    with pytest.raises(StorageError, match="cannot build a session id"):
        sanitize_session_id("../..//")


def test_root_inside_the_package_is_refused():
    import robota_gui

    with pytest.raises(StorageError, match="must not be inside the program"):
        SessionStore(robota_gui.__file__.rsplit("/", 1)[0] + "/sessions")


def test_log_is_append_only(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    add_trial(writer, 0)
    add_trial(writer, 1)
    log = store.folder("s1") / LOG_FILE
    before = log.read_bytes()
    writer.discard(1, "wrong volunteer")
    add_trial(writer, 2)
    writer.close()
    after = log.read_bytes()
    assert after.startswith(before)
    session = store.load("s1")
    assert session.trials[0].discarded and session.trials[0].discard_reason == "wrong volunteer"
    assert not session.trials[1].discarded


def test_discard_rules(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    with pytest.raises(StorageError, match="no trial 2"):
        writer.discard(2, "x")
    with pytest.raises(StorageError, match="needs a reason"):
        writer.discard(1, "  ")
    writer.discard(1, "bad")
    with pytest.raises(StorageError, match="already discarded"):
        writer.discard(1, "again")
    writer.close()
    add_more = store.resume("s1")
    add_trial(add_more)
    add_more.close()
    store.discard("s1", 2, "after the fact")
    assert [t.discarded for t in store.load("s1").trials] == [True, True]


def test_closed_writer_refuses_more_trials(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(StorageError, match="is closed"):
        add_trial(writer)


def test_second_writer_is_refused_while_one_is_live(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    with pytest.raises(StorageError, match="being written by another"):
        store.resume("s1")
    with pytest.raises(StorageError, match="being written by another"):
        store.close_session("s1")
    writer.release()
    resumed = store.resume("s1")
    assert resumed.next_trial_index == 2
    resumed.close()


def test_samples_are_saved_before_the_row_and_read_back(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    t_s = np.linspace(0, 1, 201)
    joystick = np.column_stack([np.sin(t_s), np.cos(t_s)]).astype(np.float32)
    name = writer.write_samples(1, t_s=t_s, joystick=joystick)
    assert (store.folder("s1") / name).is_file()
    record = add_trial(writer)
    assert record.samples_file == name
    add_trial(writer)  # a trial without samples
    with pytest.raises(StorageError, match="coming trial 3"):
        writer.write_samples(1, t_s=t_s)
    with pytest.raises(StorageError, match="must be numeric"):
        writer.write_samples(3, labels=np.array(["a", "b"]))
    writer.close()
    arrays = store.load_samples("s1", 1)
    np.testing.assert_array_equal(arrays["t_s"], t_s)
    np.testing.assert_array_equal(arrays["joystick"], joystick)
    assert arrays["joystick"].dtype == np.float32
    assert store.load_samples("s1", 2) == {}


def test_torn_last_line_is_set_aside_and_indices_continue(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    for i in range(3):
        add_trial(writer, i)
    writer.release()  # as if the process died
    log = store.folder("s1") / LOG_FILE
    torn = b'{"type":"trial","trial_index":4,"trial_uid":"abc","started_at":"2026-'
    with open(log, "ab") as fh:
        fh.write(torn)

    session = store.load("s1")
    assert len(session.trials) == 3 and session.problems == ()
    assert session.torn_tail == torn
    assert any("cut off" in w for w in session.warnings)
    assert [s.session_id for s in store.unclosed()] == ["s1"]
    assert log.read_bytes().endswith(torn)  # load never changes files

    resumed = store.resume("s1")
    assert resumed.next_trial_index == 4
    assert add_trial(resumed, 3).trial_index == 4
    resumed.close()
    session = store.load("s1")
    assert [t.trial_index for t in session.trials] == [1, 2, 3, 4]
    assert session.problems == () and session.warnings == ()
    assert len(session.torn_files) == 1
    assert (session.path / session.torn_files[0]).read_bytes() == torn
    assert store.unclosed() == []


def test_orphan_samples_are_reported_then_moved_aside(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    writer.write_samples(2, t_s=np.arange(5.0))
    writer.release()  # died between the samples and the row
    session = store.load("s1")
    assert session.orphan_samples == ("samples/trial_000002.npz",)
    assert any("no saved trial row" in w for w in session.warnings)

    resumed = store.resume("s1")
    resumed.write_samples(2, t_s=np.arange(3.0))
    add_trial(resumed)
    resumed.close()
    session = store.load("s1")
    assert session.orphan_samples == () and session.warnings == ()
    np.testing.assert_array_equal(store.load_samples("s1", 2)["t_s"], np.arange(3.0))
    kept = list((session.path / "recovered").glob("*trial_000002.npz"))
    assert len(kept) == 1
    with np.load(kept[0]) as npz:
        np.testing.assert_array_equal(npz["t_s"], np.arange(5.0))


def test_close_session_recovers_a_crashed_session(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    writer.release()
    with open(store.folder("s1") / LOG_FILE, "ab") as fh:
        fh.write(b'{"type":"tri')
    closed = store.close_session("s1")
    assert not closed.is_open and len(closed.trials) == 1 and closed.torn_files
    assert closed.warnings == ()
    again = store.close_session("s1")  # closing twice changes nothing
    assert (store.folder("s1") / LOG_FILE).read_bytes().count(b'"close"') == 1
    assert again.trials == closed.trials


def test_malformed_metadata_is_reported_and_other_sessions_load(store, make_meta, add_trial):
    for sid in ("good", "badjson", "nokind", "future"):
        writer = store.create(make_meta(sid))
        add_trial(writer)
        writer.close()
    (store.folder("badjson") / "session.json").write_text("{not json", encoding="utf-8")
    meta = json.loads((store.folder("nokind") / "session.json").read_text())
    del meta["kind"]
    (store.folder("nokind") / "session.json").write_text(json.dumps(meta))
    meta["kind"], meta["schema_version"] = "human", 99
    (store.folder("future") / "session.json").write_text(json.dumps(meta))

    by_id = {s.session_id: s for s in store.list()}
    assert by_id["good"].problems == () and by_id["good"].n_trials == 1
    assert "not valid JSON" in by_id["badjson"].problems[0]
    assert "lacks required field(s): kind" in by_id["nokind"].problems[0]
    assert "schema version 99" in by_id["future"].problems[0]
    # the trials of a session with broken metadata are still readable
    assert len(store.load("badjson").trials) == 1
    with pytest.raises(StorageError, match="cannot be resumed"):
        store.resume("badjson")


def test_truncated_and_corrupt_log_lines(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    for i in range(4):
        add_trial(writer, i)
    writer.close()
    log = store.folder("s1") / LOG_FILE
    lines = log.read_bytes().splitlines(keepends=True)
    lines[2] = b'[2,"0a1b2c",\n'  # a damaged middle line (trial 2; line 1 is the header)
    log.write_bytes(b"".join(lines))
    session = store.load("s1")
    assert [t.trial_index for t in session.trials] == [1, 3, 4]
    text = " ".join(session.problems)
    assert "line 3 fails its check" in text
    assert "trial index 3 where 2 was expected" in text


def test_missing_fields_and_gaps_are_problems(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    for i in range(3):
        add_trial(writer, i)
    writer.close()
    log = store.folder("s1") / LOG_FILE
    records = parse_log(log.read_bytes())[0]
    assert records[0]["type"] == "header" and records[0]["trial_columns"][0] == "trial_index"
    as_object = {"type": "trial", **dict(zip(LOG_TRIAL_COLUMNS, records[1], strict=True))}
    del as_object["outcome"]
    records[1] = as_object  # a hand-made object row without its outcome
    records[2] = records[2][:-1]  # a row missing its last value
    records[3][0] = 7
    records.append({"type": "surprise"})
    log.write_bytes(b"".join(map(encode_log_line, records)))
    problems = " ".join(store.load("s1").problems)
    assert "trial record #2 lacks required field(s) outcome" in problems
    assert "trial row #3 has 13 values, expected 14" in problems
    assert "trial index 7 where 1 was expected" in problems
    assert "unknown type 'surprise'" in problems


def test_a_header_with_other_columns_is_followed(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    writer.close()
    log = store.folder("s1") / LOG_FILE
    columns = [*reversed(LOG_TRIAL_COLUMNS), "added_later"]
    header = {"type": "header", "schema_version": 1, "trial_columns": columns}
    row = dict(
        trial_index=1,
        trial_uid="u1",
        started_at="2026-12-13T05:00:00.000Z",
        ended_at="2026-12-13T05:00:01.000Z",
        speed=0.5,
        delay_ms=300.0,
        theta1_deg=1.0,
        theta2_deg=2.0,
        outcome="hit",
        outcome_source="sensor",
        fitness=None,
        reason="",
        samples_file="",
        extra={},
        added_later=42,
    )
    log.write_text(json.dumps(header) + "\n" + json.dumps([row[c] for c in columns]) + "\n")
    session = store.load("s1")
    assert session.problems == ()
    assert session.trials[0].trial_uid == "u1" and session.trials[0].speed == 0.5
    header["schema_version"] = SCHEMA_VERSION + 1
    log.write_bytes(encode_log_line(header))
    assert f"schema version {SCHEMA_VERSION + 1}" in store.load("s1").problems[0]


def test_foreign_files_are_warned_about_and_ignored(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    writer.close()
    (store.folder("s1") / "notes.txt").write_text("lab notes")
    (store.root / "README.txt").write_text("not a session")
    (store.root / "not a session").mkdir()
    sessions = store.list()
    assert [s.session_id for s in sessions] == ["s1"]
    assert sessions[0].problems == ()
    assert sessions[0].warnings == ("unexpected file 'notes.txt' in the session folder (ignored)",)


def test_missing_session_and_missing_root(store, tmp_path):
    with pytest.raises(StorageError, match="there is no session nope"):
        store.load("nope")
    assert SessionStore(tmp_path / "does-not-exist").list() == []
    (tmp_path / "afile").write_text("x")
    with pytest.raises(StorageError, match="is a file, not a folder"):
        SessionStore(tmp_path / "afile")


def test_outcome_source_none_only_for_aborted_trials(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    record = add_trial(writer, outcome="aborted", outcome_source="none", reason="e-stop")
    assert record.outcome_source == "none"
    with pytest.raises(StorageError, match="only for aborted trials"):
        add_trial(writer, outcome="hit", outcome_source="none")
    writer.close()
    assert store.load("s1").problems == ()


def test_new_session_id_is_readable_and_valid(store, make_meta):
    when = datetime(2026, 12, 13, 5, 24, 32, tzinfo=UTC)
    session_id = new_session_id("human", "S 07/a", when)
    assert session_id == "20261213T052432Z-human-S-07-a"
    store.create(make_meta(session_id)).close()
    assert store.exists(session_id)


def test_text_that_is_not_valid_unicode_is_refused(store, make_meta, add_trial):
    with pytest.raises(StorageError, match="operator must be text"):
        store.create(make_meta("s1", operator="bad \udc80 paste"))
    writer = store.create(make_meta("s2"))
    with pytest.raises(StorageError, match="reason must be text"):
        add_trial(writer, outcome="aborted", reason="\ud800")
    add_trial(writer)
    with pytest.raises(StorageError, match="needs a reason"):
        writer.discard(1, "\udfff")
    writer.close()


def test_appends_from_several_threads_stay_gap_free(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))

    def work(k: int) -> list[int]:
        return [add_trial(writer, k * 100 + i).trial_index for i in range(25)]

    with ThreadPoolExecutor(max_workers=4) as pool:
        got = [i for part in pool.map(work, range(4)) for i in part]
    writer.close()
    assert sorted(got) == list(range(1, 101))
    session = store.load("s1")
    assert [t.trial_index for t in session.trials] == list(range(1, 101))
    assert session.problems == ()


def test_reading_a_live_session_sees_no_damage(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    writer.write_samples(2, t_s=np.arange(4.0))  # the coming trial's samples, not an orphan
    session = store.load("s1")
    assert session.is_active and session.is_open
    assert session.warnings == () and session.orphan_samples == ()
    assert [s.session_id for s in store.list() if s.is_active] == ["s1"]
    add_trial(writer)
    writer.close()
    session = store.load("s1")
    assert not session.is_active and session.trials[1].samples_file
