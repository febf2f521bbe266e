"""remove_tree is shutil.rmtree started from the parent's descriptor (issue 27), and keeps
what the hand-made walk did (issue 29): links inside go, their targets are never touched; a
link or a file in place of the folder goes alone."""

from __future__ import annotations

import hashlib
import os
import shutil

import pytest

from robota_gui.storage.session_folder import remove_tree

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX links")


def _digest(folder) -> str:
    h = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        h.update(str(path.relative_to(folder)).encode())
        if path.is_file():
            h.update(path.read_bytes())
    return h.hexdigest()


@pytest.fixture
def outside(tmp_path):
    folder = tmp_path / "outside"
    (folder / "deep").mkdir(parents=True)
    (folder / "secret.npz").write_bytes(b"keep me")
    (folder / "deep" / "more.txt").write_text("and me")
    return folder


def test_a_tree_with_links_inside_goes_and_their_targets_stay(tmp_path, outside):
    assert shutil.rmtree.avoids_symlink_attacks  # the fd-based walk, on this platform
    before = _digest(outside)
    tree = tmp_path / "session"
    (tree / "samples" / "nested").mkdir(parents=True)
    (tree / "trials.jsonl").write_text("[1]\n")
    (tree / "samples" / "nested" / "a.npz").write_bytes(b"x")
    (tree / "samples" / "to-folder").symlink_to(outside, target_is_directory=True)
    (tree / "to-file").symlink_to(outside / "secret.npz")
    (tree / "dangling").symlink_to(tmp_path / "nowhere")
    remove_tree(tree)
    assert not os.path.lexists(tree)
    assert _digest(outside) == before


@pytest.mark.parametrize("kind", ["link to a folder", "link to a file", "file"])
def test_an_entry_in_place_of_the_folder_goes_alone(tmp_path, outside, kind):
    before = _digest(outside)
    entry = tmp_path / "session"
    if kind == "link to a folder":
        entry.symlink_to(outside, target_is_directory=True)
    elif kind == "link to a file":
        entry.symlink_to(outside / "secret.npz")
    else:
        entry.write_text("not a folder")
    remove_tree(entry)
    assert not os.path.lexists(entry)
    assert _digest(outside) == before


def test_a_missing_folder_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        remove_tree(tmp_path / "gone")
