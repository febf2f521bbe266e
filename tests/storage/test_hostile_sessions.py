"""Hostile session folders: each is a reported problem of that one session, never a crash.

Every case goes through the same four doors an operator uses (`sessions list`, `sessions show`,
`sessions close`, `export`), with a healthy session beside it that must still work.
"""

from __future__ import annotations

import json
import os
import time
import zlib

import numpy as np
import pytest

from robota_gui.cli import main
from robota_gui.storage import SessionStore, StorageError, export_csv, sanitize_session_id
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line, parse_log


@pytest.fixture
def two(store, make_meta, add_trial) -> SessionStore:
    """'good' (closed, 3 trials) and 'bad' (closed, 3 trials), to be damaged by each test."""
    for sid in ("good", "bad"):
        writer = store.create(make_meta(sid))
        for i in range(3):
            add_trial(writer, i)
        writer.close()
    return store


def _append_raw(store: SessionStore, sid: str, line: bytes) -> None:
    with open(store.folder(sid) / LOG_FILE, "ab") as fh:
        fh.write(line)


def _checked_line(body: bytes) -> bytes:
    """A row line with a valid check around arbitrary (even absurd) JSON text `body`."""
    assert body.startswith(b"[") and body.endswith(b"]")
    covered = body[:-1]
    return covered + b',"' + b"%08x" % zlib.crc32(covered) + b'"]\n'


def _every_door(store: SessionStore, tmp_path, capsys) -> tuple[str, str]:
    """Run list, show, export and close on the store; assert none raised and 'good' still
    works. Returns the `list` output and the `show bad` output."""
    root = str(store.root)
    assert main(["--sessions", root, "sessions", "list"]) == 0
    listing = capsys.readouterr().out
    assert any(line.startswith("good ") for line in listing.splitlines())
    assert main(["--sessions", root, "sessions", "show", "bad"]) == 1
    shown = capsys.readouterr().out
    assert "PROBLEM" in shown
    out = tmp_path / "all.csv"
    assert main(["--sessions", root, "export", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "bad: " in err and not out.exists()  # the refusal names the session, not the file
    assert main(["--sessions", root, "export", "good", "--out", str(out)]) == 0
    assert out.exists()
    capsys.readouterr()
    assert main(["--sessions", root, "sessions", "close", "bad"]) in (0, 1)
    capsys.readouterr()
    return listing, shown


def test_unreadable_session_folder(two, tmp_path, capsys, monkeypatch):
    folder = two.folder("bad")
    folder.chmod(0)
    if os.geteuid() == 0:  # root reads any folder: the permission failure is simulated
        real_listdir = os.listdir

        def listdir(path="."):
            if not isinstance(path, int) and os.fspath(path) == os.fspath(folder):
                raise PermissionError(13, "Permission denied", os.fspath(path))
            return real_listdir(path)

        monkeypatch.setattr(os, "listdir", listdir)
    try:
        summaries = {s.session_id: s for s in two.list()}
        assert summaries["good"].problems == ()
        assert any("cannot be read" in p for p in summaries["bad"].problems)
        report = export_csv(two, None, tmp_path / "x.csv", workers=1)
        assert not report.ok
        assert all(p.startswith("bad: ") for p in report.problems), report.problems
    finally:
        folder.chmod(0o755)


def test_discard_naming_a_list_as_its_trial(two, tmp_path, capsys):
    _append_raw(two, "bad", encode_log_line({"type": "discard", "trial_index": [1], "reason": "x"}))
    problems = two.load("bad").problems
    assert problems == ("discard record #6 names no trial index: [1]",)
    _every_door(two, tmp_path, capsys)


def test_header_whose_columns_hold_a_list(two, tmp_path, capsys):
    log = two.folder("bad") / LOG_FILE
    records = parse_log(log.read_bytes())[0]
    records[0]["trial_columns"] = [["trial_index"], *records[0]["trial_columns"]]
    log.write_bytes(b"".join(map(encode_log_line, records)))
    assert "log header #1 does not name the trial columns" in two.load("bad").problems
    _every_door(two, tmp_path, capsys)


@pytest.mark.parametrize("checked", [True, False], ids=["schema2", "schema1"])
def test_a_line_of_deeply_nested_brackets(two, tmp_path, capsys, checked):
    depth = 200_000
    body = b"[" * depth + b"]" * depth
    if checked:
        line = _checked_line(body)
    else:  # the same line in a log without checks reaches the JSON parser directly
        log = two.folder("bad") / LOG_FILE
        records = parse_log(log.read_bytes())[0]
        records[0]["schema_version"] = 1
        log.write_bytes(b"".join(encode_log_line(r, checked=False) for r in records[:-1]))
        line = body + b"\n"
    _append_raw(two, "bad", line)
    problems = " ".join(two.load("bad").problems)
    assert "is not a valid record and was skipped" in problems
    _every_door(two, tmp_path, capsys)


def test_empty_log_with_samples_is_not_a_valid_empty_session(store, make_meta, tmp_path, capsys):
    writer = store.create(make_meta("good"))
    writer.close()
    writer = store.create(make_meta("bad"))
    writer.write_samples(1, t_s=np.arange(3.0))
    writer.release()
    (store.folder("bad") / LOG_FILE).write_bytes(b"")
    session = store.load("bad")
    assert "trials.jsonl is empty: its header line is missing (emptied by hand?)" in (
        session.problems
    )
    listing, _ = _every_door(store, tmp_path, capsys)
    bad = next(line for line in listing.splitlines() if line.startswith("bad "))
    assert "problem(s)" in bad


def test_a_one_digit_change_is_detected(two, tmp_path, capsys):
    log = two.folder("bad") / LOG_FILE
    data = log.read_bytes()
    assert b"250.0" in data
    log.write_bytes(data.replace(b"250.0", b"259.0", 1))  # trial 1's delay_ms, by hand
    session = two.load("bad")
    assert [t.trial_index for t in session.trials] == [2, 3]
    assert any("line 2 fails its check" in p for p in session.problems)
    _every_door(two, tmp_path, capsys)


def test_two_lines_run_together_are_detected(two):
    log = two.folder("bad") / LOG_FILE
    lines = log.read_bytes().splitlines(keepends=True)
    log.write_bytes(b"".join([*lines[:2], lines[2].rstrip(b"\n"), *lines[3:]]))
    assert any("line 3 fails its check" in p for p in two.load("bad").problems)


def test_schema_1_logs_are_still_read_and_resumed_in_their_own_format(two, add_trial):
    log = two.folder("bad") / LOG_FILE
    records = parse_log(log.read_bytes())[0]
    header = {k: v for k, v in records[0].items() if k != "line_check"}
    header["schema_version"] = 1
    records[0] = header
    log.write_bytes(b"".join(encode_log_line(r, checked=False) for r in records[:-1]))
    session = two.load("bad")
    assert session.problems == () and len(session.trials) == 3
    writer = two.resume("bad")
    add_trial(writer, 9)
    writer.close()
    after = two.load("bad")
    assert after.problems == () and [t.trial_index for t in after.trials] == [1, 2, 3, 4]
    assert b'"crc"' not in log.read_bytes()  # appended lines followed the old format


def test_nan_inside_extra_is_refused_not_exported(two, tmp_path, capsys):
    log = two.folder("bad") / LOG_FILE
    records = parse_log(log.read_bytes())[0]
    row = list(records[1])
    row[0] = 4
    row[1] = "a-hand-made-uid"
    text = json.dumps(row, separators=(",", ":")).replace("{}", '{"gain":NaN}')
    log.write_bytes(b"".join(map(encode_log_line, records[:-1])) + _checked_line(text.encode()))
    problems = " ".join(two.load("bad").problems)
    assert "line 5 holds NaN" in problems
    _every_door(two, tmp_path, capsys)


def test_creating_leftovers_are_removed_when_old(store, make_meta):
    old = store.root / ".creating-s1-0123abcd"
    (old / "samples").mkdir(parents=True)
    (old / "session.json").write_text("{}")
    (old / ".trials.jsonl.deadbeef.tmp").write_bytes(b"")
    young = store.root / ".creating-s2-89abcdef"
    young.mkdir()
    foreign = store.root / ".creating-s3-00000000"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("someone's notes")
    an_hour_ago = time.time() - 3600
    for path in (old, foreign):
        os.utime(path, (an_hour_ago, an_hour_ago))
    assert store.remove_leftovers() == [old.name]
    assert not old.exists() and young.exists() and (foreign / "notes.txt").exists()


@pytest.mark.parametrize("bad_id", ["CON", "nul", "Com1", "lpt9.txt", "aux.data", "a.", "s1."])
def test_ids_windows_cannot_store_are_refused(store, make_meta, bad_id):
    with pytest.raises(StorageError, match="Windows"):
        store.create(make_meta(bad_id))


def test_sanitised_ids_are_windows_safe():
    assert sanitize_session_id("CON") == "CON_"
    assert sanitize_session_id("nul.txt") == "nul_txt_"
    assert sanitize_session_id("a.") == "a"
    assert sanitize_session_id("CONsole") == "CONsole"


def test_a_second_writer_is_refused(store, make_meta):
    writer = store.create(make_meta("s1"))
    try:
        with pytest.raises(StorageError, match="being written by another"):
            store.resume("s1")
        assert store.list()[0].is_active
    finally:
        writer.close()
    assert not store.list()[0].is_active


def test_the_app_removes_leftovers_at_start(sessions_dir, tmp_path):
    from robota_gui.app import build_services
    from robota_gui.config import Config, SessionsConfig

    old = sessions_dir / ".creating-s1-0123abcd"
    old.mkdir()
    os.utime(old, (time.time() - 3600,) * 2)
    config = Config(sessions=SessionsConfig(root=str(sessions_dir)))
    services = build_services(
        config, profile_dir=tmp_path / "p", use_joystick=False, start_teleop=False
    )
    services.close()
    assert not old.exists() and services.problems == []


def test_trial_columns_name_the_record_fields():
    from robota_gui.storage import TrialRecord
    from robota_gui.storage.trial_log import TrialColumn

    assert [c.name.lower() for c in TrialColumn] == list(TrialRecord._fields)
    assert [c.value for c in TrialColumn] == list(range(len(TrialRecord._fields)))
