"""Per-user folders through platformdirs (issue 27), with HOME and XDG_* pointed into tmp_path:
the places the hand-made code used are kept where they were the same, and files an older
version kept elsewhere are copied over once, never over a newer file."""

from __future__ import annotations

import os
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from robota_gui import user_dirs
from robota_gui.inputs.mapping import (
    MappingProfile,
    ProfileStore,
    default_profile,
    default_profile_dir,
    legacy_profile_dir,
)
from robota_gui.user_dirs import default_output_dir, migrate_once

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the XDG folders are Linux's"
)


@pytest.fixture
def home(monkeypatch, tmp_path) -> Path:
    monkeypatch.setenv("HOME", str(tmp_path))
    for name in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_STATE_HOME"):
        monkeypatch.delenv(name, raising=False)
    return tmp_path


def _profile() -> MappingProfile:
    return default_profile("03000000c82d00000000000000000000", "Test pad")


def test_profiles_stay_in_the_xdg_config_folder(home, monkeypatch):
    assert default_profile_dir() == home / ".config" / "robota-gui" / "joysticks"
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home / "cfg"))
    # The hand-made scheme and platformdirs agree on Linux: nothing to copy.
    folder = home / "cfg" / "robota-gui" / "joysticks"
    assert default_profile_dir() == legacy_profile_dir() == folder
    assert not (home / "cfg").exists()  # asking creates nothing


def test_profiles_saved_in_the_old_place_are_copied_once(home, monkeypatch):
    # macOS: the old code used ~/.config, platformdirs ~/Library/Application Support.
    new_config = home / "Library" / "Application Support" / "robota-gui"
    monkeypatch.setattr(user_dirs.platformdirs, "user_config_dir", lambda *a, **k: str(new_config))
    old = ProfileStore(legacy_profile_dir())
    saved = old.save(_profile())
    folder = default_profile_dir()
    assert folder == new_config / "joysticks"
    assert ProfileStore(folder).load(_profile().guid) == old.load(_profile().guid)
    assert saved.exists()  # copied: an older version still finds its own
    # Once only: a profile changed in the new place is never overwritten by the old one.
    newer = ProfileStore(folder)
    newer.save(replace(_profile(), deadzone=0.3))
    assert default_profile_dir() == folder
    assert newer.load(_profile().guid).deadzone == 0.3
    assert not [p for p in folder.parent.iterdir() if ".migrating-" in p.name]


def test_the_window_settings_are_copied_from_qt_s_folder_once(home, monkeypatch):
    pytest.importorskip("PySide6")
    from robota_gui.gui.settings_store import (
        SettingsStore,
        default_settings_path,
        legacy_settings_path,
    )

    monkeypatch.setenv("XDG_CONFIG_HOME", str(home / "cfg"))
    old_path = legacy_settings_path()
    assert old_path == home / "cfg" / "RobotaLab" / "robota-workbench.ini"
    old = SettingsStore(old_path)
    old.last_port = "/dev/ttyACM7"
    old.operator = "Ada"
    old.sync()
    path = default_settings_path()
    assert path == home / "cfg" / "robota-gui" / "robota-workbench.ini"
    store = SettingsStore(path)
    assert (store.last_port, store.operator) == ("/dev/ttyACM7", "Ada")
    store.operator = "Grace"
    store.sync()
    assert default_settings_path() == path
    assert SettingsStore(path).operator == "Grace"  # the old file never comes back over it


def test_no_old_file_means_nothing_is_made(home):
    assert not migrate_once(home / "nothing-here", home / "new" / "file")
    assert not (home / "new").exists()


def test_a_failed_copy_leaves_nothing_half_done(home, monkeypatch):
    old = home / "old"
    old.mkdir()
    (old / "a.json").write_text("{}")
    blocker = home / "blocked"
    blocker.write_text("a file where the folder's parent should be")
    assert not migrate_once(old, blocker / "new")
    assert blocker.is_file() and sorted(os.listdir(home)) == ["blocked", "old"]


def test_outputs_default_to_the_users_data_folder(home, monkeypatch):
    assert default_output_dir("exports") == home / ".local" / "share" / "robota-gui" / "exports"
    monkeypatch.setenv("XDG_DATA_HOME", str(home / "data"))
    (home / "data").mkdir()
    for kind in ("exports", "experiments", "results"):
        assert default_output_dir(kind) == home / "data" / "robota-gui" / kind
    monkeypatch.chdir(home / "data")
    assert default_output_dir("results").parent != Path.cwd()  # never the current folder
    with pytest.raises(ValueError):
        default_output_dir("elsewhere")


def test_a_copy_another_process_finished_first_is_kept(home, monkeypatch, caplog):
    old = home / "old"
    old.mkdir()
    (old / "a.json").write_text("{}")
    new = home / "cfg" / "joysticks"
    real_replace = os.replace

    def the_core_was_first(src, dst):
        (home / "cfg" / "joysticks").mkdir(parents=True)  # the control core's copy
        (home / "cfg" / "joysticks" / "a.json").write_text('{"core": 1}')
        real_replace(src, dst)  # a folder onto a full one: refused

    monkeypatch.setattr(user_dirs.os, "replace", the_core_was_first)
    with caplog.at_level("WARNING", logger="robota_gui.user_dirs"):
        assert not migrate_once(old, new)
    assert (new / "a.json").read_text() == '{"core": 1}'
    assert caplog.records == []  # nothing went wrong: said nothing
    assert sorted(os.listdir(new.parent)) == ["joysticks"]  # the part copy is gone
