"""Hostile command-line arguments: every sub-command's numeric options, given generated bad
values, end in one line of error and exit code 2, never a traceback (property-based; the
examples are fixed by the 'ci' Hypothesis profile in tests/conftest.py)."""

from __future__ import annotations

import argparse
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robota_gui.cli import OPTION_RANGES, _sub_parsers, build_parser, main


def _command_paths() -> list[tuple[tuple[str, ...], str, str]]:
    """(sub-command words, option string, dest) of every numeric option of every command."""
    top = build_parser()
    paths: dict[int, tuple[str, ...]] = {id(top): ()}
    out = []
    for parser in [top, *_sub_parsers(top)]:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, child in action.choices.items():
                    paths.setdefault(id(child), (*paths[id(parser)], name))
            elif action.option_strings and action.dest in OPTION_RANGES:
                out.append((paths[id(parser)], action.option_strings[-1], action.dest))
    return out


COMMAND_OPTIONS = _command_paths()


def test_the_bounded_options_include_the_reported_cases():
    pairs = {(" ".join(words), option) for words, option, _ in COMMAND_OPTIONS}
    for case in [("learn", "--seed"), ("learn", "--sim-seed"), ("learn", "--sim-wear"),
                 ("sim", "--tcp"), ("learn", "--n-init"), ("demo-data", "--seed")]:  # fmt: skip
        assert case in pairs


def _bad_values(dest: str) -> st.SearchStrategy[str]:
    low, high = OPTION_RANGES[dest]
    below = st.integers(max_value=math.ceil(low) - 1).map(str)
    above = st.integers(min_value=math.floor(high) + 1).map(str)
    special = st.sampled_from(["nan", "inf", "-inf", "1e400", "", " ", "0x10", "½", "--"])
    words = st.text(st.characters(categories=["L", "P", "S"]), min_size=1, max_size=8)
    return st.one_of(below, above, special, words.filter(lambda t: not _is_number(t)))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@pytest.mark.parametrize(("words", "option", "dest"), COMMAND_OPTIONS,
                         ids=[f"{' '.join(w)} {o}" for w, o, _ in COMMAND_OPTIONS])  # fmt: skip
def test_bad_numbers_are_one_line_and_exit_2(words, option, dest, capsys):
    @settings(
        max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
    )
    @given(value=_bad_values(dest))
    def check(value: str) -> None:
        with pytest.raises(SystemExit) as caught:
            main([*words, f"{option}={value}"])
        err = capsys.readouterr().err
        assert caught.value.code == 2, err
        assert "Traceback" not in err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "error:" in lines[0], err
        if value != "--":  # argparse drops '--'; a missing required argument may come first
            assert f"argument {option}" in lines[0], err

    check()


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["learn", "--option", "drift_axis=7", "--oracle", "fitness"], "drift_axis 7 names no"),
        (["learn", "--option", "speed"], "--option needs NAME=VALUE"),
        (["learn", "--option", "gamma=fast"], "is not a number"),
    ],
)
def test_bad_learner_options_are_one_line_and_exit_2(argv, words, capsys, tmp_path):
    assert main(["--sessions", str(tmp_path / "s"), *argv]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err


def test_sessions_pointing_at_a_file_is_one_line_and_exit_2(tmp_path, capsys):
    a_file = tmp_path / "sessions.txt"
    a_file.write_text("not a folder")
    for argv in (["learn", "--oracle", "fitness", "--trials", "1"], ["sessions", "list"],
                 ["demo-data", "--subjects", "1", "--trials", "1"]):  # fmt: skip
        assert main(["--sessions", str(a_file), *argv]) in (1, 2), argv
        err = capsys.readouterr().err
        assert "is a file, not a folder" in err and "Errno" not in err, err
        assert len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    ("argv", "option", "instead"),
    [
        (["--port", "socket://localhost:9", "sessions", "list"], "--port", "demo-data, learn"),
        (["--port", "/dev/ttyUSB0", "check-robot", "sim"], "--port", "its URL argument"),
        (["--port", "sim", "sim", "--duration-s", "0"], "--port", "robota-gui --port URL"),
        (["--port", "sim", "experiment", "init", "--out", "x"], "--port", "demo-data, learn"),
        (["--sessions", "elsewhere", "check-robot", "sim"], "--sessions", "export"),
        (["--config", "lab.toml", "ports"], "--config", "learn"),
    ],
)
def test_a_global_option_the_command_does_not_use_is_refused_in_words(
    argv, option, instead, capsys
):
    """Ignored, `robota-gui --port URL demo-data` played on the built-in simulator while the
    robot at URL saw no connection (issue 24, item 7)."""
    with pytest.raises(SystemExit) as caught:
        main(argv)
    err = capsys.readouterr().err
    assert caught.value.code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"does not use {option}" in lines[0], err
    assert instead in lines[0] and "Traceback" not in err


def test_demo_data_takes_port_before_and_after_its_name():
    parser = build_parser()
    assert parser.parse_args(["demo-data", "--port", "socket://h:1"]).port == "socket://h:1"
    assert parser.parse_args(["--port", "socket://h:2", "demo-data"]).port == "socket://h:2"
    assert parser.parse_args(["demo-data"]).port is None


def test_learn_takes_the_global_port_as_its_robot_and_refuses_two_robots(tmp_path, capsys):
    argv = ["--sessions", str(tmp_path / "s"), "--port", str(tmp_path / "no-such-port"), "learn",
            "--oracle", "robot", "--trials", "1"]  # fmt: skip
    assert main(argv) == 3  # it tried the robot named by --port
    assert "cannot reach the robot" in capsys.readouterr().err
    assert main([*argv, "--robot", "sim"]) == 2
    err = capsys.readouterr().err
    assert "name two robots" in err and len(err.strip().splitlines()) == 1, err
