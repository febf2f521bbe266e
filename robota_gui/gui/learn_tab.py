"""The "Robot learns" tab: a live MultiDonut run (paper sections II-IV) with its distribution,
holes, trials, metrics, a scrubber to replay any past trial, and the Fig 10 comparison with the
"repeat the first success" baseline. The run itself happens in a `LearnWorker` thread.

Over 800 lines on purpose: the tab's settings form, controls, views and the slots that tie
them to its worker; the run itself is in gui.learn_worker and experiments.learning_session.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping, Sequence

from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import (
    QApplication,
    QCheckBox,
    QComboBox,
    QFormLayout,
    QFrame,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QScrollArea,
    QSlider,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from robota_gui.experiments.learning_session import (
    ADAPT_TO_WEAR_OPTIONS,
    LearningSetupError,
    LearnSettings,
    ParameterSpace,
    build_learner,
)
from robota_gui.gui.density_view import DensityView, ViewTrials
from robota_gui.gui.density_worker import DensityFrame, DensityWorker
from robota_gui.gui.guarded_fields import GuardedComboBox, GuardedSpinBox
from robota_gui.gui.learn_worker import LearnRequest, LearnWorker
from robota_gui.gui.trial_strip import TrialStrip
from robota_gui.gui.worker_threads import FrameGate
from robota_gui.learning import DensityGrid, MultiDonut
from robota_gui.learning.blas import one_blas_thread
from robota_gui.learning.run_loop import Phase, RunSnapshot, RunStatus, TrialEvent
from robota_gui.robot.wear_models import WEAR_MODELS, WearModel

#: Redraw timer: at most this many redraws per second, whatever the trial rate.
REDRAW_HZ = 30
#: Grid cells: 1-D curve, and per side of the 2-D heatmap (live and when scrubbing).
GRID_CELLS_1D = 600
GRID_CELLS_2D = 200

#: The paper's terms behind the plain words on screen (tooltips).
_ORACLE_TERMS = {
    "fitness-then-robot": "The Fitness Gaussian (section II-F) gives the outcomes until the "
    "learner succeeds, then the robot does (section IV)",
    "fitness": "Outcomes from the Fitness Gaussian fitted to human hits (section II-F)",
}
_METRIC_TERMS = {
    "measure1": "Measure 1 of the paper (section III): trials needed to reach 10 successes",
    "measure2": "Measure 2 of the paper (section III): success rate after the first success",
}

_DIMS = (("1-D: ΔT (speed fixed)", "delay"), ("2-D: ΔT and speed", "delay,speed"))
_DIMS_ALL = ("4-D: ΔT, speed, θ1, θ2 (beyond the paper)", "all")
_INIT = (
    ("5 random points", "random"),
    ("N human demonstrations from sessions", "human"),
    ("all trials of sessions", "sessions"),
)
_ORACLE = (
    ("Model of human hits first, then the robot", "fitness-then-robot"),
    ("Model of human hits only (noise-free)", "fitness"),
    ("Robot only", "robot"),
)


def _fmt(value, pattern: str = "{:.3f}") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return pattern.format(value)


def _point_words(space: ParameterSpace | None, x) -> str:
    if x is None or space is None:
        return "–"
    speed, delay, t1, t2 = space.to_trial(x)
    text = f"ΔT {delay:.0f} ms, v {speed:.3f}"
    if space.dims == "all":
        text += f", θ1 {t1:.2f}°, θ2 {t2:.2f}°"
    return text


#: Options the "adapt to wear" preset gained after sessions were saved with it, oldest first:
#: a session saved with the preset as it was then still reloads with the box ticked.
_ADAPT_KEYS_ADDED_LATER = ("fitness_prior_cov_scale", "track_every_axis", "track_plan")


def is_adapt_preset(options: Mapping[str, object]) -> bool:
    """Whether a run's learner options are the "adapt to wear" preset, now or as it was."""
    current = dict(ADAPT_TO_WEAR_OPTIONS)
    versions = [
        {k: v for k, v in current.items() if k not in _ADAPT_KEYS_ADDED_LATER[n:]}
        for n in range(len(_ADAPT_KEYS_ADDED_LATER) + 1)
    ]
    return dict(options) in versions


class LearnTab(QWidget):
    """The tab; constructed with the app's `AppServices` (it never builds devices itself,
    except the private instant-mode simulator of the fast mode)."""

    def __init__(self, services, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.services = services
        self.worker: LearnWorker | None = None
        self.baseline_worker: LearnWorker | None = None
        self.density: DensityWorker | None = None
        self.frame: DensityFrame | None = None  # what is on screen
        self.fitness = None
        self.space: ParameterSpace | None = None
        self.settings: LearnSettings | None = None
        self.session_id: str | None = None
        self.events: list[TrialEvent] = []
        self.snapshot: RunSnapshot | None = None
        self._dirty = False
        self._scrub_n: int | None = None
        self._n_told = 0
        self._told_outcomes: list[bool] = []
        self._init_marks: list[int] = []
        self._robot_outcomes: list[bool | None] = []
        self._frame_serial = -1
        self.n_ticks = 0
        self._worker_key: tuple[int, str] = (0, "")  # the worker's words last shown
        self._baseline_message = ""
        #: Closed while a frame is drawn: a fast run's threads then leave the GIL to the window.
        self.gate = FrameGate()
        self._n_redraws_seen = 0
        self._is_starting = False  # start() lays the plot out once, for the run
        # Before the density thread and any run start (set once, never undone; the app has
        # done it already at start-up, a test or a benchmark may not have).
        one_blas_thread()
        self._build()
        self.view.on_painted = self._on_plot_painted
        # Re-armed by each tick to keep a steady 1/REDRAW_HZ cadence: a plain 33 ms repeating
        # timer restarts from the moment it fires, so every late tick was a frame lost.
        self.timer = QTimer(self)
        self.timer.setTimerType(Qt.TimerType.PreciseTimer)  # coarse timers slip 5 %
        self.timer.setSingleShot(True)
        self.timer.timeout.connect(self._on_tick)
        self._next_tick_s = time.monotonic() + 1.0 / REDRAW_HZ
        self.timer.start(int(1000 / REDRAW_HZ))
        self.dims.currentIndexChanged.connect(self._preview_space)
        self._preview_space()
        self._update_buttons()

    def _preview_space(self) -> None:
        """With no run to show, lay the plot out over the chosen space: its axes in the
        parameters' units and ranges, not an empty 0..1 box."""
        if self.space is not None or self._is_starting:
            return
        space = ParameterSpace(self.dims.currentData(), fixed_speed=1.0)  # speed: not drawn
        self.view.configure(space.names, space.bounds, None)

    # ------------------------------------------------------------------ layout
    def _build(self) -> None:
        self.dims = GuardedComboBox()
        for text, value in (*_DIMS, _DIMS_ALL):
            self.dims.addItem(text, value)
        self.init = GuardedComboBox()
        for text, value in _INIT:
            self.init.addItem(text, value)
        self.init_sessions = QLineEdit()
        self.init_sessions.setPlaceholderText("session ids, comma separated")
        self.n_init = GuardedSpinBox()
        self.n_init.setRange(1, 1000)
        self.n_init.setValue(5)
        self.oracle = GuardedComboBox()
        for text, value in _ORACLE:
            self.oracle.addItem(text, value)
            tip = _ORACLE_TERMS.get(value, "")
            self.oracle.setItemData(self.oracle.count() - 1, tip, Qt.ItemDataRole.ToolTipRole)
        self.n_trials = GuardedSpinBox()
        self.n_trials.setRange(0, 100000)
        self.n_trials.setValue(10)
        self.n_trials.setSpecialValueText("no limit")
        self.n_successes = GuardedSpinBox()
        self.n_successes.setRange(0, 100000)
        self.n_successes.setSpecialValueText("no limit")
        self.seed = GuardedSpinBox()
        self.seed.setRange(0, 2**31 - 1)
        self.fast = QCheckBox("fast mode (private simulator, instant)")
        self.adapt = QCheckBox("adapt to wear (options beyond the paper)")
        self.adapt.setToolTip(
            "Weighs stories of how the robot wears (which way the hit window moves, how far, "
            "how fast, whether it narrows, or nothing at all) by the robot's hits and misses, "
            "and strikes where the likeliest of them put the window now. Needs no direction "
            "or rate; on a robot that does not wear it scores as well as the paper's learner "
            "(docs/learning.md). " + ", ".join(f"{k}={v}" for k, v in ADAPT_TO_WEAR_OPTIONS.items())
        )
        self.wear_model = GuardedComboBox()
        for info in WEAR_MODELS.values():
            self.wear_model.addItem(f"{info.model.value}: {info.summary}", info.model.value)
        self.wear_model.setCurrentIndex(self.wear_model.findData(WearModel.SLOWER_LAUNCHES.value))
        self.wear_model.setToolTip(
            "How fast mode's private simulator wears (docs/simulator.md, 'Wear models'). "
            "Without fast mode the run is on the window's own robot, which wears as its "
            "settings say (recorded in the session)"
        )
        self.log_scale = QCheckBox("log-scale density")
        self.log_scale.toggled.connect(self._on_log_scale)
        self.rank_scale = QCheckBox("2-D map: colour by rank")
        self.rank_scale.setChecked(True)
        self.rank_scale.setToolTip(
            "Colour each cell by the share of the box that is less dense (its rank), so the "
            "map shows where the learner looks first even when nearly all of the density sits "
            "in a few cells, as after a run that adapts to wear. Off: the density over its "
            "peak (linear, or log10 with the box above)"
        )
        self.rank_scale.toggled.connect(self._on_rank_scale)
        self.hole_map = QCheckBox("2-D map: the holes alone")
        self.hole_map.setToolTip(
            "Colour the map by the holes' factor Π(1 − h·e) (section II-D): 1 where the "
            "failures carved nothing, dark where they carved the density out, whatever the "
            "distribution's scale"
        )
        self.hole_map.toggled.connect(self._on_hole_map)

        for combo in (self.dims, self.init, self.oracle, self.wear_model):
            # Long item texts must not widen the side panel (they show in the drop-down).
            combo.setSizeAdjustPolicy(
                QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon
            )
            combo.setMinimumContentsLength(14)
        form = QFormLayout()
        form.addRow("Dimensions", self.dims)
        form.addRow("Start from", self.init)
        form.addRow("Sessions", self.init_sessions)
        form.addRow("Demonstrations", self.n_init)
        form.addRow("Outcome", self.oracle)
        stop_row = QHBoxLayout()
        stop_row.addWidget(self.n_trials)
        stop_row.addWidget(QLabel("trials or"))
        stop_row.addWidget(self.n_successes)
        stop_row.addWidget(QLabel("hits"))
        form.addRow("Stop after", stop_row)
        form.addRow("Seed", self.seed)
        self.fast.toggled.connect(self._update_buttons)
        form.addRow(self.fast)
        form.addRow("Simulator wears", self.wear_model)
        form.addRow(self.adapt)
        form.addRow(self.log_scale)
        form.addRow(self.rank_scale)
        form.addRow(self.hole_map)
        settings_box = QGroupBox("Settings")
        settings_box.setLayout(form)

        self.run_button = QPushButton("Run")
        self.pause_button = QPushButton("Pause after this trial")
        self.stop_button = QPushButton("Stop now")
        self.step_button = QPushButton("Single step")
        self.reset_button = QPushButton("Reset")
        self.baseline_button = QPushButton("Run baseline: repeat the first success")
        self.run_button.clicked.connect(self._on_run)
        self.pause_button.clicked.connect(self._on_pause)
        self.stop_button.clicked.connect(self._on_stop)
        self.step_button.clicked.connect(self._on_step)
        self.reset_button.clicked.connect(self.reset)
        self.baseline_button.clicked.connect(self._on_baseline)
        buttons = QVBoxLayout()
        row = QHBoxLayout()
        row.addWidget(self.run_button)
        row.addWidget(self.step_button)
        buttons.addLayout(row)
        row = QHBoxLayout()
        row.addWidget(self.pause_button)
        row.addWidget(self.stop_button)
        buttons.addLayout(row)
        buttons.addWidget(self.reset_button)
        buttons.addWidget(self.baseline_button)
        # Runs left open (a crash, a fault, a stop before the end) continue exactly.
        self.open_runs = GuardedComboBox()
        self.open_runs.setSizeAdjustPolicy(
            QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon
        )
        self.open_runs.setMinimumContentsLength(14)
        self.open_runs.setPlaceholderText("no learning run left open")
        self.resume_button = QPushButton("Resume")
        self.resume_button.clicked.connect(self._on_resume)
        resume_row = QHBoxLayout()
        resume_row.addWidget(self.open_runs, 1)
        resume_row.addWidget(self.resume_button)
        buttons.addLayout(resume_row)

        self.metric_labels: dict[str, QLabel] = {}
        metrics = QFormLayout()
        for key, title in (
            ("status", "Status"),
            ("phase", "Outcome from"),
            ("stage", "Stage"),
            ("trials", "Trials"),
            ("successes", "Successes"),
            ("measure1", "Trials to 10 successes"),
            ("measure2", "Success after the first"),
            ("rolling", "Rolling success (10)"),
            ("acceptance", "Sampler acceptance"),
            ("holes", "Holes"),
            ("wear", "Hit window moved"),
            ("commanded", "Commanded next"),
            ("last", "Last trial"),
            ("session", "Session"),
        ):
            label = QLabel("–")
            label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
            label.setWordWrap(True)
            self.metric_labels[key] = label
            metrics.addRow(title, label)
        for key, tip in _METRIC_TERMS.items():
            metrics.labelForField(self.metric_labels[key]).setToolTip(tip)
            self.metric_labels[key].setToolTip(tip)
        self.metric_labels["wear"].setToolTip(
            "How far the wear tracker (adapt to wear) estimates the region of good strikes has "
            "moved since the first robot trial; 'off' for the paper's learner"
        )
        metrics_box = QGroupBox("Metrics")
        metrics_box.setLayout(metrics)
        self.message = QLabel("")
        self.message.setWordWrap(True)
        self.message.setStyleSheet("color: #d33; font-weight: bold;")

        side = QVBoxLayout()
        side.addWidget(settings_box)
        side.addLayout(buttons)
        side.addWidget(self.message)
        side.addWidget(metrics_box)
        side.addStretch(1)
        side_inner = QWidget()
        side_inner.setLayout(side)
        # Scrolls on small screens rather than squeezing the metrics out of sight.
        side_widget = QScrollArea()
        side_widget.setWidget(side_inner)
        side_widget.setWidgetResizable(True)
        side_widget.setFrameShape(QFrame.Shape.NoFrame)
        side_widget.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        # Wide enough for the panel and a vertical scroll bar, so nothing is cut on the right.
        bar_px = side_widget.verticalScrollBar().sizeHint().width()
        side_widget.setMinimumWidth(side_inner.minimumSizeHint().width() + bar_px + 4)
        side_widget.setMaximumWidth(max(420, side_widget.minimumWidth()))

        self.view = DensityView()
        self.scrubber = QSlider(Qt.Orientation.Horizontal)
        self.scrubber.setRange(0, 0)
        self.scrubber.valueChanged.connect(self._on_scrub)
        self.scrub_label = QLabel("live")
        scrub_row = QHBoxLayout()
        scrub_row.addWidget(QLabel("Replay at trial"))
        scrub_row.addWidget(self.scrubber, 1)
        scrub_row.addWidget(self.scrub_label)
        self.strip = TrialStrip("All trials: before the 1st success, to the 10th, after")
        self.strip.setToolTip(
            "The blocks of Fig 7 of the paper: trials before the first success, up to the "
            "tenth, and after it"
        )
        self.robot_strip = TrialStrip("The learner on the robot")
        self.robot_strip.setToolTip("The MultiDonut search (section II-D), as in Fig 10")
        self.baseline_strip = TrialStrip("Repeat the first success")
        fig10 = QHBoxLayout()
        fig10.addWidget(self.robot_strip)
        fig10.addWidget(self.baseline_strip)

        centre = QVBoxLayout()
        centre.addWidget(self.view, 1)
        centre.addLayout(scrub_row)
        centre.addWidget(self.strip)
        centre.addLayout(fig10)
        centre_widget = QWidget()
        centre_widget.setLayout(centre)

        splitter = QSplitter()
        splitter.addWidget(side_widget)
        splitter.addWidget(centre_widget)
        splitter.setStretchFactor(1, 1)
        layout = QHBoxLayout(self)
        layout.addWidget(splitter)

    # ------------------------------------------------------------------ settings
    def remembered_fields(self) -> dict[str, QWidget]:
        """The fields the window remembers between starts (`remembered_fields.py`)."""
        return {
            "dims": self.dims, "init": self.init, "init_sessions": self.init_sessions,
            "n_init": self.n_init, "oracle": self.oracle, "n_trials": self.n_trials,
            "n_successes": self.n_successes, "seed": self.seed, "fast": self.fast,
            "wear_model": self.wear_model, "adapt": self.adapt, "log_scale": self.log_scale,
            "rank_scale": self.rank_scale,
        }  # fmt: skip

    def settings_from_fields(self) -> LearnSettings:
        """The settings the fields describe; raises LearningSetupError in words."""
        init = self.init.currentData()
        ids = tuple(s.strip() for s in self.init_sessions.text().split(",") if s.strip())
        n_trials = self.n_trials.value() or None
        n_successes = self.n_successes.value() or None
        return LearnSettings(
            dims=self.dims.currentData(),
            init=init,
            init_sessions=ids if init != "random" else (),
            n_init=self.n_init.value(),
            oracle=self.oracle.currentData(),
            n_trials=n_trials,
            n_successes=n_successes,
            seed=self.seed.value(),
            options=dict(ADAPT_TO_WEAR_OPTIONS) if self.adapt.isChecked() else {},
        )

    def set_fields(self, settings: LearnSettings, fast: bool | None = None) -> None:
        """Show ``settings`` in the fields (for tests, screenshots and resumed runs)."""
        for combo, value in (
            (self.dims, settings.dims),
            (self.init, settings.init),
            (self.oracle, settings.oracle),
        ):
            combo.setCurrentIndex(max(combo.findData(value), 0))
        self.init_sessions.setText(",".join(settings.init_sessions))
        self.n_init.setValue(settings.n_init)
        self.n_trials.setValue(settings.n_trials or 0)
        self.n_successes.setValue(settings.n_successes or 0)
        self.seed.setValue(settings.seed)
        self.adapt.setChecked(is_adapt_preset(settings.options))
        if fast is not None:
            self.fast.setChecked(fast)

    # ------------------------------------------------------------------ run control
    @property
    def is_running(self) -> bool:
        return self.worker is not None and self.worker.isRunning()

    @property
    def is_busy(self) -> bool:
        baseline = self.baseline_worker
        return self.is_running or (baseline is not None and baseline.isRunning())

    def start(
        self,
        settings: LearnSettings | None = None,
        *,
        fast: bool | None = None,
        pause_at_trial: int | None = None,
        resume_id: str | None = None,
    ) -> bool:
        """Start a run (from the fields unless ``settings`` given); False with a message if
        it cannot start."""
        if self.is_busy:
            return False
        try:
            if settings is None and resume_id is None:
                settings = self.settings_from_fields()
        except LearningSetupError as exc:
            self._show_message(str(exc))
            return False
        # The run lays the plot out when it starts (`_configure`): a preview of the chosen
        # space now, twice (the fields, then the reset), cost the GUI thread 65 ms in the
        # event of the press of "run" (bench_learn_gui's longest stall).
        self._is_starting = True
        try:
            if settings is not None:
                self.set_fields(settings, fast)
            fast = self.fast.isChecked() if fast is None else fast
            self.reset()
        finally:
            self._is_starting = False
        request = LearnRequest(
            settings=settings,
            resume_id=resume_id,
            fast=fast,
            sim_seed=settings.seed if settings is not None else 0,
            sim_wear_model=self.wear_model.currentData(),
            pause_at_trial=pause_at_trial,
        )
        self.worker = LearnWorker(self.services, request, gate=self.gate)
        self.worker.run_failed.connect(self._show_message)
        self.worker.finished.connect(self._on_worker_finished)
        self.worker.start()
        self._show_message("")
        self._update_buttons()
        return True

    def _on_run(self) -> None:
        if self.is_running and self.worker is not None:
            self.worker.control.resume()  # continue a paused run
            self._show_message("")
            self._update_buttons()
            return
        self.start()

    def _on_pause(self) -> None:
        if self.worker is not None:
            self.worker.control.pause()

    def _on_stop(self) -> None:
        for worker in (self.worker, self.baseline_worker):
            if worker is not None:
                worker.control.stop()

    def _on_step(self) -> None:
        if self.is_running and self.worker is not None:
            self.worker.control.step()
        elif not self.is_busy and self.start():
            assert self.worker is not None
            self.worker.control.step()

    def reset(self) -> None:
        """Forget the shown run (stopping it first if it is still going)."""
        if self.is_busy:
            self._on_stop()
            return
        if self.density is not None:
            self.density.stop()
        self.density = None
        self.frame = None
        self._scrub_n = None
        self._n_told = 0
        self._told_outcomes: list[bool] = []
        self._init_marks: list[int] = []
        self._robot_outcomes: list[bool | None] = []
        self._frame_serial = -1
        self.space = None
        self.settings = None
        self.session_id = None
        self.events = []
        self.snapshot = None
        self.scrubber.blockSignals(True)
        self.scrubber.setRange(0, 0)
        self.scrubber.blockSignals(False)
        self.scrub_label.setText("live")
        self.strip.set_outcomes([])
        self.robot_strip.set_outcomes([])
        self.baseline_strip.set_outcomes([])
        for label in self.metric_labels.values():
            label.setText("–")
        self.baseline_worker = None
        self._worker_key = (0, "")
        self._baseline_message = ""
        self._preview_space()
        self._update_buttons()

    def refresh_open_runs(self) -> None:
        """List the learning sessions left open, newest first (cheap: no trials are read)."""
        try:
            runs = [s for s in self.services.store.unclosed() if s.kind == "learning"]
        except Exception as exc:  # an unreadable folder is a message, not a crash
            self._show_message(f"Sessions folder: {exc}")
            runs = []
        current = self.open_runs.currentData()
        self.open_runs.clear()
        for summary in sorted(runs, key=lambda r: r.created_at, reverse=True):
            self.open_runs.addItem(
                f"{summary.session_id} ({summary.n_trials} trials)", summary.session_id
            )
        if current is not None:
            self.open_runs.setCurrentIndex(max(self.open_runs.findData(current), 0))
        self._update_buttons()

    def _on_worker_finished(self) -> None:
        self.refresh_open_runs()  # a run that faulted or was abandoned can be resumed
        self._update_buttons()

    def _on_resume(self) -> None:
        session_id = self.open_runs.currentData()
        if session_id:
            self.start(resume_id=session_id, fast=self.fast.isChecked())

    def showEvent(self, event) -> None:  # Qt override
        super().showEvent(event)
        if not self.is_busy:
            self.refresh_open_runs()

    def _on_baseline(self) -> None:
        """Repeat the point first run on the robot (section IV's comparison, Fig 10)."""
        if self.is_busy or self.space is None:
            return
        first = next((e for e in self.events if e.phase is Phase.ROBOT and not e.is_init), None)
        if first is None:
            first = next((e for e in self.events if e.success), None)
        if first is None:
            self._show_message("No success yet: nothing to repeat.")
            return
        n = max(sum(1 for e in self.events if e.phase is Phase.ROBOT and not e.is_init), 10)
        fast = self.worker.request.fast if self.worker is not None else self.fast.isChecked()
        request = LearnRequest(
            settings=self.settings,
            fast=fast,
            sim_seed=self.settings.seed if self.settings else 0,
            sim_wear_model=(
                self.worker.request.sim_wear_model
                if self.worker is not None
                else self.wear_model.currentData()
            ),
            baseline_point=first.x,
            baseline_space=self.space,
            n_baseline=n,
            baseline_of=self.session_id or "",
        )
        self.baseline_worker = LearnWorker(self.services, request, gate=self.gate)
        self.baseline_worker.run_failed.connect(self._show_message)
        self.baseline_worker.finished.connect(self._update_buttons)
        self.baseline_worker.start()
        self._update_buttons()

    def _update_buttons(self) -> None:
        running = self.is_running
        busy = self.is_busy
        paused = running and self.worker is not None and self.worker.control.is_paused
        self.run_button.setText("Continue" if paused else "Run")
        self.run_button.setEnabled(not busy or paused)
        self.pause_button.setEnabled(running and not paused)
        self.stop_button.setEnabled(busy)
        self.step_button.setEnabled(not busy or paused)
        self.reset_button.setEnabled(not busy and self.space is not None)
        self.baseline_button.setEnabled(not busy and bool(self._robot_outcomes))
        self.resume_button.setEnabled(not busy and self.open_runs.count() > 0)
        self.open_runs.setEnabled(not busy)
        for field in (
            self.dims,
            self.init,
            self.init_sessions,
            self.n_init,
            self.oracle,
            self.n_trials,
            self.n_successes,
            self.seed,
            self.fast,
            self.wear_model,
            self.adapt,
        ):
            field.setEnabled(not busy)
        # The wear model is the private simulator's: a run on the window's own robot wears as
        # that robot does (its settings are in the session), whatever the box said (issue 25).
        self.wear_model.setEnabled(not busy and self.fast.isChecked())

    def _show_message(self, text: str) -> None:
        is_problem = text.startswith(("Robot", "Emergency", "Display", "No success")) or (
            "rror" in text
        )
        self.message.setStyleSheet(
            "color: #c22; font-weight: bold;" if is_problem else "color: #247; font-weight: bold;"
        )
        self.message.setText(text)

    def running_work(self) -> list[str]:
        """What closing the window would end, in words for its confirmation ([] for nothing)."""
        work = []
        if self.is_running:
            which = f" {self.session_id}" if self.session_id else ""
            work.append(
                f"Robot learns: the learning run{which} ends after the trial in flight; its "
                "session stays open and is offered for resume at the next start."
            )
        baseline = self.baseline_worker
        if baseline is not None and baseline.isRunning():
            work.append("Robot learns: the repeat of the first success is stopped.")
        return work

    def shutdown(self) -> None:
        """Called by the window on close: stop the run between trials and wait for it."""
        self.timer.stop()
        self.gate.open()
        if self.worker is not None and self.worker.isRunning():
            # Left open, not stopped: the next start offers it for resume (issue 25).
            self.worker.leave_open()
            self.worker.wait(8000)
        baseline = self.baseline_worker
        if baseline is not None and baseline.isRunning():
            baseline.control.stop()
            baseline.wait(8000)
        if self.density is not None:
            self.density.stop()

    def _on_plot_painted(self) -> None:
        # Opened once the rest of this window flush (trial strips, metrics) is painted too.
        if not self.gate.is_open:
            QTimer.singleShot(0, self.gate.open)

    # ------------------------------------------------------------------ pulling state
    def _on_tick(self) -> None:
        self.n_ticks += 1
        period_s = 1.0 / REDRAW_HZ
        now = time.monotonic()
        self._next_tick_s += period_s
        if self._next_tick_s < now:  # more than a period late: start afresh, no burst
            self._next_tick_s = now + period_s
        self.timer.start(max(0, round((self._next_tick_s - now) * 1000)))
        # The run's threads hold back from here until the frame is painted (or, with nothing
        # to draw, until the end of this tick): never longer than one tick.
        drawing = self.is_busy and self.view.isVisible() and not self.window().isMinimized()
        if drawing:
            self.gate.close()
        else:
            self.gate.open()
        try:
            self._pull()
        except Exception as exc:  # never let a timer slot take the window down
            self._show_message(f"Display error: {type(exc).__name__}: {exc}")
        if drawing and self._n_redraws_seen == self.view.n_redraws:
            self.gate.open()  # nothing new was drawn: no paint to wait for
        self._n_redraws_seen = self.view.n_redraws

    def _pull(self) -> None:
        worker = self.worker
        if worker is not None:
            if self.space is None:
                info = worker.session_info()
                if info is not None:
                    self._configure(*info)
            if self.space is not None:
                new = worker.events_since(len(self.events))
                if new:
                    self._add_events(new)
                snap = worker.snapshot()
                if snap is not None and snap is not self.snapshot:
                    self.snapshot = snap
                    self._dirty = True
                n_faults, message = worker.message_key
                message = message or worker.error
                key = (n_faults, message)
                if message and key != self._worker_key:
                    self._worker_key = key  # shown once: others may replace it
                    self._show_message(message)
        baseline = self.baseline_worker
        if baseline is not None:
            outcomes = [e.success for e in baseline.events_since(0)]
            self.baseline_strip.set_outcomes(outcomes, show_blocks=False)
            message = baseline.message or baseline.error
            if message and message != self._baseline_message:
                self._baseline_message = message
                self._show_message(message)
        density = self.density
        if density is not None:
            frame = density.latest()
            if frame is not None and frame.serial != self._frame_serial:
                self._frame_serial = frame.serial
                self._dirty = True
        if self._dirty:
            self._dirty = False
            self._redraw()
            self._update_buttons()

    def _configure(
        self, settings: LearnSettings, space: ParameterSpace, session_id: str | None
    ) -> None:
        self.settings, self.space, self.session_id = settings, space, session_id
        if self.worker is not None and self.worker.request.resume_id is not None:
            self.set_fields(settings)  # show what the resumed run was started with
        # The replica lives on the density thread: the GUI thread only draws its frames.
        self.density = DensityWorker(
            build_learner(settings, space),
            self._make_grid,
            lut=self.view.lut,
            gate=self.gate,
            hole_lut=self.view.hole_lut,
        )
        self.density.is_hole_map_wanted = self.hole_map.isChecked()
        self.density.scale_wanted = self.view.map_scale
        self.fitness = space.fitness()
        self.view.configure(space.names, space.bounds, self.fitness)
        self.metric_labels["session"].setText(session_id or "–")
        self._dirty = True

    def _make_grid(self, md: MultiDonut) -> DensityGrid:
        """Called on the density thread."""
        space = self.space
        assert space is not None
        b = space.bounds
        if md.dim == 1:
            return DensityGrid(md, b[0], shape=GRID_CELLS_1D)
        fixed = None
        if md.dim > 2:
            # 4-D: the (ΔT, v) slice through the hitting pose.
            fixed = [0.0, 0.0, space.theta1_deg, space.theta2_deg]
        return DensityGrid(md, b[0], b[1], shape=GRID_CELLS_2D, fixed=fixed)

    @property
    def n_told(self) -> int:
        return self._n_told

    def _add_events(self, new: list[TrialEvent]) -> None:
        assert self.density is not None
        self.events.extend(new)
        for e in new:  # kept incrementally: long runs must not cost O(n) per frame
            if e.success is not None:
                if e.is_init:
                    self._init_marks.append(self._n_told)
                self._told_outcomes.append(e.success)
                self._n_told += 1
            if e.phase is Phase.ROBOT and not e.is_init:
                self._robot_outcomes.append(e.success)
        self.density.add_events(new)
        follow = self._scrub_n is None
        self.scrubber.blockSignals(True)
        self.scrubber.setRange(0, self._n_told)
        if follow:
            self.scrubber.setValue(self._n_told)
        self.scrubber.blockSignals(False)
        self._dirty = True

    # ------------------------------------------------------------------ scrubber
    def _on_scrub(self, value: int) -> None:
        if self.density is None:
            return
        if value >= self._n_told:
            self._scrub_n = None
            self.scrub_label.setText("live")
        else:
            self._scrub_n = value
            self.scrub_label.setText(f"{value} / {self._n_told}")
        self.density.request_scrub(self._scrub_n)  # evaluated on the density thread
        self._dirty = True

    def show_trial(self, n: int | None) -> None:
        """Replay the distribution after ``n`` told trials (None: live)."""
        if self.density is None:
            return
        self.scrubber.setValue(self._n_told if n is None else n)

    # ------------------------------------------------------------------ drawing
    def _redraw(self) -> None:
        density = self.density
        if density is None or self.space is None:
            return
        if density.error:
            self._show_message(f"Display error: {density.error}")
        frame = density.latest()
        if frame is None:
            return
        self.frame = frame
        snap = self.snapshot
        live = frame.scrub is None
        next_point = snap.next_point if (snap is not None and live and not snap.is_done) else None
        last_point = frame.points[-1] if frame.n_trials else None
        if live and snap is not None and snap.last_point is not None:
            last_point = snap.last_point
        trials = ViewTrials(points=frame.points, outcomes=frame.outcomes)
        self.view.show_state(frame, frame.holes, trials, next_point, last_point)
        self._update_metrics(frame)
        highlight = (self._scrub_n - 1) if (self._scrub_n and self._scrub_n > 0) else None
        self.strip.set_outcomes(self._told_outcomes, marks=self._init_marks, highlight=highlight)
        self.robot_strip.set_outcomes(self._robot_outcomes, show_blocks=False)

    def _update_metrics(self, frame: DensityFrame) -> None:
        snap = self.snapshot
        if snap is None:
            return
        status = snap.status.value
        worker = self.worker
        if snap.status is RunStatus.RUNNING and worker is not None and worker.control.is_paused:
            status = "pausing after this trial"
        detail = f" – {snap.message}" if snap.message and snap.message != status else ""
        self._set_label("status", status + detail)
        self._set_label(
            "phase", "Fitness Gaussian (training)" if snap.phase is Phase.FITNESS else "robot"
        )
        self._set_label("stage", snap.stage.value.replace("_", " "))
        refused = f", {snap.n_refused} refused by the robot" if snap.n_refused else ""
        self._set_label(
            "trials",
            f"{snap.n_phase_trials} this phase ({snap.n_told} learned from, "
            f"{snap.n_aborted} aborted{refused})",
        )
        self._set_label(
            "successes",
            f"{snap.n_phase_successes} this phase ({snap.n_told_successes} learned from)",
        )
        self._set_label("measure1", _fmt(snap.measure1, "{}"))
        self._set_label("measure2", _fmt(snap.measure2, "{:.0%}"))
        self._set_label("rolling", _fmt(snap.rolling_success_rate, "{:.0%}"))
        if snap.last_sampler == "wear-plan":  # no sampler ran: the wear planner chose
            self._set_label("acceptance", "— (wear planner's best point)")
        else:
            self._set_label(
                "acceptance", f"{_fmt(snap.acceptance_rate, '{:.1%}')} ({snap.last_sampler})"
            )
        shown = "" if frame.scrub is None else f" (at trial {frame.n_trials})"
        self._set_label("holes", f"{len(frame.holes)}{shown}")
        names = self.space.names if self.space is not None else ()
        self._set_label("wear", _wear_words(frame.wear_moved, names, frame.wear_axis))
        self._set_label("commanded", _point_words(self.space, snap.next_point))
        last = self.events[-1] if self.events else None
        if last is not None:
            outcome = "aborted" if last.success is None else ("hit" if last.success else "miss")
            self._set_label("last", f"#{last.index} {_point_words(self.space, last.x)}: {outcome}")

    def _set_label(self, key: str, text: str) -> None:
        # Only changed texts: each setText of a word-wrapped label re-lays out the side panel.
        label = self.metric_labels[key]
        if label.text() != text:
            label.setText(text)

    def _on_hole_map(self, on: bool) -> None:
        self.view.set_hole_map(on)
        if self.density is not None:
            # Frames from now on bring the map's colours; until then the view colours it.
            self.density.is_hole_map_wanted = on
        self._dirty = True

    def _on_rank_scale(self, on: bool) -> None:
        self.view.set_rank_scale(on)
        if self.density is not None:
            self.density.scale_wanted = self.view.map_scale
        self._dirty = True

    def _on_log_scale(self, on: bool) -> None:
        self.view.set_log_scale(on)
        if self.density is not None:
            self.density.scale_wanted = self.view.map_scale
        if self.space is not None:
            self.view.configure(self.space.names, self.space.bounds, self.fitness)
        self._dirty = True


def _wear_words(moved: float | None, names: Sequence[str], axis: int) -> str:
    """The wear tracker's estimate for the metrics panel (since the first robot trial: the
    label's tooltip says so, so the value fits on one line)."""
    if moved is None:
        return "off"
    name = names[axis] if axis < len(names) else f"parameter {axis}"
    return f"{moved:+.0f} ms" if name == "delay_ms" else f"{moved:+.3g} in {name}"


def wait_until(predicate, timeout_s: float = 20.0) -> bool:
    """Process Qt events until ``predicate()`` is true (screenshots and benchmarks)."""
    app = QApplication.instance()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        app.processEvents()
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def screenshot_states(tab: LearnTab) -> Iterator[str]:
    """Put the tab in the states worth a screenshot (1-D and 2-D, mid-run, fast mode) and
    yield a file-name stem for each; the screenshots script grabs the window in between."""
    runs = (
        (
            "learn_tab_1d_mid_run",
            LearnSettings(dims="delay", oracle="fitness-then-robot", n_trials=40, seed=4),
            12,
        ),
        (
            "learn_tab_2d_mid_run",
            LearnSettings(dims="delay,speed", oracle="fitness", n_trials=120, seed=2),
            25,
        ),
        *(
            (
                f"learn_tab_{name}_adapt_to_wear",
                LearnSettings(
                    dims=dims,
                    oracle="fitness-then-robot",
                    n_trials=40,
                    seed=4,
                    options=dict(ADAPT_TO_WEAR_OPTIONS),
                ),
                pause_at,
            )
            for name, dims, pause_at in (("1d", "delay", 14), ("2d", "delay,speed", 24))
        ),
    )
    for stem, settings, pause_at in runs:
        tab.start(settings, fast=True, pause_at_trial=pause_at)

        def paused() -> bool:
            snap = tab.snapshot
            return (
                snap is not None
                and snap.status is RunStatus.PAUSED
                and (tab.worker is not None and not tab.worker.events_since(len(tab.events)))
            )

        wait_until(paused, 30.0)
        wait_until(lambda: False, 0.2)  # a few redraw ticks
        yield stem
        if stem.startswith("learn_tab_2d"):
            tab.log_scale.setChecked(True)  # the same state on the log scale
            wait_until(lambda: False, 0.2)
            yield f"{stem}_log_scale"
            tab.log_scale.setChecked(False)
            tab.hole_map.setChecked(True)  # the same state, the map of the holes alone
            wait_until(lambda: False, 0.2)
            yield f"{stem}_holes_alone"
            tab.hole_map.setChecked(False)
        tab._on_stop()
        if tab.worker is not None:
            tab.worker.wait(10000)
        wait_until(lambda: not tab.is_busy, 5.0)
