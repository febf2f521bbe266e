"""Planted symbolic links: no write, move or delete of the store ever reaches outside the session.

Each case of issue 29 plants a link in a session (or makes the session folder itself a link),
runs the doors an operator uses (`sessions list/show/close`, resume, discard, export, the
samples reader), and hashes a folder outside the sessions folder before and after: not one byte,
name or mode may change there.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import stat
import time
from pathlib import Path

import numpy as np
import pytest

from robota_gui.cli import main
from robota_gui.storage import SessionStore, StorageError, export_csv
from robota_gui.storage.folder_claim import CLAIM_FILE, SessionsFolderClaim
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line, parse_log

pytestmark = pytest.mark.skipif(os.name != "posix", reason="symbolic links as on POSIX")


def _npz(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _snapshot(folder: Path) -> dict[str, tuple]:
    """Every entry under `folder` (links not followed): its kind, mode and content hash."""
    out: dict[str, tuple] = {}
    for dirpath, dirnames, filenames in os.walk(folder, followlinks=False):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            st = os.lstat(path)
            if stat.S_ISLNK(st.st_mode):
                out[str(path.relative_to(folder))] = ("link", os.readlink(path))
            elif stat.S_ISDIR(st.st_mode):
                out[str(path.relative_to(folder))] = ("dir", st.st_mode)
            else:
                digest = hashlib.sha256(path.read_bytes()).hexdigest()
                out[str(path.relative_to(folder))] = ("file", st.st_mode, st.st_size, digest)
    return out


@pytest.fixture
def outside(tmp_path) -> Path:
    """A folder beside the sessions folder with files an attacker would like changed."""
    folder = tmp_path / "outside"
    folder.mkdir()
    # ends without a newline: a close through a link to it would cut its "torn" tail
    (folder / "notes.txt").write_bytes(b"line one\nline two, 29 bytes without a newline")
    (folder / "secret.npz").write_bytes(_npz(secret=np.arange(4.0)))
    (folder / "trial_000004.npz").write_bytes(_npz(t_s=np.arange(2.0)))
    (folder / "trial_000099.npz").write_bytes(_npz(t_s=np.arange(3.0)))
    (folder / "recovered").mkdir()
    return folder


@pytest.fixture
def crashed(store, make_meta, add_trial) -> SessionStore:
    """'good' (closed) and 's1': 3 trials with samples, left open by a crash with a torn
    tail, so that `sessions close` has something to write, trim and move."""
    writer = store.create(make_meta("good"))
    add_trial(writer)
    writer.close()
    writer = store.create(make_meta("s1"))
    for i in range(3):
        writer.write_samples(writer.next_trial_index, t_s=np.arange(3.0))
        add_trial(writer, i)
    writer.release()
    with open(store.folder("s1") / LOG_FILE, "ab") as fh:
        fh.write(b'[4,"torn')
    return store


def _link(path: Path, target: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        os.rename(path, path.with_name(path.name + ".real"))
    elif path.exists() or path.is_symlink():
        path.unlink()
    path.symlink_to(target)


def _doors(store: SessionStore, sid: str, caplog, tmp_path) -> list[str]:
    """Close, resume and discard `sid` (each must be refused), list/show/export it (each must
    report it); returns the refusals' messages."""
    root = str(store.root)
    messages = []
    caplog.clear()
    with caplog.at_level(logging.ERROR):
        assert main(["--sessions", root, "sessions", "close", sid]) == 1
    messages.append(caplog.text)
    for act in (lambda: store.resume(sid), lambda: store.discard(sid, 1, "test")):
        with pytest.raises(StorageError) as refused:
            act()
        messages.append(str(refused.value))
    summaries = {s.session_id: s for s in store.list()}
    assert summaries[sid].problems, "the link is listed as a problem"
    assert summaries["good"].problems == ()
    report = export_csv(store, None, tmp_path / "all.csv", workers=1)
    assert not report.ok and any(p.startswith(f"{sid}: ") for p in report.problems)
    return messages


def test_trials_jsonl_linked_to_an_outside_file(crashed, outside, caplog, tmp_path):
    log = crashed.folder("s1") / LOG_FILE
    _link(log, outside / "notes.txt")
    before = _snapshot(outside)
    for message in _doors(crashed, "s1", caplog, tmp_path):
        assert f"{log} is a symbolic link" in message
    assert _snapshot(outside) == before


def test_a_session_folder_that_is_a_link_is_listed_never_written(
    crashed, outside, caplog, tmp_path, capsys
):
    # A whole crashed session outside (torn tail, orphan samples), linked into the folder.
    os.rename(crashed.folder("s1"), outside / "s1-real")
    (outside / "s1-real" / "samples" / "trial_000004.npz").write_bytes(_npz(x=np.ones(2)))
    crashed.folder("s1").symlink_to(outside / "s1-real", target_is_directory=True)
    before = _snapshot(outside)
    for message in _doors(crashed, "s1", caplog, tmp_path):
        assert "is a symbolic link" in message
    assert main(["--sessions", str(crashed.root), "sessions", "show", "s1"]) == 1
    assert "PROBLEM" in capsys.readouterr().out
    assert main(["--sessions", str(crashed.root), "sessions", "list"]) == 0
    listing = capsys.readouterr().out
    assert any(line.startswith("s1 ") and "problem" in line for line in listing.splitlines())
    assert crashed.load("s1").trials == ()  # nothing read through it either
    assert _snapshot(outside) == before


def test_recovered_linked_to_an_outside_folder(crashed, outside, caplog, tmp_path):
    folder = crashed.folder("s1")
    _link(folder / "recovered", outside / "recovered")
    log_before = (folder / LOG_FILE).read_bytes()
    before = _snapshot(outside)
    for message in _doors(crashed, "s1", caplog, tmp_path):
        assert f"{folder / 'recovered'} is a symbolic link" in message
    assert _snapshot(outside) == before
    assert (folder / LOG_FILE).read_bytes() == log_before  # the tail was not trimmed either


def test_samples_linked_to_an_outside_folder(crashed, outside, caplog, tmp_path):
    folder = crashed.folder("s1")
    _link(folder / "samples", outside)  # holds trial_000004.npz: the "coming trial's" name
    before = _snapshot(outside)
    for message in _doors(crashed, "s1", caplog, tmp_path):
        assert f"{folder / 'samples'} is a symbolic link" in message
    with pytest.raises(StorageError, match="symbolic link"):
        crashed.load_samples("s1", 1)
    assert _snapshot(outside) == before


def test_a_dangling_lock_link_creates_nothing(crashed, outside, caplog, tmp_path):
    folder = crashed.folder("s1")
    target = outside / "created-by-the-store"
    _link(folder / ".lock", target)
    before = _snapshot(outside)
    for message in _doors(crashed, "s1", caplog, tmp_path):
        assert f"{folder / '.lock'} is a symbolic link" in message
    assert not target.exists() and _snapshot(outside) == before


def test_a_live_writer_never_writes_through_a_link_swapped_in(store, make_meta, add_trial, outside):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    folder = store.folder("s1")
    _link(folder / "samples", outside)
    before = _snapshot(outside)
    with pytest.raises(StorageError, match="samples is a symbolic link"):
        writer.write_samples(2, t_s=np.arange(3.0))
    add_trial(writer)  # the log itself stays writable: it is a real file inside
    writer.close()
    assert _snapshot(outside) == before
    assert [t.trial_index for t in store.load("s1").trials] == [1, 2]


@pytest.mark.parametrize("how", ["dotdot", "absolute", "link-inside"])
def test_rows_naming_samples_outside_are_refused(store, make_meta, add_trial, outside, how):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    writer.close()
    folder = store.folder("s1")
    if how == "link-inside":
        name = "samples/trial_000001.npz"
        (folder / name).symlink_to(outside / "secret.npz")
    else:
        name = "../../outside/secret.npz" if how == "dotdot" else str(outside / "secret.npz")
    assert (folder / name).resolve() == (outside / "secret.npz").resolve()
    log = folder / LOG_FILE
    records = parse_log(log.read_bytes())[0]
    row = records[1]
    row[12] = name  # samples_file
    log.write_bytes(b"".join(map(encode_log_line, records)))
    before = _snapshot(outside)
    session = store.load("s1")
    if how == "link-inside":
        assert [t.samples_file for t in session.trials] == [name]
        with pytest.raises(StorageError, match="symbolic link"):
            store.load_samples("s1", 1)
    else:
        # the row is a problem, never a trial, and its file is never opened
        assert session.trials == ()
        assert any("samples_file" in p for p in session.problems), session.problems
        with pytest.raises(StorageError):
            store.load_samples("s1", 1)
    assert _snapshot(outside) == before


def test_the_folder_claim_never_truncates_through_a_link(sessions_dir, outside):
    (sessions_dir / CLAIM_FILE).symlink_to(outside / "notes.txt")
    before = _snapshot(outside)
    claim = SessionsFolderClaim.try_claim(sessions_dir)
    assert claim is not None and not claim.is_held
    SessionsFolderClaim.holder(sessions_dir)
    assert _snapshot(outside) == before


def test_leftovers_holding_a_link_are_never_followed(store, outside):
    old = store.root / ".creating-s1-0123abcd"
    old.mkdir()
    (old / "samples").symlink_to(outside, target_is_directory=True)
    (old / "session.json").symlink_to(outside / "notes.txt")
    an_hour_ago = time.time() - 3600
    os.utime(old, (an_hour_ago, an_hour_ago))
    before = _snapshot(outside)
    store.remove_leftovers()
    assert _snapshot(outside) == before


def test_a_fifo_in_place_of_the_log_does_not_hang(crashed, caplog, tmp_path):
    log = crashed.folder("s1") / LOG_FILE
    log.unlink()
    os.mkfifo(log)
    session = crashed.load("s1")  # returns: a FIFO is never opened as the log
    assert any("not a regular file" in p for p in session.problems)
    with pytest.raises(StorageError):
        crashed.close_session("s1")
