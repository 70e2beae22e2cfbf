"""``dobc warmup``: the cache directory it reports and the package's bytecode it writes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from typer.testing import CliRunner

import dobc_cli
from dobc_cli.cli import app
from dobc_cli.cli.warmup import byte_compile
from dobc_cli.core.compiled import cache_dir

PACKAGE = Path(dobc_cli.__file__).resolve().parent


def test_where_prints_the_cache_directory_of_this_source():
    res = CliRunner().invoke(app, ["warmup", "--where"])
    assert res.exit_code == 0
    assert res.stdout.strip() == str(cache_dir())


def test_byte_compile_writes_current_bytecode_for_every_module(tmp_path):
    import shutil

    pkg = tmp_path / "dobc_cli"
    shutil.copytree(PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    assert byte_compile(pkg)
    modules = sorted(pkg.rglob("*.py"))
    assert len(modules) > 40
    magic = importlib.util.MAGIC_NUMBER
    for py in modules:
        pyc = Path(importlib.util.cache_from_source(str(py)))
        assert pyc.is_file(), py
        head = pyc.read_bytes()[:16]
        assert head[:4] == magic, py
        # Timestamp-checked bytecode: the source's mtime and size, so an edit invalidates it.
        st = py.stat()
        assert int.from_bytes(head[8:12], "little") == int(st.st_mtime) & 0xFFFFFFFF, py
        assert int.from_bytes(head[12:16], "little") == st.st_size & 0xFFFFFFFF, py


def test_byte_compile_where_nothing_can_be_written_says_so(monkeypatch):
    import compileall

    def unwritable(*args: object, **kwargs: object) -> bool:
        print("Can't list", args[0])  # what compileall prints; not ours to show
        return False

    monkeypatch.setattr(compileall, "compile_dir", unwritable)
    assert byte_compile() is False

    def denied(*args: object, **kwargs: object) -> bool:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(compileall, "compile_dir", denied)
    assert byte_compile() is False
