"""``dobc warmup``: compile the simulation kernels ahead (CI, a cluster image, a Dask worker)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import app


@app.command()
def warmup(
    clear: Annotated[bool, typer.Option(
        "--clear", help="Delete the compiled kernels of every source version from the cache "
        "first (then compile this version's).")] = False,
    where: Annotated[bool, typer.Option(
        "--where", help="Print the cache directory and exit.")] = False,
) -> None:
    """Compile every simulation kernel into the cache, so later runs start at once.

    The kernels are cached in $NUMBA_CACHE_DIR (default ~/.cache/dobc/numba), in a directory
    per version of their source (docs/compile.md). The package's Python modules are
    byte-compiled too (__pycache__ beside them), which the interpreter does not do itself where
    PYTHONDONTWRITEBYTECODE is set, as in many container images. Run it once after an
    install, in a CI job before the tests, or when building a cluster image (point
    NUMBA_CACHE_DIR at a directory the workers share)."""
    import time

    from ..core import compiled

    if where:
        typer.echo(str(compiled.cache_dir()))
        return
    if clear:
        import shutil

        root = compiled.cache_root()
        for d in sorted(root.glob("dobc-core-*")):
            shutil.rmtree(d, ignore_errors=True)
    from ..core.warm import compile_all

    t = time.perf_counter()
    done = compile_all()
    if byte_compile():
        done.append("bytecode")
    typer.echo(f"kernels ready in {compiled.cache_dir()} ({', '.join(done)}; "
               f"{time.perf_counter() - t:.1f} s)")


def byte_compile(root: Path | None = None) -> bool:
    """Byte-compile the package's modules (or those under ``root``) into their
    ``__pycache__`` (``compileall``), so that a process imports them without compiling their
    source: 0.2 s of each ``dobc`` process's start where ``PYTHONDONTWRITEBYTECODE`` is set
    (the interpreter then writes no bytecode itself). Returns False where that cannot be
    written (a read-only install): nothing lost, the modules are compiled at import as
    before."""
    import compileall
    import contextlib
    import io

    root = root or Path(__file__).resolve().parents[1]
    # compileall reports an unwritable directory on stdout; the result says it all.
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            return bool(compileall.compile_dir(str(root), quiet=2))
        except OSError:
            return False
