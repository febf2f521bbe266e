"""The words on screen are an operator's: the paper's terms (figure and section numbers,
"Measure 1", "told") live in tooltips, not in labels, tab titles or choices."""

from __future__ import annotations

import re

from PySide6.QtWidgets import QComboBox, QGroupBox, QLabel, QPushButton, QTabWidget
from test_main_window import _services

from robota_gui.experiments.runs_summary import FigureSpec
from robota_gui.gui.experiments_tab import figure_tab_title
from robota_gui.gui.main_window import MainWindow
from robota_gui.gui.trial_strip import TrialStrip

JARGON = re.compile(r"\bFig\.? ?\d|\b[Ss]ection [IVX]+\b|\bMeasure \d|\btold\b|\bTable I\b")


def _texts_on_screen(window: MainWindow) -> list[str]:
    texts: list[str] = []
    for label in window.findChildren(QLabel):
        texts.append(label.text())
    for box in window.findChildren(QGroupBox):
        texts.append(box.title())
    for button in window.findChildren(QPushButton):
        texts.append(button.text())
    for combo in window.findChildren(QComboBox):
        texts.extend(combo.itemText(i) for i in range(combo.count()))
    for tabs in window.findChildren(QTabWidget):
        texts.extend(tabs.tabText(i) for i in range(tabs.count()))
    for strip in window.findChildren(TrialStrip):
        texts.append(strip.title)
    return texts


def test_no_paper_jargon_in_the_window_words(qtbot, tmp_path):
    services = _services(tmp_path)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    found = [t for t in _texts_on_screen(window) if JARGON.search(t)]
    assert found == []
    window.shutdown()
    services.close()


def test_figure_tabs_are_titled_in_words():
    spec = FigureSpec(name="unreliability_outcomes", title="Fig 3", kind="outcomes")
    assert figure_tab_title(spec.name) == "Unreliability outcomes"
