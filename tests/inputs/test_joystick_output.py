"""`joystick` off a terminal (issue 25, item 12): a line when the state changes, not one per
refresh; on a terminal (a pty) one line redrawn in place."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys

import pytest

from robota_gui.cli import main


def _state_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if "| x " in line]


def test_piped_it_prints_the_state_once_while_it_stays_the_same(tmp_path, capsys):
    assert main(["joystick", "--seconds", "0.6", "--profiles", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    # Refreshed ten times a second for 0.6 s: the hand-made loop printed about six copies.
    lines = _state_lines(out)
    assert len(lines) == 1, out
    assert "STOP (no joystick connected)" in lines[0]


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pty")
def test_on_a_terminal_the_state_line_is_redrawn_in_place(tmp_path):
    master, slave = os.openpty()
    cmd = [sys.executable, "-m", "robota_gui", "joystick", "--seconds", "0.6"]
    try:
        proc = subprocess.run(
            [*cmd, "--profiles", str(tmp_path)], stdout=slave, stderr=subprocess.PIPE,
            timeout=120, env={**os.environ, "SDL_VIDEODRIVER": "dummy"},
        )  # fmt: skip
    finally:
        os.close(slave)
    chunks = []
    with contextlib.suppress(OSError):  # EIO: the other end is closed and drained
        while chunk := os.read(master, 65536):
            chunks.append(chunk)
    seen = b"".join(chunks)
    os.close(master)
    assert proc.returncode == 0, proc.stderr
    text = seen.decode(errors="replace")
    assert text.count("\r\x1b[K") >= 2  # redrawn, at least twice in 0.6 s
    rows = [row for row in text.split("\n") if "| x " in row]
    assert len(rows) == 1  # ... all on one line of the terminal, ended once
