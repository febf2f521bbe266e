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


def test_every_numeric_option_of_every_command_has_a_range():
    """Issue 29, item 8: `check-robot sim --baud 0` and `learn --trials 1e20` ran."""
    top = build_parser()
    unbounded = [
        f"{parser.prog} {action.option_strings[-1]}"
        for parser in [top, *_sub_parsers(top)]
        for action in parser._actions
        if action.option_strings
        and action.type in (int, float)  # a bounded one's type is the range check
    ]
    assert unbounded == []


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["check-robot", "sim", "--baud", "0"], "argument --baud: '0' is outside 300"),
        (["check-robot", "sim", "--timeout-s", "1e9"], "argument --timeout-s"),
        (["learn", "--trials", str(10**20)], "argument --trials"),
        (["learn", "--trials", "1e20"], "argument --trials"),
        (["experiment", "init", "--runs", "1e9"], "argument --runs"),
        (["sim", "--tcp", "70000"], "argument --tcp"),
    ],
)
def test_numbers_outside_their_range_are_refused_in_words(argv, words, capsys):
    with pytest.raises(SystemExit) as caught:
        main(argv)
    err = capsys.readouterr().err
    assert caught.value.code == 2, err
    assert words in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    ("faults", "words"),
    [
        (["FAULT_NOPE"], "unknown fault 'FAULT_NOPE'; known: corrupt_rate"),
        (["is_stalled=maybe"], "is_stalled is on or off"),
        (["latency_ms=1e300"], "latency_ms must be between 0 and 10000 ms"),
        (["jitter_ms=nan"], "jitter_ms must be between"),
        (["garble_rate=2"], "garble_rate must be between 0 and 1"),
        (["drop_rate=fast"], "drop_rate needs a number"),
    ],
)
def test_sim_refuses_unknown_faults_and_values_in_words(faults, words, capsys):
    argv = ["sim", "--duration-s", "0"] + [a for f in faults for a in ("--fault", f)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err


def test_sim_takes_a_fault_switched_on_or_off(capsys):
    assert main(["sim", "--duration-s", "0", "--fault", "is_stalled=off"]) == 0
    assert main(["sim", "--duration-s", "0", "--fault", "is_stalled"]) == 0


def test_every_learner_option_has_a_range_that_holds_its_defaults():
    from dataclasses import MISSING, fields

    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS
    from robota_gui.learn_cli import LEARNER_OPTION_RANGES
    from robota_gui.learning.multi_donut import MultiDonutOptions

    names = [f.name for f in fields(MultiDonutOptions)]
    assert sorted(LEARNER_OPTION_RANGES) == sorted(names)  # a new option needs its range
    for f in fields(MultiDonutOptions):
        limits = LEARNER_OPTION_RANGES[f.name]
        assert f.default is not MISSING
        if f.default is None:
            assert limits.can_be_off, f.name
        else:
            assert limits.holds(f.default), f.name
    for name, value in ADAPT_TO_WEAR_OPTIONS.items():
        assert LEARNER_OPTION_RANGES[name].holds(value), name


def test_option_list_names_every_learner_option(capsys):
    from robota_gui.learn_cli import LEARNER_OPTION_RANGES

    assert main(["learn", "--option", "list"]) == 0
    out = capsys.readouterr().out
    assert "track_wear                 a number in [-0.5, 0.5]" in out
    assert len(out.splitlines()) == len(LEARNER_OPTION_RANGES)


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["learn", "--option", "drift_axis=2", "--oracle", "fitness"], "drift_axis 2 names no"),
        (["learn", "--option", "drift_axis=7"], "drift_axis=7: it takes a whole number in [0, 3]"),
        (["learn", "--option", "speed"], "--option needs NAME=VALUE"),
        (["learn", "--option", "track_wear=fast"], "is not a number"),
        (["learn", "--option", "gamma=1"], "unknown learner option 'gamma' (--option list"),
        (["learn", "--option", "track_wear=-1"], "track_wear=-1: it takes a number in [-0.5, 0.5]"),
        (["learn", "--option", "track_wear=off"], "track_wear cannot be off"),
        (["learn", "--option", "fallback_cells_1d=-5"], "fallback_cells_1d=-5: it takes a whole"),
        (["learn", "--option", "n_successes_to_fit=2.5"], "n_successes_to_fit=2.5: it takes a"),
        (["learn", "--option", "track_plan=0.5"], "track_plan=0.5: it takes 0 (off) or 1 (on)"),
        (["learn", "--option", "min_weight=nan"], "min_weight=nan: it takes a number in (0, 1]"),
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


def _all_parsers() -> list[argparse.ArgumentParser]:
    top = build_parser()
    return [top, *_sub_parsers(top)]


def test_every_command_and_option_says_what_it_does():
    """`sim --wear-per-launch`, `ports` and `sessions list|show|close` had no help text
    (issue 25, item 12): every parser opens its --help with a description, every option and
    argument has a help line, and every sub-command one in its parent's list."""
    missing = []
    for parser in _all_parsers():
        if not parser.description:
            missing.append(f"{parser.prog}: no description")
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                missing += [
                    f"{parser.prog} {c.dest}" for c in action._choices_actions if not c.help
                ]
            elif action.help is None and not isinstance(action, argparse._HelpAction):
                missing.append(f"{parser.prog} {'/'.join(action.option_strings) or action.dest}")
    assert missing == []
    sim = next(p for p in _all_parsers() if p.prog == "robota-gui sim")
    assert "how fast the robot wears" in sim.format_help()


def test_choices_holding_commas_read_as_alternatives(capsys):
    with pytest.raises(SystemExit):
        main(["learn", "--help"])
    out = capsys.readouterr().out
    assert "--dims delay|delay,speed|all" in out
    assert "{delay,delay,speed,all}" not in out
    for parser in _all_parsers():  # no other braces hiding a comma inside a choice
        for action in parser._actions:
            choices = action.choices if isinstance(action.choices, (list, tuple)) else ()
            if action.option_strings and any("," in str(c) for c in choices):
                assert action.metavar and "{" not in str(action.metavar), parser.prog


@pytest.mark.parametrize(
    "words",
    [
        ["sessions", "list"],
        ["sessions", "show", "zz"],
        ["export", "--out", "x.csv"],
        ["learn"],
        ["demo-data"],
        ["experiment", "init", "--out", "x"],
    ],
)
def test_sessions_and_config_are_taken_after_the_sub_command_too(words):
    parser = build_parser()
    after = parser.parse_args([*words, "--sessions", "after", "--config", "lab.toml"])
    assert (after.sessions, after.config) == ("after", "lab.toml")
    before = parser.parse_args(["--sessions", "before", "--config", "c.toml", *words])
    assert (before.sessions, before.config) == ("before", "c.toml")  # not reset by the sub-command
    neither = parser.parse_args(words)
    assert (neither.sessions, neither.config) == (None, None)


def test_sessions_after_the_sub_command_is_the_folder_used(tmp_path, capsys):
    folder = tmp_path / "lab-sessions"
    assert main(["sessions", "list", "--sessions", str(folder)]) == 0
    assert f"no sessions in {folder}" in capsys.readouterr().out
    assert main(["sessions", "--sessions", str(folder), "list"]) == 0
    assert f"no sessions in {folder}" in capsys.readouterr().out


def test_learn_says_what_the_learner_learned_from(tmp_path, capsys):
    """`learn` reported "36 told" (issue 25, item 12): the summary names the trials recorded
    and the outcomes learned from, by where they came from."""
    argv = ["--sessions", str(tmp_path / "s"), "learn", "--oracle", "fitness", "--fast"]
    assert main([*argv, "--trials", "4", "--n-init", "3", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "told" not in out
    assert "trials recorded: 7, 0 aborted" in out
    assert "learned from: 7 outcomes (3 initial points, 4 on the Fitness Gaussian)" in out
