import pytest

from robota_gui.cli import main
from robota_gui.experiments.demo_data import DemoDataRequest, demo_session_ids, generate_demo_data
from robota_gui.experiments.experiment_runs import ExperimentError, human_subjects
from robota_gui.experiments.session_stats import decided_trials
from robota_gui.storage import SessionStore, read_csv


def test_demo_data_sessions_are_synthetic_human_sessions(sessions_dir):
    store = SessionStore(sessions_dir)
    items = list(generate_demo_data(store, DemoDataRequest(2, 3, seed=1, time_scale=8.0)))
    assert {p.subject_id for p in items} == {"SIM01", "SIM02"}
    ids = demo_session_ids(store)
    assert len(ids) == 2
    subjects = human_subjects(store)
    assert [s.subject_id for s in subjects] == ["SIM01", "SIM02"]
    assert all(len(s.trials) == 3 and s.is_synthetic for s in subjects)
    t = decided_trials([r for s in subjects for r in s.trials])
    assert t.n == 6 and t.speed.min() >= 0.0 and t.speed.max() <= 1.0


def test_demo_data_command_exports_marked_synthetic(tmp_path, capsys):
    out = tmp_path / "demo.csv"
    code = main(["--sessions", str(tmp_path / "s"), "demo-data", "--subjects", "1",
                 "--trials", "2", "--time-scale", "8", "--export", str(out)])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "recorded 1 synthetic human sessions" in text and "Table I" in text
    rows = read_csv(out)
    decided = [r for r in rows if r["outcome"] in ("hit", "miss")]
    assert len(decided) == 2
    assert all(r["synthetic"] is True and r["kind"] == "human" for r in rows)


def test_bad_request_is_refused_in_words(tmp_path, capsys):
    with pytest.raises(ExperimentError, match="--subjects"):
        DemoDataRequest(0, 20)
    code = main(["--sessions", str(tmp_path / "s"), "demo-data", "--trials", "0"])
    assert code == 2
    assert "--trials must be" in capsys.readouterr().err


def test_demo_data_through_teleop_looks_like_table1(sessions_dir):
    """A short cohort through the real teleop path (3 × 20). Its ~12 hits pin the statistics of
    hits down only to about twice the tolerance stated for a full 13 × 20 cohort, so that is
    the tolerance here; the full calibration of the same model (3 cohorts of 13 × 20) is in
    test_volunteers.py and benchmarks/bench_experiments_volunteers.py."""
    from robota_gui.experiments.session_stats import compare_with_paper, table1

    store = SessionStore(sessions_dir)
    list(generate_demo_data(store, DemoDataRequest(3, 20, seed=0, time_scale=10.0)))
    trials = decided_trials([t for s in human_subjects(store) for t in s.trials])
    assert trials.n == 60
    assert 0.08 <= trials.hit_rate <= 0.35
    checks = {c.what: c for c in compare_with_paper(table1(trials), trials.hit_rate)}
    for what in ("speed mean_hits", "speed mean_all", "theta2_deg mean_hits",
                 "delay_ms mean_hits", "theta2_deg mean_all"):  # fmt: skip
        c = checks[what]
        assert abs(c.ours - c.paper) <= 2 * c.tolerance, (what, c.ours, c.paper)
