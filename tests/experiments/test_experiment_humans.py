from robota_gui.experiments import experiment_humans as E
from robota_gui.experiments.experiment_runs import ExperimentConfig
from robota_gui.learning import measure1


def test_humans_rows_are_judged_by_the_fitness_gaussian(subjects):
    result = list(E.run(ExperimentConfig(runs=2, max_trials=120), subjects))[-1]
    humans = [r for r in result.raw_rows if r["strategy"] == "humans"]
    by_id = {s.subject_id: s for s in subjects}
    for r in humans:
        dims = int(r["dims"][0])
        outcomes = E.human_outcomes(by_id[r["subject"]], dims)
        assert r["outcomes"] == "".join("H" if o else "x" for o in outcomes)
        assert r["measure1"] == measure1(outcomes) is not None  # only those with 10 successes
    n_experts = {d: sum(1 for r in humans if r["dims"] == d) for d in ("1D", "2D")}
    assert result.settings["with 10 successes (1D)"] == n_experts["1D"]
    machine = [r for r in result.raw_rows if r["strategy"] != "humans"]
    assert len(machine) == 2 * 2 * 4
    assert {f.name for f in result.figures} == {"humans_measure1", "humans_measure2"}
    assert result.checks
