"""The session index: listing reads one entry per session, and an entry is trusted only while
the session's files are as they were; a missing, stale or damaged one is rebuilt from the log."""

from __future__ import annotations

import logging
import stat

import pytest

from robota_gui.storage import SessionStore
from robota_gui.storage.session_folder import SessionFolder
from robota_gui.storage.session_index import (
    INDEX_DIR,
    SNAPSHOT_NAME,
    decode_entry,
    encode_entry,
)
from robota_gui.storage.trial_log import LOG_FILE


def _entry(store: SessionStore, sid: str):
    return store.root / INDEX_DIR / f"{sid}.json"


def _reads(store: SessionStore, monkeypatch) -> list[str]:
    """The sessions whose logs the store reads from now on (a spy on the real reader)."""
    seen: list[str] = []
    real = store.read_raw

    def read_raw(session_id, **kw):
        seen.append(session_id)
        return real(session_id, **kw)

    monkeypatch.setattr(store, "read_raw", read_raw)
    return seen


@pytest.fixture
def three(store, make_meta, add_trial):
    """s1 closed with a discard, s2 closed, s3 open (released, as after a crash)."""
    with store.create(make_meta("s1")) as w:
        for i in range(5):
            add_trial(w, i)
        w.write_samples(w.next_trial_index, t_s=[0.0, 0.1])
        add_trial(w, 5, outcome="aborted", outcome_source="none", reason="ball fell")
        w.discard(2, "volunteer distracted")
    with store.create(make_meta("s2", kind="learning", pilot=True)) as w:
        add_trial(w, 1)
    w = store.create(make_meta("s3"))
    add_trial(w, 0)
    w.release()
    return store


def test_the_index_gives_what_the_logs_give(three):
    assert three.list() == three._list_from_logs()
    fresh = SessionStore(three.root)  # another process: entries only
    assert fresh.list() == three._list_from_logs()
    s1 = {s.session_id: s for s in fresh.list()}["s1"]
    assert (s1.n_trials, s1.n_hits, s1.n_misses, s1.n_aborted, s1.n_discarded) == (6, 3, 1, 1, 1)


def test_listing_reads_no_log_while_the_entries_hold(three, monkeypatch):
    fresh = SessionStore(three.root)
    reads = _reads(fresh, monkeypatch)
    assert [s.session_id for s in fresh.list()] == ["s1", "s2", "s3"]
    assert reads == []


def test_a_live_writer_keeps_its_entry_in_each_commit(three, make_meta, add_trial, monkeypatch):
    fresh = SessionStore(three.root)
    reads = _reads(fresh, monkeypatch)
    with three.resume("s3") as w:
        add_trial(w, 1)
        add_trial(w, 2, outcome="aborted", outcome_source="none", reason="dropped")
        listed = {s.session_id: s for s in fresh.list()}["s3"]
        assert (listed.n_trials, listed.n_aborted, listed.is_active) == (3, 1, True)
        w.discard(1, "wrong volunteer")
        assert {s.session_id: s for s in fresh.list()}["s3"].n_discarded == 1
    assert reads == []
    assert fresh.list() == three._list_from_logs()


def test_only_what_changed_is_read_again(three, add_trial, monkeypatch):
    fresh = SessionStore(three.root)
    fresh.list()
    reads = _reads(fresh, monkeypatch)
    with open(fresh.folder("s2") / LOG_FILE, "ab") as fh:  # a crash mid-append
        fh.write(b'[7,"torn')
    listed = {s.session_id: s for s in fresh.list()}
    assert reads == ["s2"]
    assert any("cut off" in w for w in listed["s2"].warnings)
    assert fresh.list() == three._list_from_logs()
    assert reads == ["s2"]  # and its rebuilt entry is used from then on


def test_a_stale_entry_is_never_trusted_over_the_log(three):
    # An older entry put back over a newer one (a restored backup, a copy): its fingerprint
    # no longer matches the log, so the log is read.
    old = _entry(three, "s3").read_bytes()
    with three.resume("s3") as w:
        w.append_trial(
            started_at="2026-12-13T05:00:00Z", ended_at="2026-12-13T05:00:01Z", speed=0.5,
            delay_ms=200.0, theta1_deg=0.0, theta2_deg=0.0, outcome="hit",
            outcome_source="sensor",
        )  # fmt: skip
    _entry(three, "s3").write_bytes(old)
    s3 = {s.session_id: s for s in SessionStore(three.root).list()}["s3"]
    assert (s3.n_trials, s3.is_open) == (2, False)


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[:-7],  # cut short
        lambda data: data.replace(b'"n_hits":3', b'"n_hits":9'),  # a byte changed: CRC fails
        lambda data: b"",
        lambda data: b"\xff\xfe not json",
    ],
)
def test_a_damaged_entry_is_rebuilt(three, damage, caplog):
    path = _entry(three, "s1")
    before = path.read_bytes()
    path.write_bytes(damage(before))
    assert path.read_bytes() != before
    fresh = SessionStore(three.root)
    with caplog.at_level(logging.INFO, logger="robota_gui.storage.session_index"):
        assert fresh.list() == three._list_from_logs()
    assert "rebuilding the index entry of session s1" in caplog.text
    decode_entry(path.read_bytes(), "s1")  # written back whole


def test_an_entry_with_values_no_store_writes_is_rebuilt(three):
    # A crafted entry whose CRC holds: its values are checked on reading all the same.
    path = _entry(three, "s1")
    summary, fp = decode_entry(path.read_bytes(), "s1")
    for bad in (
        {"subject_id": "\x1b[31mS07"},
        {"n_trials": 99},
        {"kind": "robot"},
        {"problems": ("x" * 30_000,)},
        {"is_open": 1},
    ):
        crafted = type(summary)(**{**summary.__dict__, **bad})
        path.write_bytes(encode_entry(crafted, fp))
        assert SessionStore(three.root).list() == three._list_from_logs(), bad


def test_a_missing_entry_is_rebuilt_privately(three):
    _entry(three, "s2").unlink()
    fresh = SessionStore(three.root)
    assert fresh.list() == three._list_from_logs()
    assert stat.S_IMODE(_entry(three, "s2").stat().st_mode) == 0o600
    assert stat.S_IMODE((three.root / INDEX_DIR).stat().st_mode) == 0o700


def test_a_change_beside_the_writer_drops_its_entry(three, add_trial):
    with three.resume("s3") as w:
        (three.folder("s3") / "samples" / "stray.bin").write_bytes(b"x")
        add_trial(w, 1)
        assert not _entry(three, "s3").exists()  # the writer cannot vouch for it
    listed = {s.session_id: s for s in SessionStore(three.root).list()}["s3"]
    assert any("stray.bin" in w for w in listed.warnings)


def test_planted_files_in_a_session_are_seen_through_the_index(three):
    SessionStore(three.root).list()
    folder = three.folder("s1")
    (folder / "notes.txt").write_text("hello")
    listed = {s.session_id: s for s in SessionStore(three.root).list()}["s1"]
    assert any("unexpected file 'notes.txt'" in w for w in listed.warnings)


def test_an_index_folder_that_is_a_link_is_never_written_through(three, tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    index = three.root / INDEX_DIR
    for entry in index.iterdir():
        entry.unlink()
    index.rmdir()
    index.symlink_to(outside)
    fresh = SessionStore(three.root)
    assert fresh.list() == three._list_from_logs()
    with fresh.resume("s2") as w:
        w.discard(1, "checking")
    assert fresh.list() == fresh._list_from_logs()
    assert list(outside.iterdir()) == []


@pytest.fixture
def many(store, make_meta, add_trial):
    """60 closed sessions: enough for a listing to write the snapshot of the entries."""
    for k in range(60):
        with store.create(make_meta(f"m{k:02d}")) as w:
            add_trial(w, k)
    (store.root / INDEX_DIR / SNAPSHOT_NAME).unlink(missing_ok=True)
    return store


def _entry_reads(store: SessionStore, monkeypatch) -> list[str]:
    """The per-session entries a store reads from now on (a spy on the real reader)."""
    seen: list[str] = []
    real = SessionFolder.read_name

    def read_name(self, name, max_bytes):
        seen.append(name)
        return real(self, name, max_bytes)

    monkeypatch.setattr(SessionFolder, "read_name", read_name)
    return seen


def test_a_new_process_reads_one_snapshot_not_every_entry(many, add_trial, monkeypatch):
    SessionStore(many.root).list()  # reads the 60 entries, then writes them in one file
    assert (many.root / INDEX_DIR / SNAPSHOT_NAME).is_file()
    with many.resume("m07") as w:
        add_trial(w, 99)
    reads = _entry_reads(many, monkeypatch)
    fresh = SessionStore(many.root)
    assert fresh.list() == many._list_from_logs()
    assert reads == [SNAPSHOT_NAME, "m07.json"]  # the changed session's entry alone


def test_a_damaged_or_crafted_snapshot_is_not_trusted(many, monkeypatch):
    SessionStore(many.root).list()
    path = many.root / INDEX_DIR / SNAPSHOT_NAME
    data = path.read_bytes()
    for bad in (data[:-3], data.replace(b'"subject_id":"S07"', b'"subject_id":"\\u001b[2J"')):
        path.write_bytes(bad)
        assert SessionStore(many.root).list() == many._list_from_logs()
    # crafted with a CRC that holds: the bad entry is left out, its session's own entry read
    from robota_gui.storage.session_index import _checked_top, _with_crc

    top = _checked_top(data)
    top["entries"]["m03"]["summary"]["n_hits"] = 7
    path.write_bytes(_with_crc(top))
    reads = _entry_reads(many, monkeypatch)
    assert SessionStore(many.root).list() == many._list_from_logs()
    assert reads[0] == SNAPSHOT_NAME and "m03.json" in reads
