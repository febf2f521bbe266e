"""`robota-gui demo-data`: record human sessions played by simulated volunteers (marked
synthetic) and export them, plus the one entry point that runs any experiment by name."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from robota_gui.experiments.experiment_runs import (
    EXPERIMENTS,
    ExperimentConfig,
    ExperimentError,
    HumanSubject,
    StopFlag,
    human_subjects,
)
from robota_gui.experiments.runs_summary import ExperimentProgress, ExperimentResult
from robota_gui.experiments.volunteers import (
    DEFAULT_TIME_SCALE,
    VolunteerProgress,
    make_profiles,
    record_virtual_sessions,
    record_volunteer_sessions,
)
from robota_gui.storage import SessionStore


@dataclass(frozen=True)
class DemoDataRequest:
    n_subjects: int = 13
    n_trials: int = 20
    seed: int = 0
    time_scale: float = DEFAULT_TIME_SCALE
    prefix: str = "SIM"
    #: The robot to play on (a port or URL as `robota-gui --port` takes); None: a simulated
    #: robot of its own per volunteer, its clock `time_scale` times faster. A robot on a port
    #: keeps the wall clock, so its volunteers play in real time.
    port: str | None = None
    #: Play on the simulator's firmware on a virtual clock (`record_virtual_sessions`): the
    #: same sessions for a seed at any load, as the experiments' volunteers; not with a port.
    is_virtual_clock: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.n_subjects <= 200:
            raise ExperimentError("--subjects must be between 1 and 200")
        if not 1 <= self.n_trials <= 500:
            raise ExperimentError("--trials must be between 1 and 500")
        if not 1.0 <= self.time_scale <= 20.0:
            raise ExperimentError("--time-scale must be between 1 (real time) and 20")
        if self.port is not None and not self.port.strip():
            raise ExperimentError("--port needs a port or URL")
        if self.port is not None and self.is_virtual_clock:
            raise ExperimentError(
                "--virtual-clock plays on the built-in simulator; a robot at --port keeps the "
                "wall clock"
            )


def generate_demo_data(
    store: SessionStore, request: DemoDataRequest, stop: StopFlag = None
) -> Iterator[VolunteerProgress]:
    """Record `request.n_subjects` synthetic human sessions in `store` (see volunteers.py)."""
    profiles = make_profiles(request.n_subjects, request.seed, request.prefix)
    if request.is_virtual_clock:
        yield from record_virtual_sessions(
            store, profiles, request.n_trials, seed=request.seed, operator="demo-data", stop=stop
        )
        return
    yield from record_volunteer_sessions(
        store, profiles, request.n_trials, seed=request.seed, time_scale=request.time_scale,
        stop=stop, port=request.port,
    )  # fmt: skip


def demo_session_ids(store: SessionStore) -> list[str]:
    return [s.session_id for s in store.list() if s.synthetic and s.kind == "human"]


def run_experiment(
    name: str,
    config: ExperimentConfig,
    subjects: list[HumanSubject] | None = None,
    stop: StopFlag = None,
    fitness: str = "sessions",
) -> Iterator[ExperimentProgress | ExperimentResult]:
    """Run experiment `name` (one of `EXPERIMENTS`); yields progress, then the result."""
    from robota_gui.experiments import (
        experiment_adaptation,
        experiment_humans,
        experiment_init,
        experiment_unreliability,
    )

    if name == "unreliability":
        yield from experiment_unreliability.run(config, stop=stop)
    elif name == "init":
        yield from experiment_init.run(config, subjects or [], stop=stop)
    elif name == "humans":
        yield from experiment_humans.run(config, subjects or [], fitness=fitness, stop=stop)
    elif name == "adaptation":
        yield from experiment_adaptation.run(config, subjects or [], stop=stop)
    else:
        raise ExperimentError(f"unknown experiment {name!r}; choose from {', '.join(EXPERIMENTS)}")


NEEDS_HUMANS = ("init", "humans")
#: Which of the store's volunteers an experiment starts from: ``auto`` the real ones when
#: there are any (the synthetic ones then are left out, and said so), else the synthetic.
VOLUNTEER_CHOICES = ("auto", "real", "synthetic", "all")


@dataclass(frozen=True)
class VolunteerChoice:
    """The volunteers an experiment uses, those it left out, and why, in words."""

    subjects: tuple[HumanSubject, ...]
    left_out: tuple[HumanSubject, ...]
    message: str


def _ids(subjects) -> str:
    ids = [s.subject_id for s in subjects]
    return ", ".join(ids) if len(ids) <= 4 else f"{ids[0]}, {ids[1]}, … {ids[-1]}"


def choose_volunteers(subjects: list[HumanSubject], which: str = "auto") -> VolunteerChoice:
    """Never mix synthetic and real volunteers unasked (issue 25, item 12): ``auto`` takes
    the real ones when the store has both, and the message says what was left out."""
    if which not in VOLUNTEER_CHOICES:
        raise ExperimentError(f"--volunteers must be one of {', '.join(VOLUNTEER_CHOICES)}")
    real = [s for s in subjects if not s.is_synthetic]
    synthetic = [s for s in subjects if s.is_synthetic]
    if which == "all":
        chosen, left = list(subjects), []
    elif which == "synthetic":
        chosen, left = synthetic, real
    elif which == "real" or real:
        chosen, left = real, synthetic
    else:  # auto, and no real volunteer
        chosen, left = synthetic, []
    parts = [
        f"{len(group)} {kind} ({_ids(group)})"
        for kind, group in (
            ("real", [s for s in chosen if not s.is_synthetic]),
            ("synthetic", [s for s in chosen if s.is_synthetic]),
        )
        if group
    ]
    message = "volunteers: " + (" and ".join(parts) if parts else "none")
    if left:
        kind = "synthetic" if left[0].is_synthetic else "real"
        message += (
            f"; left out {len(left)} {kind} ({_ids(left)}): --volunteers all mixes them in, "
            f"--volunteers {kind} takes them alone"
        )
    return VolunteerChoice(tuple(chosen), tuple(left), message)


def subjects_for(
    name: str,
    store: SessionStore | None,
    demo_root: Path | None,
    stop: StopFlag = None,
    *,
    volunteers: str = "auto",
) -> Iterator[VolunteerProgress | VolunteerChoice | list[HumanSubject]]:
    """The volunteers an experiment starts from: the store's human sessions, chosen by
    `choose_volunteers` (a `VolunteerChoice` says which, before the list); when there are
    none and the experiment needs them, simulated volunteers played on a virtual clock and
    recorded into `demo_root` first (yielding their progress), so the experiment's files do
    not depend on the machine's load. The last item is the list of subjects."""
    everyone = human_subjects(store) if store is not None else []
    choice = choose_volunteers(everyone, volunteers)
    if choice.subjects or name not in NEEDS_HUMANS or demo_root is None:
        if everyone and name != "unreliability":  # the one that uses no volunteer
            yield choice
        yield list(choice.subjects)
        return
    if everyone:  # asked for a kind the store does not have
        raise ExperimentError(f"{choice.message}; no {volunteers} volunteer in the sessions")
    demo_root.mkdir(parents=True, exist_ok=True, mode=0o700)  # sessions are private
    demo_store = SessionStore(demo_root)
    if not human_subjects(demo_store):
        yield from generate_demo_data(demo_store, DemoDataRequest(is_virtual_clock=True), stop)
    subjects = human_subjects(demo_store)
    message = choose_volunteers(subjects).message
    yield VolunteerChoice(tuple(subjects), (), f"{message}, simulated into {demo_root}")
    yield subjects
