"""The wheel carries what an installed app needs: the shipped default config, one version."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import robota_gui

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    import setuptools

    major, minor = (int(p) for p in setuptools.__version__.split(".")[:2])
    if (major, minor) < (70, 1):  # the test extras require it; an older one has no bdist_wheel
        pytest.skip(f"setuptools {setuptools.__version__} cannot build a wheel offline")
    # Built from a copy, so the build leaves nothing (build/, *.egg-info) in the checkout.
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / name, src / name)
    shutil.copytree(REPO / "robota_gui", src / "robota_gui",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    shutil.copytree(REPO / "firmware", src / "firmware", ignore=shutil.ignore_patterns("build*"))
    out = tmp_path_factory.mktemp("wheel")
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(out), str(src)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    (path,) = out.glob("robota_gui-*.whl")
    return path


def test_the_wheel_ships_the_default_config_and_one_version(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        assert "robota_gui/default_config.toml" in names
        shipped = zf.read("robota_gui/default_config.toml").decode("utf-8")
        (metadata,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        version_line = next(
            line for line in zf.read(metadata).decode().splitlines() if line.startswith("Version:")
        )
    assert shipped == (REPO / "robota_gui" / "default_config.toml").read_text(encoding="utf-8")
    assert version_line == f"Version: {robota_gui.__version__}"
    assert wheel.name.startswith(f"robota_gui-{robota_gui.__version__}-")


def test_the_wheel_ships_the_icon_and_the_desktop_entry_names_real_things(wheel):
    import configparser
    import tomllib

    from robota_gui.app import ICON_NAME

    with zipfile.ZipFile(wheel) as zf:
        assert f"robota_gui/icons/{ICON_NAME}" in zf.namelist()
        (entry_points,) = [n for n in zf.namelist() if n.endswith(".dist-info/entry_points.txt")]
        points = zf.read(entry_points).decode()
    assert "[gui_scripts]\nrobota-workbench = robota_gui.cli:main" in points
    desktop = configparser.ConfigParser(interpolation=None)
    desktop.read(REPO / "resources" / "linux" / "robota-workbench.desktop", encoding="utf-8")
    entry = desktop["Desktop Entry"]
    assert entry["Type"] == "Application" and entry["Terminal"] == "false"
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert entry["Exec"].split()[0] in project["gui-scripts"]
    assert f"{entry['Icon']}.svg" == ICON_NAME


def test_the_wheel_carries_the_firmware_sources_and_the_license(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        (metadata,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        meta = zf.read(metadata).decode()
    shared = f"robota_gui-{robota_gui.__version__}.data/data/share/robota_gui/firmware/"
    tracked = subprocess.run(
        ["git", "-C", str(REPO), "ls-files", "firmware"], capture_output=True, text=True
    ).stdout.split()
    sources = [p for p in tracked if p.endswith((".c", ".h", ".cpp", "Makefile"))]
    assert sources, "no firmware sources tracked"
    for path in sources:  # every source make needs, tests included: none left behind
        assert shared + path.removeprefix("firmware/") in names, path
    assert not any("/build" in n for n in names), "a firmware build folder went into the wheel"
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert "License-Expression: MIT" in meta
