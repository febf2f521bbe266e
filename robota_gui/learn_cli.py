"""The `robota-gui learn` sub-command: a headless MultiDonut run on the simulated or a real
robot, written trial by trial to a learning session (resumable with --resume).

Cheap to import: the learner, robot and storage are imported inside the handler.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from dataclasses import dataclass
from typing import Any

from robota_gui.progress import Progress
from robota_gui.robot.wear_models import WEAR_MODEL_NAMES

log = logging.getLogger(__name__)

EXIT_SETUP = 1  # bad settings, missing sessions, storage problems
EXIT_ROBOT = 3  # the robot could not be reached, faulted or kept refusing trials
EXIT_ESTOP = 4  # the robot's emergency stop is latched: nothing moved since; reset, run again

EXIT_CODES_HELP = (
    "Exit status: 0 done, 1 setup or storage problem, 2 bad arguments, 3 the robot could not "
    "be reached, faulted or refused 3 trials in a row, 4 the emergency stop is latched (reset "
    "it and run again; an interrupted run continues with --resume ID)."
)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "learn",
        help="run the MultiDonut learner headless and write a learning session",
        description="Run the MultiDonut learner (paper sections II-IV) on the Fitness Gaussian, "
        "the robot, or both in turn (section IV: train on the Fitness Gaussian until a "
        "success, then continue on the robot). Every trial is written to a learning session; "
        "an interrupted run continues exactly with --resume ID.",
        epilog=EXIT_CODES_HELP,
    )
    p.add_argument(
        "--robot",
        default=None,
        metavar="sim|firmware|URL",
        help="'sim' (built-in simulated, wearing robot; default), 'firmware' (the reference C "
        "firmware on a pty), or a port / pyserial URL (the global --port names it too)",
    )
    p.add_argument(
        "--dims",
        default="delay",
        choices=("delay", "delay,speed", "all"),
        help="parameters learned: delay (1-D, speed fixed), delay,speed (2-D) or all (4-D)",
    )
    p.add_argument(
        "--init",
        default="random",
        metavar="random|human:ID[,ID]|sessions:ID[,ID]",
        help="start from random points, the first --n-init demonstrations of recorded "
        "sessions (human:...), or all trials of sessions (sessions:...)",
    )
    p.add_argument("--n-init", type=int, default=5, metavar="N", help="initial points (5)")
    p.add_argument(
        "--oracle",
        default="fitness-then-robot",
        choices=("fitness", "robot", "fitness-then-robot"),
        help="who decides success (default: fitness-then-robot, the section IV procedure)",
    )
    p.add_argument(
        "--trials",
        type=int,
        default=None,
        metavar="N",
        help="stop after N trials after initialisation (robot trials for fitness-then-robot; "
        "default 10, or unlimited when --successes is given)",
    )
    p.add_argument("--successes", type=int, default=None, metavar="N", help="stop at N successes")
    p.add_argument("--seed", type=int, default=0, help="learner seed (default 0)")
    p.add_argument(
        "--speed", type=float, default=None, help="1-D: fixed speed (default: successes' mean)"
    )
    p.add_argument(
        "--fast", action="store_true", help="built-in simulator in instant mode (no real time)"
    )
    p.add_argument(
        "--sim-wear",
        type=float,
        default=None,
        metavar="W",
        help="built-in simulator: wear per launch (default: the simulator's wearing robot)",
    )
    p.add_argument(
        "--wear-model",
        default=None,
        choices=WEAR_MODEL_NAMES,
        metavar="NAME",
        help="built-in simulator: how it wears (docs/simulator.md; default slower-launches)",
    )
    p.add_argument("--sim-seed", type=int, default=None, help="simulator seed (default: --seed)")
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="learner option (MultiDonutOptions field), repeatable; --option list names "
        "them with their values",
    )
    p.add_argument(
        "--baseline",
        action="store_true",
        help="afterwards, repeat the first robot trial's point as many times on the same "
        "(serviced) robot, in its own session: the Fig 10 comparison",
    )
    p.add_argument(
        "--adapt",
        action="store_true",
        help="the robust adaptive mode for a robot that may wear, in any direction (beyond the "
        "paper; docs/learning.md; --option overrides)",
    )
    p.add_argument("--session-id", default=None, metavar="ID", help="id of the new session")
    p.add_argument("--resume", default=None, metavar="ID", help="continue an interrupted run")
    p.add_argument("--operator", default="", help="who runs the experiment")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_learn)


@dataclass(frozen=True)
class OptionRange:
    """The values a learner option takes: `low` to `high` (each end open or closed), whole
    numbers only with `whole`, 0 or 1 with `switch`, and 'off' (None) with `can_be_off`."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False
    whole: bool = False
    can_be_off: bool = False

    def words(self) -> str:
        if self.whole and self.low == 0 and self.high == 1:
            return "0 (off) or 1 (on)"
        span = f"{_number(self.low)}, {_number(self.high)}"
        ends = "(["[not self.low_open] + span + ")]"[not self.high_open]
        kind = "a whole number" if self.whole else "a number"
        return f"{kind} in {ends}" + (", or off" if self.can_be_off else "")

    def holds(self, value: float) -> bool:
        if not math.isfinite(value) or (self.whole and not float(value).is_integer()):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below


def _number(x: float) -> str:
    return f"{int(x):,}".replace(",", " ") if float(x).is_integer() else f"{x:g}"


_FRACTION = OptionRange(0.0, 1.0)
_BELOW_ONE = OptionRange(0.0, 1.0, high_open=True)  # a hole that never closes the density
_POSITIVE_FRACTION = OptionRange(0.0, 1.0, low_open=True)
_WIDTH = OptionRange(0.0, 1.0, low_open=True)  # standardised: 1 = a parameter's range
_SCALE = OptionRange(0.0, 10.0, low_open=True)
_HALF_LIFE = OptionRange(0.0, 1_000_000.0, low_open=True, can_be_off=True)
_SWITCH = OptionRange(0, 1, whole=True)

#: Every learner option (`MultiDonutOptions` field) and its values: the learner's own checks,
#: and bounds where it has none, so that `--option fallback_cells_1d=-5` or `track_wear=-1`
#: is refused in words instead of running a learner that cannot work. docs/learning.md says
#: what each option does; `--option list` prints this table.
LEARNER_OPTION_RANGES: dict[str, OptionRange] = {
    "hole_height_near": _BELOW_ONE,
    "hole_height_far": _BELOW_ONE,
    "hole_sd_per_distance": _SCALE,
    "hole_sd_min": _WIDTH,
    "hole_sd_max": _WIDTH,
    "adaptation_hole_height": _BELOW_ONE,
    "adaptation_hole_sd": _WIDTH,
    "plain_hole_height": _BELOW_ONE,
    "plain_hole_sd": _WIDTH,
    "no_success_min_sd": _WIDTH,
    "few_successes_cov_scale": _SCALE,
    "fitted_cov_scale": _SCALE,
    "min_sd": _WIDTH,
    "n_successes_to_fit": OptionRange(1, 1000, whole=True),
    "min_weight": _POSITIVE_FRACTION,
    "forget_half_life_trials": _HALF_LIFE,
    "success_half_life_trials": _HALF_LIFE,
    "adaptation_retract": _POSITIVE_FRACTION,
    "success_fills_holes": _FRACTION,
    "success_fills_holes_sd": _SCALE,
    "drift_step": OptionRange(-1.0, 1.0),
    "drift_axis": OptionRange(0, 3, whole=True),  # 4-D has four parameters
    # The largest move of the hit window per trial (signed: the wear's direction). Half a
    # range is 1 000 ms of ΔT a trial, twice the adaptive mode's 0.25; a window moving more
    # leaves the box within two trials, which no outcome can follow.
    "track_wear": OptionRange(-0.5, 0.5),
    "track_hit_rate": _POSITIVE_FRACTION,
    "track_edge_sd": _WIDTH,
    "track_sharpness": OptionRange(0.0, 1000.0),
    "track_still_prior": _BELOW_ONE,
    "track_unknown_direction": _BELOW_ONE,
    "track_every_axis": _SWITCH,
    "track_plan": _SWITCH,
    "fitness_prior_cov_scale": OptionRange(0.0, 10.0),
    # Sampler budgets: at least one proposal or draw; the upper ends keep one ask under a
    # second or two and the grids within tens of megabytes.
    "rejection_max_proposals": OptionRange(1, 1_000_000, whole=True),
    "grid_below_acceptance": _FRACTION,
    "probe_every_asks": OptionRange(1, 10_000, whole=True),
    "collapsed_probe_proposals": OptionRange(1, 1_000_000, whole=True),
    "fallback_cells_1d": OptionRange(16, 1_000_000, whole=True),
    "fallback_cells_2d": OptionRange(4, 2048, whole=True),
    "resample_draws": OptionRange(16, 1_000_000, whole=True),
}


def learner_option_table() -> str:
    """`--option list`: every learner option with its values."""
    width = max(map(len, LEARNER_OPTION_RANGES))
    return "\n".join(
        f"{name.ljust(width)}  {limits.words()}" for name, limits in LEARNER_OPTION_RANGES.items()
    )


def parse_learner_options(specs: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """`["track_wear=0.25", "forget_half_life_trials=off"]` to learner options; ValueError in
    words for an unknown name or a value outside its range."""
    out: dict[str, Any] = {}
    for spec in specs:
        name, sep, text = spec.partition("=")
        name = name.strip()
        if not sep:
            raise ValueError(f"--option needs NAME=VALUE, got {spec!r}")
        limits = LEARNER_OPTION_RANGES.get(name)
        if limits is None:
            raise ValueError(
                f"--option: unknown learner option {name!r} (--option list names them)"
            )
        text = text.strip()
        if text.lower() in ("none", "off"):
            if not limits.can_be_off:
                raise ValueError(f"--option {name} cannot be off; it takes {limits.words()}")
            out[name] = None
            continue
        try:
            value: float = float(text)
        except ValueError:
            raise ValueError(f"--option {name}: {text!r} is not a number") from None
        if not limits.holds(value):
            raise ValueError(f"--option {name}={text}: it takes {limits.words()}")
        out[name] = int(value) if limits.whole else value
    return out


def _parse_init(text: str) -> tuple[str, tuple[str, ...]]:
    if text == "random":
        return "random", ()
    kind, sep, ids = text.partition(":")
    if kind not in ("human", "sessions") or not sep or not ids.strip(","):
        raise ValueError(
            f"--init must be random, human:ID[,ID...] or sessions:ID[,ID...], not {text!r}"
        )
    return kind, tuple(i for i in ids.split(",") if i)


class _LearnProgress:
    """The bar counts the trials the stop condition counts: with fitness-then-robot, the robot
    trials, from 0 again (the rate and ETA from then) once training on the Fitness Gaussian
    found a success."""

    def __init__(self, total: int | None, source: Any, enabled: bool) -> None:
        from robota_gui.learning.run_loop import OutcomeSource

        self.bar = Progress("learning", total, unit="trial", enabled=enabled)
        self._has_training = source is OutcomeSource.FITNESS_THEN_ROBOT
        self._was_training = False

    def show(self, snap: Any) -> None:
        from robota_gui.learning.run_loop import Phase

        is_training = self._has_training and snap.phase is Phase.FITNESS
        if self._was_training and not is_training:
            self.bar.restart(self.bar.total)
        self._was_training = is_training
        # Short: with the count, rate and ETA it fits 80 columns (the stage is in the summary).
        if is_training:
            note = f"fitness training: {snap.n_events} trials"
        else:
            note = f"{snap.phase.value}: {snap.n_phase_successes} successes"
        self.bar.update(snap.n_phase_trials, note)

    def close(self) -> None:
        self.bar.close()


def learned_from_words(n_told: int, events: Any) -> str:
    """The outcomes the learner was told, by where they came from: '36 outcomes (5 initial
    points, 21 on the Fitness Gaussian, 10 on the robot)'. Aborted trials tell it nothing."""
    from robota_gui.learning.run_loop import Phase

    told = [e for e in events if e.success is not None]
    parts = (
        (sum(e.is_init for e in told), "initial points"),
        (sum(not e.is_init and e.phase is Phase.FITNESS for e in told), "on the Fitness Gaussian"),
        (sum(not e.is_init and e.phase is Phase.ROBOT for e in told), "on the robot"),
    )
    words = ", ".join(f"{n} {where}" for n, where in parts if n)
    noun = "outcome" if n_told == 1 else "outcomes"
    return f"{n_told} {noun} ({words})" if words and len(told) == n_told else f"{n_told} {noun}"


def _fmt(value: float | None, pattern: str = "{:.3f}") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return pattern.format(value)


def cmd_learn(args: argparse.Namespace) -> int:
    from robota_gui.config import load_config
    from robota_gui.experiments.learning_session import (
        ESTOP_WORDS,
        EstopLatchedError,
        LearningSession,
        LearningSetupError,
        LearnSettings,
        trial_mode_words,
    )
    from robota_gui.learning.run_loop import (
        ESTOP_REFUSAL,
        OutcomeSource,
        Phase,
        ReplayMismatch,
        RunStatus,
    )
    from robota_gui.robot.interface import RobotError
    from robota_gui.storage import SessionStore, StorageError

    def fail(code: int, message: str) -> int:
        log.error("learn: %s", message)
        return code

    if args.option == ["list"]:
        print(learner_option_table())
        return 0
    port = getattr(args, "port", None)
    if args.robot is not None and port is not None and port != args.robot:
        return fail(2, f"--port {port} and --robot {args.robot} name two robots; give one")
    args.robot = args.robot or port or "sim"

    config = load_config(getattr(args, "config", None))
    root = args.sessions if getattr(args, "sessions", None) else config.sessions.root_path
    store = SessionStore(root)
    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS

    try:
        options = {
            **(ADAPT_TO_WEAR_OPTIONS if args.adapt else {}),
            **parse_learner_options(args.option),
        }
        init_kind, init_ids = _parse_init(args.init)
    except ValueError as exc:
        return fail(2, str(exc))

    settings = None
    oracle = args.oracle
    if args.resume is None:
        n_trials = args.trials
        if n_trials is None and args.successes is None:
            n_trials = 10
        try:
            settings = LearnSettings(
                dims=args.dims,
                init=init_kind,
                init_sessions=init_ids,
                n_init=args.n_init,
                oracle=oracle,
                n_trials=n_trials,
                n_successes=args.successes,
                seed=args.seed,
                fixed_speed=args.speed,
                options=options,
            )
            settings.learner_options()
        except LearningSetupError as exc:
            return fail(2, str(exc))
    else:
        try:
            loaded = store.load(args.resume)
        except StorageError as exc:
            return fail(EXIT_SETUP, str(exc))
        stored = (loaded.meta.extra.get("learning") or {}) if loaded.meta else {}
        oracle = (stored.get("settings") or {}).get("oracle", oracle)
        resumed_robot = ((loaded.meta.config or {}).get("robot") or {}) if loaded.meta else {}

    robot = sim = core = None
    needs_robot = OutcomeSource(oracle) is not OutcomeSource.FITNESS
    sim_setup = _sim_setup(args, resumed_robot if args.resume is not None else None)
    run_config = config.as_dict()
    run_config["robot"].update(port=args.robot)
    if args.robot == "sim":
        run_config["robot"].update(sim_setup)
    from robota_gui.core.core_client import lower_gui_thread_priority, restore_thread_priority

    niceness_before = None
    if needs_robot:
        try:
            robot, sim, core = _open_robot(args, config, sim_setup)
        except RobotError as exc:
            return fail(EXIT_ROBOT, f"cannot reach the robot: {exc.message}")
        # The learner (this thread) yields the CPU to the core on a busy machine, until the
        # command ends: called in-process (tests), the caller gets its priority back, and
        # the processes it starts later do not inherit a lowered one.
        niceness_before = lower_gui_thread_priority()
        if args.robot == "sim" and args.resume is not None:
            note = _restore_simulator(sim, store.load(args.resume), resumed_robot)
            print(f"robota-gui learn: {note}", file=sys.stderr)
    session = None
    progress = None
    try:
        try:
            if args.resume is not None:
                session = LearningSession.resume(
                    store,
                    args.resume,
                    robot,
                    n_trials=args.trials,
                    n_successes=args.successes,
                )
            else:
                assert settings is not None
                session = LearningSession.start(
                    settings,
                    store,
                    robot,
                    session_id=args.session_id,
                    operator=args.operator,
                    config=run_config,
                )
        except EstopLatchedError as exc:
            return fail(EXIT_ESTOP, f"{exc} (no session was started)")
        except (LearningSetupError, ReplayMismatch, StorageError) as exc:
            return fail(EXIT_SETUP, str(exc))
        if robot is not None:
            log.info("learn: %s", trial_mode_words(robot.identity))
        s = session.settings
        print(f"session {session.session_id}", file=sys.stderr)  # before the bar's first draw
        progress = _LearnProgress(s.n_trials, s.source, enabled=not args.quiet)
        last = None
        try:
            for last in session.steps():
                progress.show(last)
                if last.status is RunStatus.FAULT:
                    break
        except StorageError as exc:
            progress.close()
            return fail(EXIT_SETUP, f"{exc}; the session {session.session_id} stays open")
        except KeyboardInterrupt:
            progress.close()
            print(
                f"robota-gui learn: interrupted; every finished trial is saved. Continue with: "
                f"robota-gui learn --resume {session.session_id}",
                file=sys.stderr,
            )
            raise
        progress.close()
        assert last is not None
        events = session.run.events
        robot_events = [e for e in events if e.phase is Phase.ROBOT and not e.is_init]
        print(f"session: {session.session_id}")
        print(f"status: {last.status.value} ({last.message})")
        print(f"oracle: {s.oracle}, dims: {s.dims}, init: {s.init}, seed: {s.seed}")
        print(f"stage: {last.stage.value}")
        refused = f", {last.n_refused} refused (never run, no row)" if last.n_refused else ""
        print(f"trials recorded: {last.n_events}, {last.n_aborted} aborted{refused}")
        print(f"learned from: {learned_from_words(last.n_told, events)}")
        print(f"successes among them: {last.n_told_successes}")
        if s.source is OutcomeSource.FITNESS_THEN_ROBOT:
            n_train = sum(1 for e in events if e.phase is Phase.FITNESS and not e.is_init)
            hits = sum(1 for e in robot_events if e.success)
            n_robot = sum(1 for e in robot_events if e.success is not None)
            print(f"training trials on the Fitness Gaussian: {n_train}")
            print(f"robot trials: {n_robot}, robot successes: {hits}")
        print(f"measure 1 (trials to 10 successes): {_fmt(last.measure1, '{}')}")
        print(f"measure 2 (success rate after the first): {_fmt(last.measure2)}")
        print(f"rolling success rate (last 10): {_fmt(last.rolling_success_rate)}")
        print(f"sampler acceptance rate: {_fmt(last.acceptance_rate)}")
        moved = session.run.md.wear_moved
        if moved is not None:
            name = session.space.names[session.run.md.options.drift_axis]
            unit = " ms" if name == "delay_ms" else f" ({name})"
            print(
                f"wear tracker: the hit window moved {moved:+.4g}{unit} since the first robot trial"
            )
        if args.baseline and last.status is not RunStatus.FAULT:
            code = _baseline(args, store, robot, session, robot_events)
            if code:
                return code
        if last.status is RunStatus.FAULT:
            resume = (
                f"The session {session.session_id} stays open; continue with: "
                f"robota-gui learn --resume {session.session_id}"
            )
            if last.refusal == ESTOP_REFUSAL:
                # No row for the trial it refused: nothing moved.
                return fail(EXIT_ESTOP, f"{ESTOP_WORDS}. {resume}")
            if last.refusal:
                return fail(
                    EXIT_ROBOT,
                    f"robot refused: {last.message}. No row was written for a refused "
                    f"trial. {resume}",
                )
            return fail(EXIT_ROBOT, f"robot fault: {last.message}. Fix the robot. {resume}")
        return 0
    finally:
        if progress is not None:
            progress.close()
        if session is not None:
            session.close()
        if core is not None:
            core.close()  # disconnects the robot and closes the simulator
        restore_thread_priority(niceness_before)


def _baseline(args: argparse.Namespace, store: Any, robot: Any, session: Any, robot_events) -> int:
    """Fig 10: repeat the point first run on the robot, as often as the learner ran there."""
    from robota_gui.experiments.baselines import run_repeat_baseline
    from robota_gui.robot.interface import RobotError
    from robota_gui.storage import StorageError

    if robot is None or not robot_events:
        print("baseline: no robot trials to compare with", file=sys.stderr)
        return 0
    first = robot_events[0]
    try:
        result, baseline_id = run_repeat_baseline(
            store, robot, session.space, first.x, len(robot_events), of_session=session.session_id
        )
    except (RobotError, StorageError) as exc:
        log.error("learn: baseline failed: %s", exc)
        return EXIT_ROBOT if isinstance(exc, RobotError) else EXIT_SETUP
    hits = sum(1 for e in robot_events if e.success)

    def boxes(outcomes) -> str:
        return "".join("?" if o is None else ("#" if o else ".") for o in outcomes)

    print(f"baseline session: {baseline_id}")
    print(f"MultiDonut on the robot:   {boxes([e.success for e in robot_events])} {hits} hits")
    print(
        f"repeat the first success: {boxes(result.outcomes)} {result.n_successes} hits "
        f"(last hit at trial {result.last_success_trial or '-'})"
    )
    return 0


#: Headless runs draw nothing: a few samples a second are enough for the driver's hints, and
#: a slow rate keeps a loaded machine from falling behind the robot's telemetry.
LEARN_TELEMETRY_HZ = 20


def _sim_setup(args: argparse.Namespace, resumed: dict | None) -> dict:
    """The built-in simulator's seed, wear and mode: a resumed run's own (from its session's
    config), otherwise from the arguments."""
    if resumed and resumed.get("port") == "sim" and "sim_seed" in resumed:
        return {
            "sim_seed": int(resumed["sim_seed"]),
            "sim_wear_per_launch": resumed.get("sim_wear_per_launch"),
            "sim_realtime": bool(resumed.get("sim_realtime", True)),
            "sim_wear_model": resumed.get("sim_wear_model"),
        }
    return {
        "sim_seed": args.seed if args.sim_seed is None else args.sim_seed,
        "sim_wear_per_launch": args.sim_wear,
        "sim_realtime": not args.fast,
        "sim_wear_model": args.wear_model,
    }


def _open_robot(args: argparse.Namespace, config: Any, sim_setup: dict):
    """Connect the robot named by --robot through the control core, in a process of its own
    (docs/architecture.md): the learner's arithmetic here then cannot hold up the robot link's
    keep-alive. Returns (robot, simulator or None, the core)."""
    from dataclasses import replace

    from robota_gui.core.control_core import CoreOptions
    from robota_gui.core.core_client import CoreProcess
    from robota_gui.core.remote_devices import RemoteConnection

    robot_config = replace(config.robot, port=args.robot, telemetry_hz=LEARN_TELEMETRY_HZ)
    options = CoreOptions(
        config=replace(config, robot=robot_config),
        use_joystick=False,
        start_teleop=False,
        robot_options=tuple(sim_setup.items()),
    )
    core = CoreProcess(options)
    try:
        connection = RemoteConnection(core, args.robot)
        connection.connect()
    except BaseException:
        core.close()
        raise
    return connection.robot, connection.simulator, core


def _restore_simulator(sim: Any, loaded: Any, resumed: dict) -> str:
    """Bring a fresh built-in simulator to where the interrupted run left it: same seed (set
    when it started), then every launch and strike of the recorded robot trials replayed on its
    physics, in order, so wear and noise continue as if never interrupted."""
    if not (resumed.get("port") == "sim" and "sim_seed" in resumed):
        return (
            "this session did not record the simulator's seed and wear: the run continues on "
            "a fresh simulated robot, so it is not the run it continues"
        )
    launches = [
        t
        for t in loaded.trials
        if t.extra.get("phase") == "robot" and t.extra.get("t_launch_ms") is not None
    ]

    sim.replay_launches(
        [
            (
                t.speed,
                (t.delay_ms, t.theta1_deg, t.theta2_deg)
                if t.extra.get("t_strike_ms") is not None
                else None,
            )
            for t in launches
        ]
    )
    return (
        f"simulator restored: seed {resumed['sim_seed']}, {len(launches)} recorded launches "
        "replayed (wear and noise continue where the run stopped)"
    )
