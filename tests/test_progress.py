"""Progress through tqdm (issues 25 and 27): rate and ETA, redrawn in place on a terminal, and
one line when stderr is a pipe or a file (the hand-made bars wrote one line per trial)."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re

import pytest

from robota_gui.cli import main
from robota_gui.progress import Progress


def test_off_a_terminal_200_steps_give_one_line():
    stream = io.StringIO()
    with Progress("learning", 200, unit="trial", stream=stream) as bar:
        for n in range(1, 201):
            bar.update(n, f"{n // 2} successes")
    text = stream.getvalue()
    assert text.count("\n") == 1 and "\r" not in text
    assert text.startswith("learning: 100% 200/200 [")
    assert "trial/s" in text and "100 successes" in text


def test_nothing_is_written_when_disabled_or_nothing_happened():
    disabled, idle = io.StringIO(), io.StringIO()
    with Progress("x", 3, stream=disabled, enabled=False) as bar:  # learn --quiet
        bar.update(3)
    Progress("x", 3, stream=idle).close()  # never updated
    assert disabled.getvalue() == idle.getvalue() == ""


def test_an_unknown_total_still_gives_the_rate():
    stream = io.StringIO()
    with Progress("exporting", None, unit="session", stream=stream) as bar:
        bar.update(7)
    assert re.match(r"exporting: 7 ?session \[\d\d:\d\d, .*session/s\]\n$", stream.getvalue())


def _on_a_pty(work) -> str:
    """What `work(terminal)` writes to a pty, as the terminal shows it."""
    master, slave = os.openpty()
    terminal = open(slave, "w", encoding="utf-8", closefd=True)  # noqa: SIM115
    chunks = []
    try:
        work(terminal)
        terminal.flush()
        os.set_blocking(master, False)
        with contextlib.suppress(OSError):  # nothing more to read
            while chunk := os.read(master, 65536):
                chunks.append(chunk)
    finally:
        terminal.close()
        os.close(master)
    return b"".join(chunks).decode("utf-8", errors="replace")


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pty")
def test_on_a_terminal_the_bar_is_redrawn_with_rate_and_eta():
    def work(terminal):
        with Progress("learning", 50, unit="trial", stream=terminal) as bar:
            for n in range(1, 51):
                bar.update(n)
                if n == 25:
                    bar._bar.refresh()  # a draw mid-way

    text = _on_a_pty(work)
    assert "\r" in text and text.count("\n") == 1  # redrawn in place; the last one stays
    assert "25/50 [" in text and "<" in text.split("25/50 [")[1]  # elapsed<remaining: ETA
    assert "50/50" in text and "trial/s" in text


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pty")
def test_a_warning_on_the_terminal_takes_its_own_line_and_the_bar_goes_on():
    root = logging.getLogger()

    def work(terminal):
        handler = logging.StreamHandler(terminal)
        root.addHandler(handler)
        try:
            with Progress("learning", 4, unit="trial", stream=terminal) as bar:
                bar.update(2)
                logging.getLogger("robota_gui.test").warning("the link hiccuped")
                bar.update(4)
            assert "emit" not in vars(handler)  # given back as it was
        finally:
            root.removeHandler(handler)

    text = _on_a_pty(work)
    assert "\rthe link hiccuped\r\n" in text  # the bar was cleared first, not glued to
    assert text.index("the link hiccuped") < text.rindex("4/4")  # drawn again below it


def test_learn_piped_writes_one_progress_line(tmp_path, capsys):
    argv = ["--sessions", str(tmp_path / "s"), "learn", "--oracle", "fitness", "--fast"]
    assert main([*argv, "--trials", "30", "--session-id", "piped"]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("learning:")]
    assert len(lines) == 1, err
    assert "30/30" in lines[0] and "trial/s" in lines[0] and "fitness:" in lines[0]
