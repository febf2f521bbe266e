"""The Experiments tab: run one of the paper's experiments (unreliability, init, humans,
adaptation) off the GUI thread with a progress bar, then show its summary table, the paper's
claims checked, and its figures; the CSV, Markdown and PNG files land in the output folder."""

from __future__ import annotations

import contextlib
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import (
    QAbstractItemView,
    QComboBox,
    QFormLayout,
    QFrame,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QProgressBar,
    QPushButton,
    QScrollArea,
    QSpinBox,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QTabWidget,
    QTextEdit,
    QVBoxLayout,
    QWidget,
)

from robota_gui.experiments.demo_data import (
    VOLUNTEER_CHOICES,
    VolunteerChoice,
    run_experiment,
    subjects_for,
)
from robota_gui.experiments.experiment_runs import EXPERIMENTS, ExperimentConfig
from robota_gui.experiments.runs_summary import (
    ExperimentProgress,
    ExperimentResult,
    FigureSpec,
    markdown,
    write_result,
)
from robota_gui.experiments.volunteers import VolunteerProgress
from robota_gui.gui.figures import figure_widget, groups_min_width, render_figure
from robota_gui.gui.generator_worker import GeneratorWorker
from robota_gui.user_dirs import default_output_dir

#: Each experiment in words, and (tooltip) the paper's figure it reproduces.
DESCRIPTIONS = {
    "unreliability": (
        "How unreliable the robot is: 8 starting points, each repeated 7 times on the wearing "
        "robot.",
        "Fig 3 of the paper",
    ),
    "init": (
        "Does starting from human trials help? The learner from human against random starting "
        "points, 1-D and 2-D.",
        "Fig 8 of the paper (MultiDonut initialisation)",
    ),
    "humans": (
        "Learner against volunteers: trials to 10 successes, 1-D and 2-D.",
        "Fig 9 of the paper (Measures 1 and 2)",
    ),
    "adaptation": (
        "On the wearing robot: the trained learner against repeating the first success.",
        "Fig 10 of the paper, section IV",
    ),
}
SUMMARY_COLUMNS = ("group", "metric", "n", "mean", "SD", "median", "IQR", "missing")
POLL_MS = 50


@dataclass(frozen=True)
class NotSaved:
    """A finished experiment whose files could not be written."""

    result: ExperimentResult
    out_dir: Path
    reason: str


def _os_words(exc: OSError) -> str:
    return f"{exc.strerror or exc}" + (f" ({exc.filename})" if exc.filename else "")


def usable_folder(folder: Path) -> str | None:
    """Why results cannot be written into ``folder`` (created if missing), or None."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
    except OSError as exc:
        return _os_words(exc)
    return None


def _experiment_job(
    name: str,
    config: ExperimentConfig,
    store,
    out: Path,
    fitness: str = "sessions",
    *,
    volunteers: str = "auto",
    notes: list[str] | None = None,
):
    """The worker's generator: volunteers (demo data if needed), the runs, the files.
    `notes` gets the words of which volunteers were used and which left out (issue 25 item
    12: never mixed unasked), for the tab to keep on screen while the run goes on."""

    def job(stop) -> Iterator[object]:
        subjects = []
        for item in subjects_for(name, store, out / "demo-sessions", stop, volunteers=volunteers):
            if isinstance(item, VolunteerProgress):
                yield item
            elif isinstance(item, VolunteerChoice):
                if notes is not None:
                    notes.append(item.message)
            else:
                subjects = item
        for item in run_experiment(name, config, subjects, stop, fitness=fitness):
            if isinstance(item, ExperimentResult):
                try:
                    write_result(item, out)
                except OSError as exc:  # a full disk, a folder gone: still show the results
                    yield NotSaved(item, out, _os_words(exc))
                    continue
            yield item

    return job


class _WholeHeight(QWidget):
    """A panel a splitter may not squeeze below what its wrapped text needs at its width
    (a splitter asks only for one line of a word-wrapped label)."""

    def fit(self) -> None:
        layout = self.layout()
        if layout is not None and layout.hasHeightForWidth():
            self.setMinimumHeight(layout.totalHeightForWidth(max(self.width(), 1)))
        else:
            self.setMinimumHeight(self.sizeHint().height())

    def resizeEvent(self, event) -> None:  # Qt override
        super().resizeEvent(event)
        self.fit()


class ExperimentsTab(QWidget):
    def __init__(self, services, parent=None) -> None:
        super().__init__(parent)
        self.services = services
        self.store = services.store
        self.worker: GeneratorWorker | None = None
        self.result: ExperimentResult | None = None
        self.out_dir: Path | None = None
        self.figure_paths: list[Path] = []
        self._t0 = 0.0

        self.name_combo = QComboBox()
        self.name_combo.addItems(EXPERIMENTS)
        self.description = QLabel()
        self.description.setWordWrap(True)
        self.runs_spin = QSpinBox()
        self.runs_spin.setRange(1, 500)
        self.runs_spin.setValue(20)
        self.seed_spin = QSpinBox()
        self.seed_spin.setRange(0, 1_000_000)
        self.fitness_combo = QComboBox()
        self.fitness_combo.addItem("fitted on the volunteers' hits", "sessions")
        self.fitness_combo.addItem("the paper's published values", "table1")
        self.fitness_combo.setItemData(1, "Table I of the paper", Qt.ItemDataRole.ToolTipRole)
        self.volunteers_combo = QComboBox()
        self.volunteers_combo.addItems(VOLUNTEER_CHOICES)
        self.volunteers_combo.setToolTip(
            "Which recorded volunteers the experiment starts from: auto takes the real ones "
            "when there are any (the synthetic ones are then left out, and said so), else the "
            "synthetic; real, synthetic or all (mixed) choose. With none, simulated volunteers "
            "are played on a virtual clock."
        )
        # The user's data folder, never beside a sessions folder in a checkout (issue 25 item 10).
        self.out_edit = QLineEdit(str(default_output_dir("experiments")))
        self.run_button = QPushButton("Run")
        self.stop_button = QPushButton("Stop")
        self.stop_button.setEnabled(False)
        self.progress = QProgressBar()
        self.progress.setRange(0, 100)
        self.progress.setValue(0)
        self.status = QLabel("Choose an experiment and press Run.")
        self.status.setWordWrap(True)
        self.volunteer_label = QLabel("")  # which volunteers the running experiment uses
        self.volunteer_label.setWordWrap(True)
        self._volunteer_notes: list[str] = []

        form = QFormLayout()
        form.addRow("Experiment", self.name_combo)
        form.addRow("", self.description)
        form.addRow("Runs (seeds)", self.runs_spin)
        form.addRow("First seed", self.seed_spin)
        form.addRow("Humans judged by", self.fitness_combo)
        form.addRow("Volunteers", self.volunteers_combo)
        form.addRow("Output folder", self.out_edit)
        buttons = QHBoxLayout()
        buttons.addWidget(self.run_button)
        buttons.addWidget(self.stop_button)
        buttons.addWidget(self.progress, 1)
        controls = QVBoxLayout()
        controls.addLayout(form)
        controls.addLayout(buttons)
        controls.addWidget(self.status)
        controls.addWidget(self.volunteer_label)

        self.summary = QTableWidget(0, len(SUMMARY_COLUMNS))
        self.summary.setHorizontalHeaderLabels(SUMMARY_COLUMNS)
        self.summary.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.summary.verticalHeader().setVisible(False)
        self.summary.horizontalHeader().setSectionResizeMode(
            QHeaderView.ResizeMode.ResizeToContents
        )
        self.checks = QTextEdit()
        self.checks.setReadOnly(True)
        self.checks.setPlaceholderText("The paper's results, checked, appear here.")
        left = QSplitter(Qt.Orientation.Vertical)
        self._controls = top = _WholeHeight()
        top.setLayout(controls)
        left.addWidget(top)
        left.addWidget(self.checks)
        left.addWidget(self.summary)
        left.setSizes([220, 220, 360])
        self.figures = QTabWidget()
        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(left)
        split.addWidget(self.figures)
        split.setSizes([560, 760])
        layout = QVBoxLayout(self)
        layout.addWidget(split)

        self.name_combo.currentTextChanged.connect(self._on_name)
        self.run_button.clicked.connect(self._on_run)
        self.stop_button.clicked.connect(self._on_stop)
        self._timer = QTimer(self)
        self._timer.setInterval(POLL_MS)
        self._timer.timeout.connect(self._poll)
        self._on_name(self.name_combo.currentText())

    def remembered_fields(self) -> dict[str, QWidget]:
        """The fields the window remembers between starts (`remembered_fields.py`)."""
        return {
            "experiment": self.name_combo, "runs": self.runs_spin, "seed": self.seed_spin,
            "fitness": self.fitness_combo, "out": self.out_edit,
            "volunteers": self.volunteers_combo,
        }  # fmt: skip

    def _say(self, words: str) -> None:
        self.status.setText(words)
        self._controls.fit()  # a long message wraps onto more lines

    def _on_name(self, name: str) -> None:
        words, term = DESCRIPTIONS.get(name, ("", ""))
        self.description.setText(words)
        self.description.setToolTip(term)
        self._controls.fit()
        self.fitness_combo.setEnabled(name == "humans")
        self.volunteers_combo.setEnabled(name != "unreliability")  # the one with no volunteers

    @property
    def is_busy(self) -> bool:
        return self.worker is not None and self.worker.isRunning()

    def start(self, name: str, config: ExperimentConfig, out_dir: str | Path) -> None:
        """Run experiment `name` in a worker thread; results go to `out_dir`."""
        if self.is_busy:
            return
        problem = usable_folder(Path(out_dir))
        if problem is not None:
            self._say(
                f"The results cannot be written to {out_dir}: {problem}. Choose another "
                "output folder."
            )
            return
        self.out_dir = Path(out_dir)
        self.result = None
        self.figure_paths = []
        fitness = self.fitness_combo.currentData() or "sessions"
        self._volunteer_notes = []
        self.volunteer_label.setText("")
        job = _experiment_job(
            name,
            config,
            self.store,
            self.out_dir,
            fitness,
            volunteers=self.volunteers_combo.currentText(),
            notes=self._volunteer_notes,
        )
        self.worker = GeneratorWorker(job, self)
        self.run_button.setEnabled(False)
        self.stop_button.setEnabled(True)
        self.progress.setValue(0)
        self._say(f"Running {name}…")
        self._t0 = time.monotonic()
        self.worker.start()
        self._timer.start()

    def _on_run(self) -> None:
        name = self.name_combo.currentText()
        try:
            config = ExperimentConfig(runs=self.runs_spin.value(), seed=self.seed_spin.value())
        except ValueError as exc:
            self._say(str(exc))
            return
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        base = Path(self.out_edit.text().strip() or ".").expanduser()
        self.start(name, config, base / f"{name}-{stamp}")

    def _on_stop(self) -> None:
        if self.worker is not None:
            self.worker.request_stop()
            self._say("Stopping after the current run…")

    def _poll(self) -> None:
        w = self.worker
        if w is None:
            self._timer.stop()
            return
        item = w.latest()
        if self._volunteer_notes and not self.volunteer_label.text():
            self.volunteer_label.setText(self._volunteer_notes[-1])
        if isinstance(item, ExperimentProgress):
            self.progress.setValue(int(100 * item.n_done / max(item.n_total, 1)))
            self._say(f"{item.n_done}/{item.n_total}: {item.message}")
        elif isinstance(item, VolunteerProgress):
            self._say(
                f"No human sessions: recording demo volunteer {item.subject_id} "
                f"({item.subject_index + 1}/{item.n_subjects})…"
            )
        if w.isFinished():
            self._timer.stop()
            self.run_button.setEnabled(True)
            self.stop_button.setEnabled(False)
            if w.error:
                self._say(f"The experiment stopped: {w.error}")
            elif isinstance(item, ExperimentResult):
                self.show_result(item)
            elif isinstance(item, NotSaved):
                self.show_result(item.result, saved=False)
                self._say(
                    f"{item.result.name} finished, but its files could not be written to "
                    f"{item.out_dir}: {item.reason}. The results are shown here; free some "
                    "space or choose another output folder, then run it again to save them."
                )
            else:
                self._say("Stopped before the end; nothing was written.")
            if not isinstance(item, ExperimentResult) and self.out_dir is not None:
                with contextlib.suppress(OSError):  # only if nothing was written into it
                    self.out_dir.rmdir()

    def show_result(self, result: ExperimentResult, *, saved: bool = True) -> None:
        """Show a finished experiment (GUI thread): table, checks, figures (also saved as PNG)."""
        self.result = result
        self.progress.setValue(100)
        self.summary.setRowCount(len(result.summary))
        for row, (group, metric, s) in enumerate(result.summary):
            cells = (
                group, metric, str(s.n), f"{s.mean:.3g}", f"{s.sd:.3g}", f"{s.median:.3g}",
                f"{s.q1:.3g}–{s.q3:.3g}", str(s.n_missing),
            )  # fmt: skip
            for col, text in enumerate(cells):
                self.summary.setItem(row, col, QTableWidgetItem(text.replace("nan", "–")))
        self.checks.setMarkdown(markdown(result).split("## The paper's results", 1)[-1]
                                .replace(", checked in our simulator", "## The paper's results, "
                                         "checked in our simulator", 1))  # fmt: skip
        while self.figures.count():
            widget = self.figures.widget(0)
            self.figures.removeTab(0)
            widget.deleteLater()
        for spec in result.figures:
            self.figures.addTab(figure_page(spec), figure_tab_title(spec.name))
            self.figures.setTabToolTip(self.figures.count() - 1, spec.title)
        if saved and self.out_dir is not None:
            self.figure_paths = [render_figure(s, self.out_dir / f"{s.name}.png")
                                 for s in result.figures]  # fmt: skip
        elapsed = time.monotonic() - self._t0 if self._t0 else 0.0
        self._say(f"{result.name} done in {elapsed:.1f} s; files in {self.out_dir}.")

    def shutdown(self) -> None:
        if self.worker is not None:
            self.worker.request_stop()
            self.worker.wait(30000)
        self._timer.stop()


def figure_page(spec: FigureSpec) -> QWidget:
    """A figure for its tab: a groups figure keeps the width at which its tick labels stay
    apart, and scrolls sideways in a narrower window (they overlapped)."""
    plot = figure_widget(spec)
    if spec.kind != "groups":
        return plot
    plot.setMinimumWidth(groups_min_width(spec))
    area = QScrollArea()
    area.setFrameShape(QFrame.Shape.NoFrame)
    area.setWidgetResizable(True)
    area.setWidget(plot)
    area.setObjectName(f"figure:{spec.name}")
    return area


def figure_tab_title(name: str) -> str:
    """A figure's file name as words for its tab ("unreliability_outcomes" -> "Unreliability
    outcomes")."""
    words = name.replace("_", " ").replace("-", " ").strip()
    return words[:1].upper() + words[1:]


def screenshot_states(tab: ExperimentsTab) -> Iterator[str]:
    """Run small experiments and yield a stem for each finished state."""
    import tempfile

    from PySide6.QtWidgets import QApplication

    out = Path(tempfile.mkdtemp(prefix="robota-experiments-"))
    for name, runs in (("unreliability", 2), ("adaptation", 4)):
        tab.name_combo.setCurrentText(name)
        tab.runs_spin.setValue(runs)
        tab.start(name, ExperimentConfig(runs=runs), out / name)
        deadline = time.monotonic() + 120
        while tab.worker is not None and not tab.worker.isFinished():
            QApplication.processEvents()
            if time.monotonic() > deadline:
                break
            time.sleep(0.01)
        tab._poll()
        yield f"experiments_tab_{name}"
