"""Private files (issue 29, item 6): what the store creates is readable by its owner only.

A whole session life (create, samples, trials, a discard, a crash with a torn tail and an
orphan, close, a CSV export in one process and in workers, the folder claim) and then every
file and folder made is checked: 0600 and 0700, or 0640 and 0750 with the lab-group setting.
Run as root, another account (nobody) then tries to read each file and list each folder.
"""

from __future__ import annotations

import os
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest

from robota_gui.storage import SessionStore, export_csv
from robota_gui.storage.folder_claim import SessionsFolderClaim
from robota_gui.storage.session_folder import GROUP_READABLE_ENV
from robota_gui.storage.session_store import LOG_FILE

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX modes")

NOBODY = 65534


def _life(root: Path, out_dir: Path, make_meta, add_trial) -> list[Path]:
    """Everything the store makes in a session's life; returns the paths it made."""
    store = SessionStore(root)  # the sessions folder does not exist yet: the store makes it
    claim = SessionsFolderClaim.try_claim(root)
    assert claim is not None and claim.is_held
    for sid in ("s1", "s2"):
        writer = store.create(make_meta(sid))
        writer.write_samples(1, t_s=np.arange(3.0))
        add_trial(writer)
        add_trial(writer, 1)
        writer.discard(2, "wrong ball")
        writer.write_samples(3, t_s=np.arange(2.0))  # then a crash before its row
        writer.release()
        with open(store.folder(sid) / LOG_FILE, "ab") as fh:
            fh.write(b'[3,"to')
        store.close_session(sid)  # torn tail and orphan into recovered/
    out_dir.mkdir(mode=0o700)
    assert export_csv(store, None, out_dir / "one.csv", workers=1).ok
    assert export_csv(store, None, out_dir / "two.csv", workers=2).ok
    claim.release()
    made = [root, *sorted(root.rglob("*")), out_dir / "one.csv", out_dir / "two.csv"]
    assert any(p.parent.name == "recovered" for p in made)
    assert not [p for p in out_dir.iterdir() if p.name.startswith(".")]  # no part left
    return made


def _modes(paths: list[Path]) -> dict[str, str]:
    return {str(p): oct(stat.S_IMODE(os.lstat(p).st_mode)) for p in paths if not p.is_symlink()}


@pytest.mark.parametrize("group", [False, True], ids=["owner-only", "lab-group"])
def test_everything_made_is_private(tmp_path, make_meta, add_trial, monkeypatch, group):
    if group:
        monkeypatch.setenv(GROUP_READABLE_ENV, "1")
    else:
        monkeypatch.delenv(GROUP_READABLE_ENV, raising=False)
    made = _life(tmp_path / "sessions", tmp_path / "exports", make_meta, add_trial)
    file_mode, dir_mode = ("0o640", "0o750") if group else ("0o600", "0o700")
    expected = {str(p): dir_mode if p.is_dir() else file_mode for p in made}
    assert _modes(made) == expected


# As another account: list every folder and read a byte of every file, printing each path
# that could be read (a shell, since that account cannot reach this test's Python).
_READER = (
    'for p; do if [ -d "$p" ]; then ls "$p" >/dev/null 2>&1 && echo "$p"; '
    'else head -c1 "$p" >/dev/null 2>&1 && echo "$p"; fi; done; exit 0'
)


def _as_nobody(paths: list[str], *, gid: int = NOBODY) -> subprocess.CompletedProcess:
    def drop() -> None:
        os.setgroups([gid])
        os.setgid(gid)
        os.setuid(NOBODY)

    return subprocess.run(
        ["/bin/sh", "-c", _READER, "sh", *paths],
        preexec_fn=drop,
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to act as another account")
@pytest.mark.parametrize("group", [False, True], ids=["owner-only", "lab-group"])
def test_another_account_reads_no_session_file(make_meta, add_trial, monkeypatch, group):
    import tempfile

    if group:
        monkeypatch.setenv(GROUP_READABLE_ENV, "1")
    else:
        monkeypatch.delenv(GROUP_READABLE_ENV, raising=False)
    # A folder every account may enter (as a lab's shared disk), so that only the modes the
    # store gives decide who reads what.
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        base = Path(tmp)
        base.chmod(0o755)
        made = _life(base / "sessions", base / "exports", make_meta, add_trial)
        (base / "exports").chmod(0o755)  # the folder is the user's; the files are the store's
        paths = [str(p) for p in made]
        other = _as_nobody(paths)
        assert other.returncode == 0, other.stderr
        assert other.stdout.split() == []  # not one folder listed, not one byte read
        if group:  # an account of the files' group (root's group here) reads them all
            same_group = _as_nobody(paths, gid=os.getgid())
            assert same_group.returncode == 0, same_group.stderr
            assert sorted(same_group.stdout.split()) == sorted(paths)
