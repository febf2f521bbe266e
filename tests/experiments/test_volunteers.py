import numpy as np

from robota_gui.experiments.session_stats import compare_with_paper, decided_trials, table1
from robota_gui.experiments.volunteers import (
    SimulatedVolunteer,
    make_profiles,
    play_on_physics,
    record_volunteer_sessions,
)
from robota_gui.robot.physics import RobotaPhysics
from robota_gui.storage import SessionStore


def test_profiles_are_seeded_and_differ():
    a, b = make_profiles(13, seed=3), make_profiles(13, seed=3)
    assert a == b
    assert make_profiles(13, seed=4) != a
    assert len({p.subject_id for p in a}) == 13
    speeds = [p.speed_mean for p in a]
    assert np.std(speeds) > 0.05  # individual differences


def test_novices_improve_over_twenty_trials():
    first, last = [], []
    for seed in range(6):
        for p in make_profiles(13, seed=seed):
            played = play_on_physics(
                SimulatedVolunteer(p), RobotaPhysics(seed=p.seed, wear_per_launch=0.0), 20
            )
            hits = [t.outcome == "hit" for t in played if t.outcome != "aborted"]
            first += hits[:7]
            last += hits[-7:]
    assert np.mean(last) > np.mean(first) + 0.05


def test_calibrated_model_reproduces_table1(subjects):
    """The volunteer model against Table I (13 × 20 trials, bare physics, 3 seeds pooled);
    the tolerances and why ΔT deviates are in session_stats.TABLE1_TOLERANCES."""
    from robota_gui.experiments.volunteers import physics_subjects

    records = [t for s in subjects for t in s.trials]
    for seed in (1, 2):
        records += [t for s in physics_subjects(13, 20, seed) for t in s.trials]
    trials = decided_trials(records)
    checks = compare_with_paper(table1(trials), trials.hit_rate)
    off = [f"{c.what}: {c.ours:.3f} vs {c.paper:.3f}" for c in checks if not c.is_within]
    assert not off, off
    assert 0.15 <= trials.hit_rate <= 0.27


def test_volunteer_plays_through_teleop_and_is_recorded_synthetic(sessions_dir):
    store = SessionStore(sessions_dir)
    profiles = make_profiles(1, seed=5)
    progress = list(record_volunteer_sessions(store, profiles, 4, seed=5, time_scale=8.0))
    assert progress[-1].n_trials_done == 4
    (summary,) = store.list()
    assert summary.synthetic and summary.kind == "human" and not summary.is_open
    assert summary.n_hits + summary.n_misses == 4
    loaded = store.load(summary.session_id)
    assert loaded.meta.extra["volunteer"]["subject_id"] == profiles[0].subject_id
    assert loaded.meta.extra["time_scale"] == 8.0
    decided = [t for t in loaded.trials if t.outcome in ("hit", "miss")]
    # ΔT is the robot's own measurement of a strike the stick started: positive, < 2 s
    assert all(0.0 < t.delay_ms < 2000.0 for t in decided)
    assert all(t.outcome_source == "sensor" for t in decided)
    samples = store.load_samples(summary.session_id, decided[0].trial_index)
    assert samples["tel_theta2_deg"].size > 3
