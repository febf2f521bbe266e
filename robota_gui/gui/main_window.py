"""The main window: device bar, STOP, and the Human session / Robot learns / Data tabs."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QMainWindow, QTabWidget

from robota_gui.app import AppServices


class MainWindow(QMainWindow):
    def __init__(self, services: AppServices) -> None:
        super().__init__()
        self.services = services
        self.setWindowTitle("Robota Workbench")
        self.resize(1280, 800)
        self.tabs = QTabWidget()
        for title in ("Human session", "Robot learns", "Data", "Experiments"):
            label = QLabel(f"{title}: coming soon")
            label.setAlignment(Qt.AlignmentFlag.AlignCenter)
            self.tabs.addTab(label, title)
        self.setCentralWidget(self.tabs)
        self.statusBar().showMessage("Ready")
