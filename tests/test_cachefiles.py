"""The cache directory and the atomic, best-effort cache writer every dobc cache uses."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from dobc_cli.cachefiles import cache_home, write_entry


def test_cache_home_is_xdg_else_dot_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_home() == tmp_path
    monkeypatch.setenv("XDG_CACHE_HOME", "")  # empty means unset (XDG base directory spec)
    assert cache_home() == Path.home() / ".cache"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_home() == Path.home() / ".cache"


def test_write_entry_moves_a_whole_file_into_place(tmp_path):
    path = tmp_path / "a" / "b" / "entry.bin"
    seen = []

    def write(tmp: Path) -> None:
        seen.append(tmp)
        assert not path.exists()  # written beside, not in place
        tmp.write_bytes(b"payload")

    assert write_entry(path, write) is True
    assert path.read_bytes() == b"payload"
    assert seen == [path.with_name(f".entry.{os.getpid()}.tmp")]
    assert sorted(p.name for p in path.parent.iterdir()) == ["entry.bin"]


def test_write_entry_ignores_a_refusing_disk_and_leaves_nothing(tmp_path):
    path = tmp_path / "entry.bin"
    path.write_bytes(b"old")

    def write(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError(28, "No space left on device")

    assert write_entry(path, write) is False
    assert path.read_bytes() == b"old"  # the old entry stands
    assert [p.name for p in tmp_path.iterdir()] == ["entry.bin"]  # no temporary file


def test_write_entry_swallows_only_the_errors_named(tmp_path):
    def write(tmp: Path) -> None:
        raise TypeError("cannot pickle")

    assert write_entry(tmp_path / "e", write, errors=(OSError, TypeError)) is False
    with pytest.raises(TypeError, match="cannot pickle"):  # not a disk refusing
        write_entry(tmp_path / "e", write)
