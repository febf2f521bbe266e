"""`map_cells`, the one executor of every experiment: a stop ends the map, and with processes
the cells not yet started are cancelled rather than run to the end."""

from __future__ import annotations

import time
from pathlib import Path

from robota_gui.experiments.sweep_executor import map_cells


def _square(x: int) -> int:
    return x * x


def _mark(cell: tuple[Path, int]) -> int:
    folder, i = cell
    (folder / f"{i:05d}").touch()
    time.sleep(0.01)  # the cell's work: 2000 of them are 10 s on 2 workers
    return i


def test_a_stop_ends_the_map_after_the_cell_in_hand():
    seen: list[int] = []
    for r in map_cells(_square, range(10), workers=1, stop=lambda: len(seen) >= 3):
        seen.append(r)
    assert seen == [0, 1, 4]


def test_with_processes_a_stop_cancels_the_cells_not_started(tmp_path):
    cells = [(tmp_path, i) for i in range(2000)]
    seen: list[int] = []
    for r in map_cells(_mark, cells, workers=2, stop=lambda: len(seen) >= 2):
        seen.append(r)
    assert seen == [0, 1]  # in cell order
    n_run = len(list(tmp_path.iterdir()))
    assert n_run < 1000, n_run  # without the cancel, all 2000 would have run
