"""Logging set-up through the real command line: the log file, its path in --help, the options
on every command, and faults on stderr in the commands' words."""

from __future__ import annotations

import errno
import logging
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from robota_gui.cli import main
from robota_gui.logging_setup import (
    LOG_FILE_ENV,
    configure_logging,
    default_log_path,
    log_file_problem,
)


def test_help_names_the_log_file(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    # argparse wraps long lines, also after a hyphen inside the path.
    out = "".join(capsys.readouterr().out.split())
    assert f"Logfile:{default_log_path()}" in out


@pytest.mark.parametrize("where", ["before", "after"])
def test_log_options_work_on_every_command(tmp_path, capsys, where):
    log_file = tmp_path / "a" / "b.log"
    options = ["--log-level", "INFO", "--log-file", str(log_file)]
    command = ["--sessions", str(tmp_path / "nowhere"), "sessions", "show", "zz"]
    argv = [*options, *command] if where == "before" else [*command, *options]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("robota-gui: there is no session zz")  # the old wording, via logging
    for handler in logging.getLogger().handlers:
        handler.flush()
    assert "ERROR" in log_file.read_text(encoding="utf-8")
    assert "there is no session zz" in log_file.read_text(encoding="utf-8")


def test_a_log_file_that_cannot_be_opened_is_said_and_the_command_runs(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert configure_logging("warning", blocker / "x.log") is None
    assert "cannot write the log file" in capsys.readouterr().err
    configure_logging("warning", tmp_path / "ok.log")


def test_the_default_log_file_is_in_the_users_log_folder(monkeypatch, tmp_path):
    monkeypatch.delenv(LOG_FILE_ENV)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    if sys.platform.startswith("linux"):
        assert default_log_path() == tmp_path / "state" / "robota-gui" / "log" / "robota-gui.log"
    assert default_log_path().name == "robota-gui.log"


def _hand_made_log_path(home: Path) -> Path:
    """The log's place as logging_setup computed it by hand before platformdirs."""
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or home / "AppData" / "Local")
        return base / "robota-gui" / "Logs" / "robota-gui.log"
    if sys.platform == "darwin":
        return home / "Library" / "Logs" / "robota-gui" / "robota-gui.log"
    state = os.environ.get("XDG_STATE_HOME") or str(home / ".local" / "state")
    return Path(state) / "robota-gui" / "log" / "robota-gui.log"


@pytest.mark.parametrize("has_xdg", [True, False], ids=["XDG_STATE_HOME", "HOME only"])
def test_platformdirs_keeps_the_log_where_it_was(monkeypatch, tmp_path, has_xdg):
    # The log file is not migrated: platformdirs names the folder the hand-made code did.
    monkeypatch.delenv(LOG_FILE_ENV)
    monkeypatch.setenv("HOME", str(tmp_path))
    if has_xdg:
        monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    else:
        monkeypatch.delenv("XDG_STATE_HOME", raising=False)
    assert default_log_path() == _hand_made_log_path(tmp_path)
    assert str(default_log_path()).startswith(str(tmp_path))


def test_a_closed_pipe_ends_quietly(tmp_path):
    # `robota-gui sessions list | head -1`: the reader goes away after one line.
    sessions = tmp_path / "s"
    for i in range(2000):
        (sessions / f"s{i:04d}").mkdir(parents=True)  # broken sessions: a long listing
    command = f"{shlex.quote(sys.executable)} -m robota_gui --sessions {sessions} sessions list"
    pipe = subprocess.run(
        f"{command} | head -1",
        shell=True,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert pipe.stdout.startswith("ID")
    assert "Traceback" not in pipe.stderr and "BrokenPipe" not in pipe.stderr, pipe.stderr


def _unwritable_log_files(tmp_path) -> list[str]:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    paths = [str(tmp_path), str(a_file / "x.log")]
    if os.path.exists("/dev/full"):
        paths.append("/dev/full")  # every write fails with "No space left on device"
    return paths


def test_a_log_file_given_that_cannot_be_written_is_refused_before_the_command(tmp_path, capsys):
    """Issue 29, item 8: `--log-file /dev/full` gave no word at all."""
    for path in _unwritable_log_files(tmp_path):
        with pytest.raises(SystemExit) as caught:
            main(["--log-file", path, "ports"])
        err = capsys.readouterr().err
        assert caught.value.code == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert f"argument --log-file: cannot write the log file {path}" in lines[0], err
    assert "a device" in log_file_problem("/dev/full") if os.path.exists("/dev/full") else True
    assert "a folder" in log_file_problem(tmp_path)
    assert log_file_problem(os.devnull) == ""  # the usual way to keep no log
    assert log_file_problem(tmp_path / "new" / "deeper" / "x.log") == ""


class _FullDisk:
    """A log stream whose writes fail, as on a full disk, while `disk["full"]`."""

    def __init__(self, real, disk: dict) -> None:
        self.real = real
        self.disk = disk

    def write(self, text: str) -> int:
        if self.disk["full"]:
            raise OSError(errno.ENOSPC, "No space left on device")
        return self.real.write(text)

    def __getattr__(self, name: str):
        return getattr(self.real, name)


def test_a_full_disk_is_said_once_in_words_and_the_loss_noted_after(tmp_path, capsys):
    path = configure_logging("info", tmp_path / "x.log")
    handler = next(
        h for h in logging.getLogger().handlers if getattr(h, "baseFilename", "") == str(path)
    )
    disk = {"full": True}
    real_open = handler._open
    handler._open = lambda: _FullDisk(real_open(), disk)  # each reopening meets it too
    handler.stream.close()
    handler.stream = handler._open()
    log = logging.getLogger("robota_gui.test")
    for i in range(5):
        log.info("record %d", i)
    err = capsys.readouterr().err
    assert "Logging error" not in err and "Traceback" not in err, err
    assert err.count("cannot write the log file") == 1, err
    assert "No space left on device" in err
    disk["full"] = False
    log.info("the disk has room again")
    handler.flush()
    text = path.read_text(encoding="utf-8")
    assert "5 log record(s) were lost while the log file could not be written" in text
    assert "the disk has room again" in text and "record 0" not in text


def test_under_a_file_size_limit_the_log_never_prints_a_logging_traceback(tmp_path):
    resource = pytest.importorskip("resource")
    log_file = tmp_path / "limited.log"
    script = (
        "import logging\n"
        "from robota_gui.logging_setup import configure_logging\n"
        f"configure_logging('info', {str(log_file)!r})\n"
        "log = logging.getLogger('robota_gui.test')\n"
        "for i in range(50):\n"
        "    log.info('line %d %s', i, 'x' * (2000 if i % 10 == 9 else 20))\n"
        "print('done')\n"
    )

    def limit_file_size() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (1000, 1000))

    run = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=limit_file_size,
    )
    assert run.returncode == 0 and run.stdout.strip() == "done", run.stderr
    assert "Logging error" not in run.stderr and "Traceback" not in run.stderr, run.stderr
    assert run.stderr.count("cannot write the log file") == 1, run.stderr
    # The short lines around the long ones still reach a file: it rotates below the limit.
    written = "".join(p.read_text(encoding="utf-8", errors="replace")
                      for p in tmp_path.glob("limited.log*"))  # fmt: skip
    assert "line 48 " in written


def _flushed_text(path) -> str:
    for handler in logging.getLogger().handlers:
        handler.flush()
    return path.read_text(encoding="utf-8")


def test_a_learn_run_is_in_the_log_from_both_processes(tmp_path):
    """Issue 25, item 1: after a day's work the log was 0 bytes. The robot runs in the control
    core's process: its connect and disconnect reach the same file as the command's lines."""
    log_file = tmp_path / "log" / "robota-gui.log"
    argv = ["--sessions", str(tmp_path / "s"), "--log-file", str(log_file),
            "learn", "--trials", "3", "--fast", "--quiet", "--session-id", "logged"]  # fmt: skip
    assert main(argv) == 0
    text = _flushed_text(log_file)
    # The lines come from the learning session itself, so the window's runs log them too.
    assert "robota_gui.experiments.learning_session: learning session logged started" in text
    n_trials = text.count("learning session logged: trial ")
    assert n_trials >= 3 + 5, text  # 5 initial points, then 3 robot trials (and training)
    assert "learning session logged ended: " in text
    # From the control core's process: its own pid, the same file.
    assert "robota_gui.robot.connection: connected to " in text and " on sim " in text
    assert "robota_gui.robot.connection: disconnected from sim" in text
    if sys.platform != "win32":
        assert log_file.stat().st_mode & 0o777 == 0o600  # issue 29, item 6
        assert log_file.parent.stat().st_mode & 0o777 == 0o700


def test_an_old_log_readable_by_others_is_made_private(tmp_path):
    log_file = tmp_path / "old.log"
    log_file.write_text("from an older version\n")
    log_file.chmod(0o644)
    configure_logging("warning", log_file)
    logging.getLogger("robota_gui.test").warning("a line")
    assert "a line" in _flushed_text(log_file)
    if sys.platform != "win32":
        assert log_file.stat().st_mode & 0o777 == 0o600


def test_a_file_rotated_by_another_process_is_followed(tmp_path):
    # The control core and the window write one file; either may rotate it.
    log_file = tmp_path / "shared.log"
    configure_logging("info", log_file)
    log = logging.getLogger("robota_gui.test")
    log.info("before the other process rotated it")
    log_file.rename(tmp_path / "shared.log.1")  # what the other process's rotation does
    log.info("after it")
    assert "after it" in _flushed_text(log_file)
    assert "after it" not in (tmp_path / "shared.log.1").read_text(encoding="utf-8")
