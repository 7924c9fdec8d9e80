"""Atomic writes: an error in the middle leaves the old file whole and no temporary file."""

import os

import pytest

from service import files
from service.files import write_atomically


def test_a_write_replaces_the_file_whole(tmp_path):
    path = tmp_path / "identified.toml"
    path.write_text("old")
    write_atomically(str(path), "new\n")
    assert path.read_text() == "new\n"
    assert sorted(os.listdir(tmp_path)) == ["identified.toml"]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "identified.toml"
    path.write_text("old")

    def full_disk(*_):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "replace", full_disk)
    with pytest.raises(OSError):
        write_atomically(str(path), "new\n")
    assert path.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["identified.toml"]
