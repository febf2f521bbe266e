import csv

import numpy as np
import pytest

from robota_gui.experiments import experiment_unreliability as E
from robota_gui.experiments.experiment_runs import ExperimentConfig
from robota_gui.experiments.runs_summary import lookup, write_result


def _result(**kw):
    items = list(E.run(ExperimentConfig(runs=1, seed=kw.pop("seed", 0)), **kw))
    return items[-1], items[:-1]


def test_unreliability_outputs_are_consistent_with_the_raw_runs(tmp_path):
    result, progress = _result()
    assert progress[-1].n_done == progress[-1].n_total == 8 * len(E.UNRELIABILITY_STRATEGIES)
    rows = result.raw_rows
    assert len(rows) == 8 * len(E.UNRELIABILITY_STRATEGIES)
    for r in rows:
        assert len(r["outcomes"]) == E.N_REPEATS
        assert r["n_successes"] == r["outcomes"].count("H")
        hits = [i + 1 for i, c in enumerate(r["outcomes"]) if c == "H"]
        assert r["last_success_trial"] == (hits[-1] if hits else 0)
        assert r["hits_after_4"] == sum(h > 4 for h in hits)
        assert r["first_outcome"] == ("hit" if r["outcomes"][0] == "H" else "miss")
    fixed = [r for r in rows if r["strategy"] == "repeat-fixed"]
    s = lookup(result, "repeat-fixed", "n_successes")
    assert s.mean == pytest.approx(np.mean([r["n_successes"] for r in fixed]))
    assert s.median == pytest.approx(np.median([r["n_successes"] for r in fixed]))
    # slow launches never reach the racket: starts 7 and 8 never hit when repeated
    assert all(r["n_successes"] == 0 for r in fixed if r["start"] in (7, 8))
    assert result.checks and all(c.claim for c in result.checks)

    paths = write_result(result, tmp_path)
    assert [p.name for p in paths] == [
        "unreliability_runs.csv", "unreliability_summary.csv", "unreliability_summary.md",
    ]  # fmt: skip
    with paths[0].open() as fh:
        raw = list(csv.DictReader(fh))
    assert list(raw[0]) == list(E.COLUMNS) and len(raw) == len(rows)
    with paths[1].open() as fh:
        summary = {(x["group"], x["metric"]): x for x in csv.DictReader(fh)}
    assert float(summary[("repeat-fixed", "n_successes")]["mean"]) == pytest.approx(s.mean)
    md = paths[2].read_text()
    assert "The paper's results, checked" in md and "repetitions 5–7" in md


def test_unreliability_is_deterministic_for_a_seed():
    a, _ = _result(strategies=("repeat-fixed", "multidonut"))
    b, _ = _result(strategies=("repeat-fixed", "multidonut"))
    assert [r["outcomes"] for r in a.raw_rows] == [r["outcomes"] for r in b.raw_rows]
