"""The simulator's pty folders (`robota-sim-*`): one left by a killed process is removed by the
next start, one whose owner lives stays, and nothing is followed through a link (issue 29,
item 7: 53 folders had piled up after SIGKILLs)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

from robota_gui.robot.sim_link import (
    OWNER_FILE,
    SIM_DIR_PREFIX,
    remove_stale_sim_folders,
    start_embedded_simulator,
)

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pty")

_HOLDER = textwrap.dedent(
    """
    import sys, time
    from robota_gui.robot.sim_link import start_embedded_simulator
    sim = start_embedded_simulator(seed=0, realtime=False)
    print(sim.url, flush=True)
    while True:
        time.sleep(1)
    """
)


@pytest.fixture
def temp_dir(tmp_path, monkeypatch) -> Path:
    """A temporary folder of the test's own, for this process and the children it starts."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    monkeypatch.setenv("TMPDIR", str(folder))
    return folder


def _start_holder() -> tuple[subprocess.Popen, Path]:
    """A process that holds the built-in simulator; returns it and its pty folder."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER], stdout=subprocess.PIPE, text=True, env=os.environ
    )
    assert proc.stdout is not None
    url = proc.stdout.readline().strip()  # blocks until the simulator is up (or it died)
    assert url, "the holder process did not start its simulator"
    return proc, Path(url).parent


def _sim_folders(temp_dir: Path) -> set[str]:
    return {p.name for p in temp_dir.iterdir() if p.name.startswith(SIM_DIR_PREFIX)}


def test_a_folder_left_by_a_killed_process_is_removed_by_the_next_start(temp_dir):
    proc, folder = _start_holder()
    assert (folder / OWNER_FILE).read_text().split()[0] == str(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    assert folder.is_dir()  # a SIGKILL runs no clean-up: the leftover of issue 29
    with start_embedded_simulator(seed=0, realtime=False) as sim:
        assert not folder.exists()
        assert _sim_folders(temp_dir) == {Path(sim.url).parent.name}
    assert _sim_folders(temp_dir) == set()  # a clean close removes its own


def test_a_live_owners_folder_stays(temp_dir):
    proc, folder = _start_holder()
    try:
        with start_embedded_simulator(seed=0, realtime=False):
            assert folder.is_dir() and (folder / "ttyROBOTA").exists()
        assert remove_stale_sim_folders() == []
        assert folder.is_dir()
    finally:
        proc.kill()
        proc.wait(10)
    assert remove_stale_sim_folders() == [str(folder)]


def test_a_pid_reused_by_another_process_does_not_keep_the_folder(temp_dir):
    # This test's own pid is alive, but the recorded start time is not its own: the owner
    # ended and the pid went to another process.
    folder = temp_dir / f"{SIM_DIR_PREFIX}{os.getpid()}-reused"
    folder.mkdir()
    (folder / OWNER_FILE).write_text(f"{os.getpid()} 1\n")
    (folder / "ttyROBOTA").symlink_to("/dev/pts/999999")
    if not Path(f"/proc/{os.getpid()}/stat").exists():
        pytest.skip("needs /proc to tell a reused pid")
    assert remove_stale_sim_folders() == [str(folder)]


def test_links_are_never_followed_and_foreign_content_stays(temp_dir, tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("precious")
    (outside / OWNER_FILE).write_text("999999999 1\n")
    dead_pid = 2**22 + 12345  # above Linux's largest pid: no such process
    # A folder name that is a link to an outside folder: neither it nor its content goes.
    (temp_dir / f"{SIM_DIR_PREFIX}{dead_pid}-link").symlink_to(outside)
    # A dead owner's folder whose pty link points at an outside file: the link goes, the file
    # stays.
    victim = tmp_path / "victim.txt"
    victim.write_text("precious too")
    dead = temp_dir / f"{SIM_DIR_PREFIX}{dead_pid}-dead"
    dead.mkdir()
    (dead / "ttyROBOTA").symlink_to(victim)
    # A dead owner's folder holding something no simulator writes: left alone.
    odd = temp_dir / f"{SIM_DIR_PREFIX}{dead_pid}-odd"
    odd.mkdir()
    (odd / "notes.txt").write_text("someone's")
    assert remove_stale_sim_folders() == [str(dead)]
    assert sorted(p.name for p in outside.iterdir()) == sorted([OWNER_FILE, "keep.txt"])
    assert victim.read_text() == "precious too"
    assert (odd / "notes.txt").exists()
    assert (temp_dir / f"{SIM_DIR_PREFIX}{dead_pid}-link").is_symlink()


def test_an_older_versions_folder_goes_once_its_pty_is_gone(temp_dir):
    # Folders made before the owner was recorded: no pid in the name.
    gone = temp_dir / f"{SIM_DIR_PREFIX}ab12cd34"
    gone.mkdir()
    (gone / "ttyROBOTA").symlink_to("/dev/pts/no-such-pty")
    fresh = temp_dir / f"{SIM_DIR_PREFIX}ef56gh78"
    fresh.mkdir()
    (fresh / "ttyROBOTA").symlink_to("/dev/pts/no-such-pty")
    an_hour_ago = time.time() - 3600
    os.utime(gone, (an_hour_ago, an_hour_ago))
    # The fresh one may be in the middle of being made by an older version: it stays.
    assert remove_stale_sim_folders() == [str(gone)]
    assert fresh.is_dir()
