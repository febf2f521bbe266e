"""The simulator's family of wear models: each does what docs/simulator.md ("Wear models") says.

Ground truth (`hit_probability`) is checked launch by launch on seeded robots; one test drives
a model through the real pty with pyserial, and one through `robota-gui sim`.
"""

from __future__ import annotations

import numpy as np
import pytest

from robota_gui.robot.physics import (
    HELD_OUT_WEAR_MODELS,
    HITTING_THETA1_DEG,
    HITTING_THETA2_DEG,
    TUNED_WEAR_MODELS,
    WEAR_MODELS,
    RobotaPhysics,
    WearModel,
)

POSE = (HITTING_THETA1_DEG, HITTING_THETA2_DEG)
DELAYS_MS = np.arange(0.0, 2001.0, 20.0)
FRESH_BEST = (0.91, 280.0)  # the fresh robot's best ΔT at the Table I speed


def best(robot: RobotaPhysics, speeds=(0.91,), pose=POSE) -> tuple[float, float, float]:
    """(P, ΔT, v) of the best strike at the robot's current wear, at the given pose."""
    return max((robot.hit_probability(v, d, *pose), float(d), v) for v in speeds for d in DELAYS_MS)


def fresh_p(robot: RobotaPhysics) -> float:
    return robot.hit_probability(FRESH_BEST[0], FRESH_BEST[1], *POSE)


def wear_out(robot: RobotaPhysics, n: int, speed: float = 0.91) -> None:
    for _ in range(n):
        robot.play_trial(speed, FRESH_BEST[1], *POSE)


def test_every_model_is_listed_once_and_the_held_out_set_is_apart() -> None:
    assert set(WEAR_MODELS) == set(WearModel)
    assert set(TUNED_WEAR_MODELS).isdisjoint(HELD_OUT_WEAR_MODELS)
    assert set(TUNED_WEAR_MODELS) | set(HELD_OUT_WEAR_MODELS) == set(WearModel)
    assert WearModel.SLOWER_LAUNCHES in TUNED_WEAR_MODELS  # what the old preset was tuned on
    assert len(HELD_OUT_WEAR_MODELS) >= 3


def test_none_never_moves_the_window() -> None:
    robot = RobotaPhysics(1, wear_model="none")
    before = fresh_p(robot)
    wear_out(robot, 30)
    assert robot.wear == 0.0 and fresh_p(robot) == before > 0.8


def test_slower_launches_is_the_original_model() -> None:
    a, b = RobotaPhysics(5), RobotaPhysics(5, wear_model=WearModel.SLOWER_LAUNCHES)
    for _ in range(8):
        fa, fb = a.launch(0.92), b.launch(0.92)
        assert fa == fb
    assert a.wear == b.wear


def test_fast_saturation_reaches_the_worn_window_within_about_three_launches() -> None:
    fast, slow = RobotaPhysics(2, wear_model="fast-saturation"), RobotaPhysics(2)
    worn = RobotaPhysics(2, wear_model="fast-saturation")
    wear_out(worn, 40)
    _, worn_delay, _ = best(worn)
    wear_out(fast, 3)
    wear_out(slow, 3)
    assert abs(best(fast)[1] - worn_delay) <= 60.0  # within one step of the final window
    assert abs(best(slow)[1] - worn_delay) >= 200.0  # the original model is still on its way
    assert fresh_p(fast) < 0.01 and best(fast)[0] > 0.8


def test_slow_drift_moves_steadily_and_never_levels_off() -> None:
    robot = RobotaPhysics(3, wear_model="slow-drift")
    delays = []
    for _ in range(12):
        delays.append(best(robot)[1])
        wear_out(robot, 1)
    steps = np.diff(delays)
    assert np.all(steps >= 40.0) and np.all(steps <= 80.0)  # 60 ms a launch at v = 0.91
    assert steps[-3:].mean() >= 0.8 * steps[:3].mean()  # no levelling off


def test_sudden_break_changes_nothing_then_jumps_after_three_launches() -> None:
    robot = RobotaPhysics(4, wear_model="sudden-break")
    fresh = fresh_p(robot)
    wear_out(robot, 2)
    assert fresh_p(robot) == fresh  # the third launch is still as new
    before = best(robot)[1]
    wear_out(robot, 1)  # the fourth is not
    p, after, _ = best(robot)
    assert fresh_p(robot) < 0.01 and after - before >= 500.0 and p > 0.8
    wear_out(robot, 10)
    assert best(robot)[1] == after  # then it stays broken, no further drift


def test_narrowing_window_lowers_the_best_hit_rate_and_narrows_the_window() -> None:
    robot = RobotaPhysics(5, wear_model="narrowing-window")

    def width_ms() -> float:
        p = np.array([robot.hit_probability(0.91, d, *POSE) for d in DELAYS_MS])
        return 20.0 * float(np.sum(p >= 0.5 * p.max()))

    p0, w0 = best(robot)[0], width_ms()
    wear_out(robot, 15)
    p1, w1 = best(robot)[0], width_ms()
    assert w1 <= 0.5 * w0
    assert 0.6 <= p1 < p0 - 0.05  # still hittable, less reliably
    assert fresh_p(robot) < 0.15


def test_rising_threshold_needs_more_speed_once_worn() -> None:
    robot = RobotaPhysics(6, wear_model="rising-threshold")
    assert best(robot)[0] > 0.8  # fresh: v = 0.91 hits
    wear_out(robot, 10, speed=0.97)
    assert best(robot, speeds=(0.91,))[0] < 0.1  # the worn ball falls short at the old speed
    p, delay, v = best(robot, speeds=(0.91, 0.95, 0.98, 1.0))
    assert p > 0.8 and v >= 0.95 and delay > FRESH_BEST[1] + 150.0


def test_random_walk_moves_both_ways_in_delay_and_speed_for_a_seed() -> None:
    shifts, losses = [], []
    for seed in range(12):
        robot = RobotaPhysics(seed, wear_model="random-walk")
        for _ in range(10):
            wear_out(robot, 1)
            shifts.append(robot.wear_state.release_extra_ms)
            losses.append(robot.wear_state.speed_loss)
    # The release cannot come before the launch command, so earlier moves stop at -60 ms.
    assert min(shifts) == -60.0 and max(shifts) > 300.0
    assert min(losses) < -0.02 and max(losses) > 0.02  # the motor gains and loses speed
    steps = np.diff(np.reshape(shifts, (12, 10)), axis=1)
    assert (steps < -20.0).mean() > 0.2 and (steps > 20.0).mean() > 0.2  # both ways
    again = RobotaPhysics(7, wear_model="random-walk")
    wear_out(again, 10)
    assert again.wear_state.release_extra_ms == shifts[7 * 10 + 9]  # deterministic for a seed


def test_every_model_keeps_the_same_noise_stream_for_a_seed() -> None:
    """The models differ in what wear does, not in the motor and path noise a seed draws."""
    states = []
    for model in WearModel:
        robot = RobotaPhysics(9, wear_model=model)
        wear_out(robot, 6)
        states.append(str(robot._rng.bit_generator.state))
        # the next motor-noise draw, with the wear taken out: the same for every model
        loss = robot.wear_state.speed_loss
        states.append(round(robot.launch(0.9).effective_speed - 0.9 * (1 - loss), 12))
    assert len(set(states[0::2])) == 1
    assert len(set(states[1::2])) == 1


def test_pose_drift_moves_the_hitting_pose_into_the_workspace() -> None:
    robot = RobotaPhysics(8, wear_model="pose-drift")
    wear_out(robot, 15)
    st = robot.wear_state
    moved = (HITTING_THETA1_DEG + st.theta1_offset_deg, HITTING_THETA2_DEG + st.theta2_offset_deg)
    assert st.theta1_offset_deg > 1.0 and st.theta2_offset_deg < -1.0
    assert best(robot)[0] < 0.15  # the fresh pose no longer hits at any ΔT
    assert best(robot, pose=moved)[0] > 0.8  # the moved pose does


def test_maintenance_resets_every_model() -> None:
    for model in WearModel:
        robot = RobotaPhysics(10, wear_model=model)
        fresh = fresh_p(robot)
        wear_out(robot, 12)
        robot.maintenance()
        assert fresh_p(robot) == pytest.approx(fresh), model


def test_zero_rate_never_wears_in_any_model() -> None:
    for model in WearModel:
        robot = RobotaPhysics(11, wear_per_launch=0.0, wear_model=model)
        fresh = fresh_p(robot)
        wear_out(robot, 12)
        assert fresh_p(robot) == fresh, model


@pytest.mark.parametrize("model", ["fast-saturation", "random-walk", "narrowing-window"])
def test_sampler_matches_the_ground_truth_for_worn_models(model: str) -> None:
    robot = RobotaPhysics(12, wear_model=model)
    wear_out(robot, 8)
    p, delay, v = best(robot)
    state = (robot.wear, robot.wear_state)
    n = 2000
    hits = 0
    for _ in range(n):
        # Launch without wearing further: restore the state before each trial.
        robot.wear, robot._walk = state[0], state[1]
        hits += robot.play_trial(v, delay, *POSE)
    assert abs(hits / n - p) <= 4.0 * np.sqrt(p * (1 - p) / n)


def test_unknown_model_is_refused_with_the_names() -> None:
    with pytest.raises(ValueError, match=r"unknown wear model 'rusty'.*slower-launches"):
        RobotaPhysics(0, wear_model="rusty")


def repeated_on(sim, n: int = 8) -> list[str]:
    """Outcomes of the fresh best strike repeated `n` times over pyserial; closes `sim`."""
    from robota_gui.robot.serial_robot import SerialRobot

    robot = SerialRobot(sim.url, timeout_s=2.0)
    try:
        robot.connect()
        return [robot.run_trial(*FRESH_BEST, *POSE, 5.0).outcome for _ in range(n)]
    finally:
        robot.disconnect()
        sim.close()


def test_a_wear_model_reaches_the_robot_through_the_serial_link() -> None:
    """Over a real pty: the sudden-break robot hits its fresh best for three launches, then
    no more; the same seed without wear keeps hitting."""
    from robota_gui.robot.sim_link import start_embedded_simulator

    broken = repeated_on(
        start_embedded_simulator(seed=21, realtime=False, wear_model="sudden-break")
    )
    fresh = repeated_on(start_embedded_simulator(seed=21, realtime=False, wear_model="none"))
    assert "hit" not in broken[3:]
    assert broken[:3] == fresh[:3]  # the same noise until the break
    assert fresh.count("hit") >= 5


def test_sim_command_refuses_an_unknown_wear_model(capsys) -> None:
    from robota_gui.cli import main

    with pytest.raises(SystemExit):
        main(["sim", "--wear-model", "rusty"])
    assert "pose-drift" in capsys.readouterr().err


def test_the_simulator_process_takes_the_wear_model() -> None:
    """`robota-gui sim --wear-model` in a child process (what the tab's fast mode starts)."""
    from robota_gui.robot.sim_link import SimulatorProcess

    broken = repeated_on(SimulatorProcess(seed=21, realtime=False, wear_model="sudden-break"))
    fresh = repeated_on(SimulatorProcess(seed=21, realtime=False, wear_model="none"))
    assert "hit" not in broken[3:] and fresh[3:].count("hit") >= 3


def test_learn_command_offers_the_wear_models_by_name(capsys) -> None:
    from robota_gui.cli import main

    with pytest.raises(SystemExit):
        main(["learn", "--wear-model", "rusty"])
    err = capsys.readouterr().err
    assert "invalid choice: 'rusty'" in err and "narrowing-window" in err
