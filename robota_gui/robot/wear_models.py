"""The names of the simulator's wear models and which of them tuning may see; cheap to import
(no numpy), so command lines can offer the names. Their physics is in `physics.py`."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class WearModel(StrEnum):
    """How the robot deteriorates launch after launch (docs/simulator.md, "Wear models").

    The paper (section I-A, section IV) says only that the robot deteriorates quickly and that
    motor errors slow the launch; these are different physical readings of that, so a learner
    can be judged on wear it was not designed for.
    """

    NONE = "none"
    SLOWER_LAUNCHES = "slower-launches"  # the original model: slower ball, later release
    RISING_THRESHOLD = "rising-threshold"  # slower ball that needs more speed to reach
    FAST_SATURATION = "fast-saturation"  # the original shift, reached within ~3 launches
    SLOW_DRIFT = "slow-drift"  # a steady later release that never levels off
    SUDDEN_BREAK = "sudden-break"  # nothing, then one jump after N launches
    NARROWING_WINDOW = "narrowing-window"  # the window in ΔT shrinks (and moves a little)
    RANDOM_WALK = "random-walk"  # the window wanders in ΔT and in speed, both ways
    POSE_DRIFT = "pose-drift"  # 4-D: the good θ1/θ2 move away from the workspace edge


@dataclass(frozen=True)
class WearModelInfo:
    """What a wear model is for: the learner dims it needs, and whether tuning may see it."""

    model: WearModel
    summary: str
    dims: str  # the smallest learner space the worn robot can still be hit in
    is_held_out: bool  # never used to tune any option; reported apart


#: Every wear model, in the order tables list them. The held-out ones are never used to tune
#: a learner option; benchmarks report them apart from the tuned ones.
WEAR_MODELS: dict[WearModel, WearModelInfo] = {
    m.model: m
    for m in (
        WearModelInfo(WearModel.NONE, "does not wear", "delay", False),
        WearModelInfo(
            WearModel.SLOWER_LAUNCHES, "slower ball, later release; levels off", "delay", False
        ),
        WearModelInfo(
            WearModel.FAST_SATURATION, "the same shift, within about 3 launches", "delay", False
        ),
        WearModelInfo(WearModel.SUDDEN_BREAK, "a jump later after 3 launches", "delay", False),
        WearModelInfo(
            WearModel.NARROWING_WINDOW, "the window in ΔT narrows to a third", "delay", False
        ),
        WearModelInfo(
            WearModel.RISING_THRESHOLD,
            "slower ball that needs more launch speed to reach",
            "delay,speed",
            True,
        ),
        WearModelInfo(WearModel.SLOW_DRIFT, "later by 60 ms every launch, no end", "delay", True),
        WearModelInfo(
            WearModel.RANDOM_WALK, "the window wanders in ΔT and speed", "delay,speed", True
        ),
        WearModelInfo(WearModel.POSE_DRIFT, "the hitting pose θ1/θ2 moves", "all", True),
    )
}
TUNED_WEAR_MODELS = tuple(m for m, i in WEAR_MODELS.items() if not i.is_held_out)
HELD_OUT_WEAR_MODELS = tuple(m for m, i in WEAR_MODELS.items() if i.is_held_out)


WEAR_MODEL_NAMES = tuple(m.value for m in WearModel)


def parse_wear_model(name: WearModel | str) -> WearModel:
    """The wear model called `name`, or a ValueError that lists the names."""
    try:
        return WearModel(name)
    except ValueError:
        names = ", ".join(m.value for m in WearModel)
        raise ValueError(f"unknown wear model {name!r}; choose from {names}") from None
