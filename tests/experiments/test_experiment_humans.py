from robota_gui.experiments import experiment_humans as E
from robota_gui.experiments.experiment_runs import ExperimentConfig
from robota_gui.learning import measure1


def test_humans_rows_are_judged_by_the_fitness_gaussian(subjects):
    result = list(E.run(ExperimentConfig(runs=2, max_trials=120), subjects))[-1]
    humans = [r for r in result.raw_rows if r["strategy"] == "humans"]
    by_id = {s.subject_id: s for s in subjects}
    fgs = {d: E.fitness_for(subjects, d, "sessions") for d in (1, 2)}
    # fitted on the volunteers' hits: every one of them is inside the region it draws
    hits = [t for s in subjects for t in s.trials if t.outcome == "hit"]
    assert fgs[1].is_success([[t.delay_ms] for t in hits]).mean() > 0.8
    for r in humans:
        dims = int(r["dims"][0])
        outcomes = E.human_outcomes(by_id[r["subject"]], dims, fgs[dims])
        assert r["outcomes"] == "".join("H" if o else "x" for o in outcomes)
        assert r["measure1"] == measure1(outcomes) is not None  # only those with 10 successes
    n_experts = {d: sum(1 for r in humans if r["dims"] == d) for d in ("1D", "2D")}
    assert result.settings["with 10 successes (1D)"] == n_experts["1D"]
    machine = [r for r in result.raw_rows if r["strategy"] != "humans"]
    assert len(machine) == 2 * 2 * 4
    assert {f.name for f in result.figures} == {"humans_measure1", "humans_measure2"}
    assert result.checks


def test_humans_with_table1_fitness_reports_when_fig9_cannot_be_drawn(subjects):
    result = list(E.run(ExperimentConfig(runs=1, max_trials=60), subjects, fitness="table1"))[-1]
    assert result.settings["fitness"] == "table1"
    # Table I's 1 SD ellipse in (ΔT, v) is too small for 10 of 20 synthetic trials
    assert result.settings["with 10 successes (2D)"] == 0
    assert result.settings["with 10 successes (1D)"] > 0
    assert result.checks[0].holds is None and "needs some in both" in result.checks[0].detail
