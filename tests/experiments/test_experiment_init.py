import pytest

from robota_gui.experiments import experiment_init as E
from robota_gui.experiments.ablations import STRATEGIES
from robota_gui.experiments.experiment_runs import ExperimentConfig, ExperimentError
from robota_gui.experiments.runs_summary import lookup
from robota_gui.learning import measure1, measure2, success_rate_after


def _run(subjects, **kw):
    return list(E.run(ExperimentConfig(runs=2, max_trials=120), subjects, **kw))[-1]


def test_init_rows_match_their_outcomes_and_the_summary(subjects):
    result = _run(subjects)
    rows = result.raw_rows
    assert len(rows) == 2 * 2 * 2 * len(STRATEGIES)
    for r in rows:
        outcomes = [c == "H" for c in r["outcomes"]]
        assert r["n_trials"] == len(outcomes) <= 120 + 5
        assert r["measure1"] == measure1(outcomes)
        if r["measure1"] is not None:
            assert r["measure2"] == pytest.approx(measure2(outcomes))
        after = success_rate_after(outcomes, 10, 10)
        assert (r["after10"] == pytest.approx(after)) or (
            after != after and r["after10"] != r["after10"]
        )
    md = [
        r
        for r in rows
        if r["dims"] == "2D" and r["init"] == "human" and r["strategy"] == "multidonut"
    ]
    s = lookup(result, "2D / human / multidonut", "measure1")
    assert s.n == len(md) and s.mean == pytest.approx(sum(r["measure1"] for r in md) / len(md))
    # every strategy of a run starts from the same initial points
    for run in (1, 2):
        subj = {r["subject"] for r in rows if r["run"] == run and r["init"] == "human"}
        assert len(subj) == 1
    claims = [c.claim for c in result.checks]
    assert any("2D than in 1D" in c for c in claims)
    assert any("90–100 %" in c for c in claims)
    assert {f.name for f in result.figures} == {"init_measure1", "init_measure2"}


def test_init_is_deterministic_and_needs_demonstrations(subjects):
    a = _run(subjects[:3], strategies=("multidonut",))
    b = _run(subjects[:3], strategies=("multidonut",))
    assert [r["outcomes"] for r in a.raw_rows] == [r["outcomes"] for r in b.raw_rows]
    with pytest.raises(ExperimentError, match="demo-data"):
        _run([])
