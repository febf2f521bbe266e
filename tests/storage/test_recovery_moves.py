"""Recovery never moves data it did not have to (issue 29, item 2).

`sessions close`, resume and discard set aside only what they can show to be torn: the bytes
after the log's last newline, the samples file of the trial that was being saved (the one after
the last committed row) and the writer's own temporary files. Nothing at all moves when the log
is empty, missing, a folder or has a damaged header, when the session was already closed, or
when the record that follows the recovery cannot be written (a real file-size limit here).
"""

from __future__ import annotations

import hashlib
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robota_gui.cli import main
from robota_gui.storage import SessionStore, StorageError
from robota_gui.storage.session_store import LOG_FILE

pytestmark = pytest.mark.skipif(os.name != "posix", reason="rlimits and fifos as on POSIX")


def _snapshot(folder: Path) -> dict[str, str]:
    """Every entry under the session folder with its content hash ("dir" for a folder)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames:
            out[str((Path(dirpath) / name).relative_to(folder))] = "dir"
        for name in filenames:
            path = Path(dirpath) / name
            out[str(path.relative_to(folder))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


@pytest.fixture
def crashed(store, make_meta, add_trial) -> SessionStore:
    """'s1': 3 trials with samples, then a crash after the samples of trial 4 and in the
    middle of its row; a samples file no writer made (`trial_000009.npz`) beside them."""
    writer = store.create(make_meta("s1"))
    for i in range(3):
        writer.write_samples(writer.next_trial_index, t_s=np.arange(3.0) + i)
        add_trial(writer, i)
    writer.write_samples(4, t_s=np.arange(5.0))
    writer.release()
    folder = store.folder("s1")
    with open(folder / LOG_FILE, "ab") as fh:
        fh.write(b'[4,"torn')
    np.savez(folder / "samples" / "trial_000009.npz", t_s=np.zeros(2))
    return store


def _damage(folder: Path, how: str) -> None:
    log = folder / LOG_FILE
    if how == "empty":
        log.write_bytes(b"")
    elif how == "missing":
        log.unlink()
    elif how == "a folder":
        log.unlink()
        log.mkdir()
    elif how == "damaged header":
        data = log.read_bytes()
        log.write_bytes(data.replace(b'"schema_version":3', b'"schema_version":4', 1))
    else:
        raise AssertionError(how)


@pytest.mark.parametrize("how", ["empty", "missing", "a folder", "damaged header"])
def test_a_log_that_cannot_be_trusted_moves_nothing(crashed, how, caplog):
    folder = crashed.folder("s1")
    _damage(folder, how)
    before = _snapshot(folder)
    caplog.set_level(logging.ERROR)
    assert main(["--sessions", str(crashed.root), "sessions", "close", "s1"]) == 1
    for act in (lambda: crashed.resume("s1"), lambda: crashed.discard("s1", 1, "x")):
        with pytest.raises(StorageError):
            act()
    assert _snapshot(folder) == before
    assert not (folder / "recovered").exists()


def test_an_already_closed_session_is_left_as_it_is(store, make_meta, add_trial, capsys):
    writer = store.create(make_meta("s1"))
    add_trial(writer)
    writer.close()
    folder = store.folder("s1")
    np.savez(folder / "samples" / "trial_000002.npz", t_s=np.zeros(2))  # a later copy-in
    before = _snapshot(folder)
    assert main(["--sessions", str(store.root), "sessions", "close", "s1"]) == 0
    assert "was already closed; nothing was changed" in capsys.readouterr().out
    assert _snapshot(folder) == before


def test_only_what_is_shown_to_be_torn_is_set_aside(crashed, capsys):
    folder = crashed.folder("s1")
    session = crashed.load("s1")
    assert session.orphan_samples == ("samples/trial_000004.npz",)
    assert any("trial_000009.npz" in w and "left in place" in w for w in session.warnings)
    assert main(["--sessions", str(crashed.root), "sessions", "close", "s1"]) == 0
    out = capsys.readouterr().out
    assert "1 orphan samples file(s) moved" in out and "set aside" in out
    names = sorted(p.name for p in (folder / "samples").iterdir())
    assert names == [f"trial_00000{i}.npz" for i in (1, 2, 3, 9)]
    recovered = sorted(p.name for p in (folder / "recovered").iterdir())
    assert len(recovered) == 2 and recovered[0].endswith("-trial_000004.npz")
    assert recovered[1].startswith("torn-")
    assert (folder / "recovered" / recovered[1]).read_bytes() == b'[4,"torn'
    for i in (1, 2, 3):  # the committed trials' samples are where their rows say
        np.testing.assert_array_equal(crashed.load_samples("s1", i)["t_s"], np.arange(3.0) + i - 1)


def test_with_a_damaged_row_no_samples_file_moves(crashed):
    folder = crashed.folder("s1")
    log = folder / LOG_FILE
    lines = log.read_bytes().split(b"\n")
    assert b"252.0" in lines[3]
    lines[3] = lines[3].replace(b"252.0", b"253.0")  # trial 3's ΔT, by hand: fails its check
    log.write_bytes(b"\n".join(lines))
    session = crashed.load("s1")
    assert session.problems and session.orphan_samples == ()
    closed = crashed.close_session("s1")  # the torn tail goes; trial_000004 is not shown torn
    assert not closed.is_open
    assert (folder / "samples" / "trial_000004.npz").exists()
    (only,) = [p.name for p in (folder / "recovered").iterdir()]
    assert only.startswith("torn-")
    # and a writer never writes over it
    writer = crashed.resume("s1")
    try:
        assert writer.next_trial_index == 3  # trial 3's row is not counted
        with pytest.raises(StorageError, match="already exists"):
            writer.write_samples(3, t_s=np.ones(3))
    finally:
        writer.release()
    np.testing.assert_array_equal(
        np.load(folder / "samples" / "trial_000003.npz")["t_s"], np.arange(3.0) + 2
    )


# The close (or resume) in a child process whose file-size limit is the log's size: its
# record after the recovery cannot be written (EFBIG), as on a full disk.
_LIMITED_CHILD = r"""
import resource, signal, sys
from robota_gui.storage import SessionStore, StorageError
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
root, sid, limit, act = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
store = SessionStore(root)
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
try:
    store.close_session(sid) if act == "close" else store.resume(sid)
except StorageError as exc:
    print("refused:", exc)
    sys.exit(3)
sys.exit(0)
"""


@pytest.mark.parametrize("act", ["close", "resume"])
def test_a_recovery_whose_record_fails_is_undone(crashed, act):
    folder = crashed.folder("s1")
    before = _snapshot(folder)
    limit = (folder / LOG_FILE).stat().st_size  # the trimmed log plus its record is more
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    done = subprocess.run(
        [sys.executable, "-c", _LIMITED_CHILD, str(crashed.root), "s1", str(limit), act],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert done.returncode == 3, done.stdout + done.stderr
    assert "could not" in done.stdout or "disk full" in done.stdout
    assert _snapshot(folder) == before  # the tail is back on the log, the samples in place
    closed = crashed.close_session("s1")  # and without the limit it recovers as usual
    assert not closed.is_open and len(closed.torn_files) == 1
