"""`robota-gui demo-data` and `robota-gui experiment NAME`: simulated volunteers' sessions and
the paper's experiments from the command line. Top-level because it glues experiments, storage
and (for PNG figures, lazily) `robota_gui.gui.figures`."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path
from typing import Any

from robota_gui.robot.wear_models import WEAR_MODEL_NAMES

log = logging.getLogger(__name__)

EXPERIMENT_NAMES = ("unreliability", "init", "humans", "adaptation")
#: As `demo_data.VOLUNTEER_CHOICES` (not imported: the parser is built without numpy).
VOLUNTEER_CHOICES = ("auto", "real", "synthetic", "all")


def register(subparsers: Any) -> None:
    demo = subparsers.add_parser(
        "demo-data",
        help="record human sessions played by simulated volunteers (marked synthetic)",
        description="Simulated novices play through the real teleop path (scripted stick -> "
        "teleop loop -> serial link -> simulated robot whose clock runs --time-scale times "
        "faster). Each subject becomes one human session marked synthetic; the sessions are "
        "also exported to CSV.",
    )
    demo.add_argument("--subjects", type=int, default=13, help="volunteers (13, as the paper)")
    demo.add_argument("--trials", type=int, default=20, help="decided trials each (20)")
    demo.add_argument("--seed", type=int, default=0, help="random seed (0)")
    demo.add_argument(
        "--time-scale",
        type=float,
        default=None,
        help="the simulated robot's clock speed-up, 1 = real time (4); a robot at --port "
        "keeps its own clock, so the two are refused together",
    )
    demo.add_argument(
        "--virtual-clock",
        action="store_true",
        help="play on the simulator's firmware on a virtual clock instead of through the "
        "teleop loop in real time: the same sessions for a seed at any load (as the "
        "experiments' volunteers)",
    )
    demo.add_argument("--export", metavar="CSV", help="CSV to write (default: none)")
    demo.set_defaults(func=cmd_demo_data)

    exp = subparsers.add_parser(
        "experiment",
        help="run one of the paper's experiments (CSV of runs, summary, figures)",
        description="Experiments of 'Learning from Failed Demonstrations in Unreliable "
        "Systems': unreliability (Fig 3), init (Fig 8), humans (Fig 9), adaptation (Fig 10, "
        "section IV). Each writes NAME_runs.csv, NAME_summary.csv, NAME_summary.md and PNG "
        "figures into --out; the summary states whether the paper's results hold here.",
    )
    exp.add_argument(
        "name", choices=EXPERIMENT_NAMES, metavar="NAME", help=", ".join(EXPERIMENT_NAMES)
    )
    exp.add_argument("--runs", type=int, default=20, help="runs (seeds) per condition (20)")
    exp.add_argument("--seed", type=int, default=0, help="first seed (0)")
    exp.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    exp.add_argument(
        "--max-trials", type=int, default=400, help="cap of a run on the Fitness Gaussian (400)"
    )
    exp.add_argument(
        "--fitness",
        choices=("sessions", "table1"),
        default="sessions",
        help="humans: Fitness Gaussian fitted on the volunteers' hits (default) or Table I's",
    )
    exp.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="MultiDonut option (MultiDonutOptions field), e.g. forget_half_life_trials=3",
    )
    exp.add_argument(
        "--wear-model",
        default="slower-launches",
        choices=WEAR_MODEL_NAMES,
        metavar="NAME",
        help="how the simulated robot wears (docs/simulator.md): " + ", ".join(WEAR_MODEL_NAMES),
    )
    exp.add_argument(
        "--volunteers",
        choices=VOLUNTEER_CHOICES,
        default="auto",
        help="which human sessions init, humans and adaptation start from: auto (the real "
        "volunteers when there are any, else the synthetic; what is left out is said), real, "
        "synthetic or all (mixed). With none, simulated volunteers are played on a virtual "
        "clock into OUT/demo-sessions",
    )
    exp.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="local worker processes for the experiment's cells (1: here); every simulated "
        "robot runs on a virtual clock, so the files are the same for any N and any load",
    )
    exp.add_argument(
        "--dask",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the cells on this Dask cluster (pip install 'robota-gui[dask]')",
    )
    exp.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    exp.set_defaults(func=cmd_experiment)


def _store(args: argparse.Namespace):
    from robota_gui.storage import SessionStore

    root = getattr(args, "sessions", None)
    if root is None:
        from robota_gui.config import load_config

        root = load_config(getattr(args, "config", None)).sessions.root_path
    store = SessionStore(Path(root))  # says so in words if the path is a file
    store.root.mkdir(parents=True, exist_ok=True)
    return store


def _fail(message: str, code: int = 1) -> int:
    log.error("%s", message)
    return code


def cmd_demo_data(args: argparse.Namespace) -> int:
    from robota_gui.experiments.demo_data import (
        DEFAULT_TIME_SCALE,
        DemoDataRequest,
        generate_demo_data,
    )
    from robota_gui.experiments.experiment_runs import ExperimentError
    from robota_gui.experiments.session_stats import compare_with_paper, decided_trials, table1
    from robota_gui.storage import StorageError, export_csv

    try:
        port = getattr(args, "port", None)
        if port is not None and args.time_scale is not None:
            raise ExperimentError(
                "--time-scale speeds up the built-in simulated robot only; a robot at --port "
                "plays in real time"
            )
        if args.virtual_clock and args.time_scale is not None:
            raise ExperimentError("--time-scale is for the real-time path, not --virtual-clock")
        time_scale = DEFAULT_TIME_SCALE if args.time_scale is None else args.time_scale
        request = DemoDataRequest(
            args.subjects, args.trials, args.seed, time_scale, port=port,
            is_virtual_clock=args.virtual_clock,
        )  # fmt: skip
        store = _store(args)
    except (ExperimentError, StorageError, OSError) as exc:
        return _fail(str(exc), 2)
    ids: list[str] = []
    t0 = time.monotonic()
    try:
        for p in generate_demo_data(store, request):
            if p.session_id and p.session_id not in ids:
                ids.append(p.session_id)
            if p.n_trials_done == p.n_trials:
                print(
                    f"  {p.subject_id}: {p.n_trials_done} trials, {p.n_hits} hits ({p.session_id})",
                    flush=True,
                )
    except (StorageError, RuntimeError, OSError) as exc:
        return _fail(f"demo data stopped: {exc}")
    records = [t for i in ids for t in store.load(i).trials]
    trials = decided_trials(records)
    print(
        f"recorded {len(ids)} synthetic human sessions in {store.root} "
        f"({time.monotonic() - t0:.0f} s): {trials.n} decided trials, {trials.n_hits} hits "
        f"({trials.hit_rate:.1%}; paper 53 of 266 = 19.9 %)"
    )
    stats = table1(trials)
    print("Table I (ours / paper):")
    for c in compare_with_paper(stats, trials.hit_rate):
        flag = "ok " if c.is_within else "OFF"
        print(f"  {flag} {c.what:22s} {c.ours:9.3f} / {c.paper:9.3f}  (± {c.tolerance:g}) {c.why}")
    if args.export:
        report = export_csv(store, ids, args.export)
        if report.problems:
            return _fail("export failed: " + "; ".join(report.problems))
        print(f"exported to {args.export}")
    return 0


def cmd_experiment(args: argparse.Namespace) -> int:
    from robota_gui.experiments.demo_data import VolunteerChoice, run_experiment, subjects_for
    from robota_gui.experiments.experiment_runs import ExperimentConfig, ExperimentError
    from robota_gui.experiments.runs_summary import (
        ExperimentProgress,
        ExperimentResult,
        markdown,
        write_result,
    )
    from robota_gui.experiments.sweep_executor import DaskUnavailable
    from robota_gui.experiments.volunteers import VolunteerProgress
    from robota_gui.progress import Progress
    from robota_gui.storage import StorageError

    out = Path(args.out)
    try:
        options = {}
        for text in args.option:
            key, sep, value = text.partition("=")
            if not sep:
                raise ExperimentError(f"--option needs NAME=VALUE, not {text!r}")
            try:
                options[key.strip()] = float(value) if "." in value or "e" in value else int(value)
            except ValueError:
                raise ExperimentError(f"--option {key}: {value!r} is not a number") from None
        config = ExperimentConfig(
            runs=args.runs,
            seed=args.seed,
            max_trials=args.max_trials,
            md_options=options,
            wear_model=args.wear_model,
            workers=args.workers,
            dask=args.dask,
        )
        out.mkdir(parents=True, exist_ok=True)
        store = _store(args)
    except (ExperimentError, OSError, StorageError) as exc:
        return _fail(str(exc), 2)
    t0 = time.monotonic()
    subjects = []
    try:
        items = subjects_for(args.name, store, out / "demo-sessions", volunteers=args.volunteers)
        bar = None
        try:
            for item in items:
                if isinstance(item, VolunteerProgress):
                    if bar is None:
                        n = item.n_subjects * item.n_trials
                        bar = Progress("simulated volunteers", n, unit="trial")
                    done = item.subject_index * item.n_trials + item.n_trials_done
                    bar.update(done, f"{item.subject_id}: {item.n_hits} hits")
                elif isinstance(item, VolunteerChoice):
                    print(f"  {item.message}", flush=True)
                else:
                    subjects = item
        finally:
            if bar is not None:
                bar.close()
        result = None
        bar = None
        try:
            for event in run_experiment(args.name, config, subjects, fitness=args.fitness):
                if isinstance(event, ExperimentProgress):
                    if bar is None:
                        bar = Progress(args.name, event.n_total, unit="run")
                    bar.update(event.n_done, event.message)
                elif isinstance(event, ExperimentResult):
                    result = event
        finally:
            if bar is not None:
                bar.close()
    except (ExperimentError, StorageError, DaskUnavailable) as exc:
        return _fail(str(exc), 2)
    if result is None:
        return _fail("the experiment produced no result")
    try:
        paths = write_result(result, out)
    except OSError as exc:  # the results are printed, so a full disk loses nothing
        print(markdown(result))
        return _fail(f"the results above could not be written to {out}: {exc}", 1)
    figure_note = ""
    if not args.no_figures:
        try:
            from robota_gui.gui.figures import render_all
        except ImportError as exc:
            figure_note = f"figures skipped: PySide6/pyqtgraph not available ({exc})"
        else:
            paths += render_all(result.figures, out)
    print(markdown(result))
    print(f"wrote {', '.join(str(p) for p in paths)} in {time.monotonic() - t0:.1f} s")
    if figure_note:
        print(figure_note)
    return 0
