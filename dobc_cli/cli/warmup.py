"""``dobc warmup``: compile the simulation kernels ahead (CI, a cluster image, a Dask worker)."""

from __future__ import annotations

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
    per version of their source (docs/compile.md). Run it once after an install, in a CI job
    before the tests, or when building a cluster image (point NUMBA_CACHE_DIR at a directory
    the workers share)."""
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
    typer.echo(f"kernels ready in {compiled.cache_dir()} ({', '.join(done)}; "
               f"{time.perf_counter() - t:.1f} s)")
