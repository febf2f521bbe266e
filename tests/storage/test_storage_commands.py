"""The `sessions` and `export` sub-commands through robota_gui.cli.main."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from robota_gui.cli import main
from robota_gui.storage import read_csv
from robota_gui.storage.session_store import LOG_FILE


@pytest.fixture
def filled(store, make_meta, add_trial):
    writer = store.create(make_meta("h1", created_at="2026-12-01T10:00:00Z"))
    for i in range(4):
        add_trial(writer, i)
    writer.discard(2, "distracted")
    writer.close()
    writer = store.create(make_meta("l1", kind="learning", subject_id="", synthetic=True))
    add_trial(writer, outcome_source="fitness", fitness=0.5)
    writer.release()  # a crash: left open
    writer = store.create(make_meta("p1", pilot=True, subject_id="S99"))
    add_trial(writer)
    writer.close()
    return store


def test_sessions_list(filled, capsys):
    assert main(["--sessions", str(filled.root), "sessions", "list"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].split()[:3] == ["ID", "KIND", "SUBJECT"]
    h1 = next(line for line in lines if line.startswith("h1 "))
    assert "human" in h1 and "S07" in h1 and "closed" in h1
    assert h1.split()[6:9] == ["4", "2", "67"]  # trials, hits, hit% of the 3 not discarded
    l1 = next(line for line in lines if line.startswith("l1 "))
    assert "synthetic" in l1 and "UNCLOSED" in l1
    assert "pilot" in next(line for line in lines if line.startswith("p1 "))
    assert "sessions close ID" in out


def test_sessions_list_empty_and_default_root_from_config(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["sessions", "list"]) == 0
    assert f"no sessions in {tmp_path / 'sessions'}" in capsys.readouterr().out
    config = tmp_path / "lab.toml"
    config.write_text('[sessions]\nroot = "elsewhere"\n')
    assert main(["--config", str(config), "sessions", "list"]) == 0
    assert str(tmp_path / "elsewhere") in capsys.readouterr().out


def test_sessions_show(filled, capsys):
    assert main(["--sessions", str(filled.root), "sessions", "show", "h1", "--trials"]) == 0
    out = capsys.readouterr().out
    assert "subject   S07" in out and "operator  op-a" in out and "status    closed" in out
    assert "4: 2 hit, 1 miss, 0 aborted, 1 discarded" in out
    assert "DISCARDED: distracted" in out
    assert "robot     Robota serial R-1 firmware 2.1" in out


def test_sessions_show_reports_problems_and_bad_ids(filled, capsys):
    log = filled.folder("h1") / LOG_FILE
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:1] + lines[2:]))  # trial 1 removed by hand
    assert main(["--sessions", str(filled.root), "sessions", "show", "h1"]) == 1
    assert "PROBLEM   trial index 2 where 1 was expected" in capsys.readouterr().out
    assert main(["--sessions", str(filled.root), "sessions", "show", "../h1"]) == 1
    assert "invalid session id" in capsys.readouterr().err
    assert main(["--sessions", str(filled.root), "sessions", "show", "zz"]) == 1
    assert "there is no session zz" in capsys.readouterr().err


def test_sessions_close_recovers(filled, capsys):
    with open(filled.folder("l1") / LOG_FILE, "ab") as fh:
        fh.write(b'{"type":"trial","tri')
    assert main(["--sessions", str(filled.root), "sessions", "close", "l1"]) == 0
    out = capsys.readouterr().out
    assert "closed with 1 trial(s)" in out and "set aside" in out
    assert filled.unclosed() == []
    assert main(["--sessions", str(filled.root), "sessions", "close", "l1"]) == 0
    assert "already closed" in capsys.readouterr().out


def test_export_with_filters(filled, tmp_path, capsys):
    root = str(filled.root)
    out = tmp_path / "out.csv"
    assert main(["--sessions", root, "export", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "wrote 5 trial(s) from 2 session(s)" in captured.out
    assert "skipped p1: pilot session" in captured.err
    # Off a terminal, one progress line when done: count and rate, never a line per session.
    progress = [line for line in captured.err.splitlines() if line.startswith("exporting:")]
    assert len(progress) == 1 and "3/3" in progress[0] and "session/s" in progress[0]
    assert {r["session_id"] for r in read_csv(out)} == {"h1", "l1"}

    args = ["--sessions", root, "export", "--out", str(out), "--force", "--include-pilot"]
    assert main([*args, "--subject", "S99"]) == 0
    assert [r["session_id"] for r in read_csv(out)] == ["p1"]
    assert main([*args, "--kind", "learning"]) == 0
    rows = read_csv(out)
    assert [r["session_id"] for r in rows] == ["l1"] and rows[0]["synthetic"] is True
    assert main([*args, "--until", "2026-12-01"]) == 0
    assert {r["session_id"] for r in read_csv(out)} == {"h1"}
    assert main([*args, "--since", "2026-12-02", "h1", "p1"]) == 0
    assert {r["session_id"] for r in read_csv(out)} == {"p1"}


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pty")
def test_export_shows_progress_on_a_terminal(filled, tmp_path):
    master, slave = os.openpty()  # a real terminal for the command's stderr
    out = tmp_path / "out.csv"
    cmd = [sys.executable, "-m", "robota_gui", "--sessions", str(filled.root), "export"]
    try:
        proc = subprocess.run(
            [*cmd, "--out", str(out)], stderr=slave, capture_output=False, timeout=60,
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
    finally:
        os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # EIO: the terminal's other end is closed and drained
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    assert proc.returncode == 0 and "wrote 5 trial(s)" in proc.stdout
    text = seen.decode(errors="replace")
    # Every session looked at counts, the skipped pilot too; the bar, with its rate, is
    # redrawn in place and then gives way to the result.
    assert "exporting:" in text and "0/3" in text and "3/3" in text and "session/s" in text
    assert "\n" not in text[: text.index("3/3")]
    assert text.index("3/3") < text.index("skipped p1")


def test_export_refuses_and_explains(filled, tmp_path, capsys):
    root = str(filled.root)
    out = tmp_path / "out.csv"
    out.write_text("previous export")
    assert main(["--sessions", root, "export", "h1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "nothing was exported" in err and "--force" in err
    assert out.read_text() == "previous export"
    assert main(["--sessions", root, "export", "nope", "--out", str(tmp_path / "n.csv")]) == 1
    assert "there is no session nope" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--sessions", root, "export", "--out", "x.csv", "--since", "yesterday"])
    assert exc.value.code == 2
    assert "is not a date like" in capsys.readouterr().err
