"""The `joystick` sub-command, run through its argparse registration."""

from __future__ import annotations

import argparse

from robota_gui.inputs import PygameJoystick
from robota_gui.inputs.commands import register


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def test_watch_without_a_pad_reports_stop_and_exits_cleanly(tmp_path, capsys):
    assert _run(["joystick", "--seconds", "0.15", "--profiles", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert f"Profiles in {tmp_path}" in out
    assert "STOP (no joystick connected)" in out


def test_busy_joystick_layer_is_an_error_in_words(tmp_path, caplog):
    # The words go through logging (stderr only once the app's logging is set up, which an
    # earlier test may or may not have done): assert on the record itself.
    with PygameJoystick(), caplog.at_level("ERROR", logger="robota_gui.inputs.commands"):
        assert _run(["joystick", "--seconds", "0", "--profiles", str(tmp_path)]) == 1
    assert "already running" in caplog.text
