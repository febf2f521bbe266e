"""What `export` says of the sessions it leaves out (issue 25, item 12): only those that were
candidates. Sessions of other subjects or kinds were never asked for: a line for each one
("skipped … subject '' not selected" for every other session) buried the result."""

from __future__ import annotations

import pytest

from robota_gui.cli import main


@pytest.fixture
def lab(store, make_meta, add_trial):
    for sid, over in (
        ("h07", {}),
        ("h08", {"subject_id": "S08"}),
        ("run1", {"kind": "learning", "subject_id": ""}),
        ("p07", {"pilot": True}),
        ("p08", {"pilot": True, "subject_id": "S08"}),
    ):
        writer = store.create(make_meta(sid, **over))
        add_trial(writer)
        writer.close()
    return store


def _export(lab, tmp_path, *argv: str) -> None:
    out = tmp_path / "out.csv"
    assert main(["--sessions", str(lab.root), "export", "--out", str(out), "--force", *argv]) == 0


def test_filtered_out_sessions_are_not_listed(lab, tmp_path, capsys):
    _export(lab, tmp_path, "--subject", "S07")
    captured = capsys.readouterr()
    assert "wrote 1 trial(s) from 1 session(s)" in captured.out
    skipped = [line for line in captured.err.splitlines() if line.startswith("skipped")]
    # The S07 pilot would have been exported but for being a pilot: it is said, with the way
    # to include it. The S08 sessions and the learning run were never candidates.
    assert skipped == ["skipped p07: pilot session (use --include-pilot)"]
    assert "not selected" not in captured.err


def test_without_filters_only_the_pilots_are_said(lab, tmp_path, capsys):
    _export(lab, tmp_path)
    err = capsys.readouterr().err
    skipped = sorted(line for line in err.splitlines() if line.startswith("skipped"))
    assert skipped == [
        "skipped p07: pilot session (use --include-pilot)",
        "skipped p08: pilot session (use --include-pilot)",
    ]


def test_sessions_named_on_the_command_line_are_each_accounted_for(lab, tmp_path, capsys):
    _export(lab, tmp_path, "--subject", "S07", "h07", "h08", "run1")
    err = capsys.readouterr().err
    assert "skipped h08: subject 'S08' not selected" in err
    assert "skipped run1: subject '' not selected" in err  # asked for by name: said why
    assert "skipped h07" not in err
