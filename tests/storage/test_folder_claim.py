"""The sessions-folder claim through filelock (issue 27: fcntl alone held nothing on Windows)
keeps what it did: a second claim fails while one is held, in this process or another, the
holder is named, and a holder that crashes leaves the folder free."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from robota_gui.storage.folder_claim import CLAIM_FILE, HOLDER_FILE, SessionsFolderClaim

_HOLD = textwrap.dedent(
    """
    import sys
    from robota_gui.storage.folder_claim import SessionsFolderClaim
    claim = SessionsFolderClaim.try_claim(sys.argv[1])
    print("held" if claim is not None and claim.is_held else "refused", flush=True)
    sys.stdin.read()  # hold until killed
    """
)


@pytest.fixture
def holder_process(tmp_path):
    child = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(tmp_path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "held"
        yield child
    finally:
        if child.poll() is None:
            child.kill()
        child.wait(timeout=60)


def test_another_process_holds_it_until_it_crashes(tmp_path, holder_process):
    assert SessionsFolderClaim.try_claim(tmp_path) is None
    holder = SessionsFolderClaim.holder(tmp_path)
    assert holder.pid == str(holder_process.pid)
    assert f"process {holder_process.pid}" in holder.words()
    if os.name == "posix":
        holder_process.send_signal(signal.SIGKILL)  # no release: the OS drops the lock
    else:
        holder_process.kill()
    holder_process.wait(timeout=60)
    claim = SessionsFolderClaim.try_claim(tmp_path)
    assert claim is not None and claim.is_held
    assert SessionsFolderClaim.holder(tmp_path).pid == str(os.getpid())
    claim.release()


def test_a_second_claim_in_this_process_fails_and_release_frees_it(tmp_path):
    first = SessionsFolderClaim.try_claim(tmp_path / "new")  # the folder is made
    assert first is not None and first.is_held
    assert (tmp_path / "new" / CLAIM_FILE).is_file()
    assert SessionsFolderClaim.try_claim(tmp_path / "new") is None
    first.release()
    first.release()  # idempotent
    assert not (tmp_path / "new" / HOLDER_FILE).exists()
    second = SessionsFolderClaim.try_claim(tmp_path / "new")
    assert second is not None and second.is_held
    second.release()


@pytest.mark.skipif(os.name != "posix", reason="a FIFO")
def test_something_else_in_the_lock_file_s_place_holds_nothing(tmp_path):
    os.mkfifo(tmp_path / CLAIM_FILE)
    claim = SessionsFolderClaim.try_claim(tmp_path)
    assert claim is not None and not claim.is_held
