import importlib.util

import numpy as np

from robota_gui.cli import main
from robota_gui.experiments import experiment_adaptation as E
from robota_gui.experiments.experiment_runs import ExperimentConfig


def test_adaptation_rows_and_the_repeat_baseline():
    result = list(E.run(ExperimentConfig(runs=2)))[-1]
    rows = result.raw_rows
    assert len(rows) == 2 * len(E.ADAPT_STRATEGIES)
    for r in rows:
        assert len(r["outcomes"]) == E.N_ROBOT_TRIALS
        assert r["n_successes"] == r["outcomes"].count("H")
    for run in (1, 2):
        md = next(r for r in rows if r["run"] == run and r["strategy"] == "multidonut")
        rep = next(r for r in rows if r["run"] == run and r["strategy"] == "repeat-first-success")
        assert rep["start_delay_ms"] == md["start_delay_ms"]  # repeats the MultiDonut's success
        assert md["outcomes"][0] == rep["outcomes"][0]  # same robot seed, same first launch
    claims = " ".join(c.claim for c in result.checks)
    assert "about 6 of 10" in claims and "about 4" in claims


def test_experiment_command_writes_csv_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["--sessions", str(tmp_path / "s"), "experiment", "adaptation", "--runs", "1",
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert {"adaptation_runs.csv", "adaptation_summary.csv", "adaptation_summary.md"} <= names
    printed = capsys.readouterr().out
    assert "checked in our simulator" in printed
    if importlib.util.find_spec("PySide6") is None:
        # The headless install: data and summary are written, figures skipped with a reason.
        assert not any(name.endswith(".png") for name in names)
        assert "figures skipped" in printed
    else:
        assert {"adaptation_successes.png", "adaptation_outcomes.png"} <= names
        assert (out / "adaptation_successes.png").read_bytes()[:4] == b"\x89PNG"


def test_experiment_command_refuses_bad_runs(tmp_path, capsys):
    code = main(["--sessions", str(tmp_path / "s"), "experiment", "init", "--runs", "0",
                 "--out", str(tmp_path / "o")])  # fmt: skip
    assert code == 2
    assert "--runs must be at least 1" in capsys.readouterr().err


def test_beats_repetition_needs_more_than_noise():
    from robota_gui.experiments.runs_summary import Summary

    rng = np.random.default_rng(7)
    rep = Summary.of(rng.binomial(10, 0.19, 100).astype(float))
    close = Summary.of(rng.binomial(10, 0.20, 100).astype(float))
    far = Summary.of(rng.binomial(10, 0.76, 100).astype(float))
    assert not E.beats_repetition("close", close, rep).holds  # within the noise
    assert E.beats_repetition("far", far, rep).holds
    assert "standard error" in E.beats_repetition("far", far, rep).detail


def test_local_workers_give_the_same_rows_in_the_same_order():
    """Each (run, initialisation) is a cell; processes must not change a byte of the rows."""
    strategies = ("multidonut", "repeat-first-success", "gp-expected", "grid-thompson")
    one = list(E.run(ExperimentConfig(runs=2), strategies=strategies))[-1]
    two = list(E.run(ExperimentConfig(runs=2, workers=2), strategies=strategies))[-1]
    assert repr(one.raw_rows) == repr(two.raw_rows)
    assert [r["strategy"] for r in one.raw_rows[:4]] == list(strategies)


def test_experiment_command_takes_a_wear_model_and_refuses_unknown_ones(tmp_path, capsys):
    out = tmp_path / "res"
    args = ["experiment", "adaptation", "--runs", "1", "--out", str(out), "--no-figures"]
    assert main([*args, "--wear-model", "none"]) == 0
    summary = (out / "adaptation_summary.md").read_text()
    assert "wear model none" in summary
    rows = (out / "adaptation_runs.csv").read_text()
    assert all(p.value in rows for p in E.Peer)  # the peers ran beside the MultiDonut
    try:
        main([*args, "--wear-model", "rusty"])
    except SystemExit as exc:
        assert exc.code == 2
    assert "invalid choice: 'rusty'" in capsys.readouterr().err
