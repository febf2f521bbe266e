"""Logging set-up through the real command line: the log file, its path in --help, the options
on every command, and faults on stderr in the commands' words."""

from __future__ import annotations

import logging
import shlex
import subprocess
import sys

import pytest

from robota_gui.cli import main
from robota_gui.logging_setup import LOG_FILE_ENV, configure_logging, default_log_path


def test_help_names_the_log_file(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps long lines
    assert f"Log file: {default_log_path()}" in out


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
