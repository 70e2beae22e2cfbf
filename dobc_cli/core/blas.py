"""OpenBLAS threads: one per process for dobc's tiny matrices.

A flight, a design, the advisor's linearisations all do thousands of operations on matrices of
at most a few dozen rows. A threaded OpenBLAS (numpy's and scipy's builds each start one thread
per core) gains nothing there and loses much: its LAPACK factorisations hand even a 19 x 19
matrix to its threads, so ``scipy.linalg.expm`` of the advisor's tilted plant took 0.29 ms
with two threads on the 2-core machine and 0.10 ms with one -- 15 ms with two on a loaded
machine, where the second thread waits for a core. :func:`single_threaded_blas` runs a block
with one thread per OpenBLAS and restores the counts; :func:`limit_blas_once` sets it for good
(a pool worker). Both leave OpenBLAS alone where the user asked for more threads
(``OPENBLAS_NUM_THREADS``, else ``GOTO_NUM_THREADS``, else ``OMP_NUM_THREADS``: OpenBLAS's own
order), as the command line's default does (:mod:`dobc_cli.cli.common`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

_BLAS_NAMES = ("openblas", "scipy_openblas")


_BLAS_SUFFIXES = ("", "64_")


_BLAS_LIMITED = False

#: The environment variables OpenBLAS reads its thread count from, first set (> 0) first.
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def user_blas_threads() -> int | None:
    """The OpenBLAS thread count the user set in the environment (:data:`THREAD_VARS`, the
    first positive one, as OpenBLAS reads it: ``OMP_NUM_THREADS=4,2`` is 4), or None."""
    for var in THREAD_VARS:
        head = os.environ.get(var, "").split(",")[0].strip()
        if head.isdigit() and int(head) > 0:
            return int(head)
    return None


def _leave_alone() -> bool:
    """The user asked for more than one thread: dobc does not override it."""
    n = user_blas_threads()
    return n is not None and n > 1


def set_blas_threads(n: int) -> list[tuple[Callable[[int], Any], int]]:
    """Set the thread count of every OpenBLAS loaded in this process (numpy's and scipy's).

    A flight does thousands of tiny matrix operations; a threaded BLAS in each of several worker
    processes only spins on the cores the other workers need (measured: 4-8 ms per point instead
    of 0.8 ms with 2 workers on 2 cores). Linux only (libraries found in ``/proc/self/maps``);
    elsewhere nothing is done.

    Parameters
    ----------
    n : int
        Threads per OpenBLAS [-].

    Returns
    -------
    list of (setter, previous count)
        To restore the previous counts.
    """
    import ctypes

    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            libs = sorted({ln.split()[-1] for ln in f if "openblas" in ln.lower() and ".so" in ln})
    except OSError:
        return []
    out = []
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _BLAS_NAMES:
            for suffix in _BLAS_SUFFIXES:
                setter = getattr(lib, f"{name}_set_num_threads{suffix}", None)
                getter = getattr(lib, f"{name}_get_num_threads{suffix}", None)
                if setter is None or getter is None:
                    continue
                getter.restype = ctypes.c_int
                setter.argtypes = [ctypes.c_int]
                out.append((setter, int(getter())))
                setter(n)
                break
            else:
                continue
            break
    return out


def limit_blas_once() -> None:
    """Single-threaded BLAS in this (worker) process, once (unless the user asked for more)."""
    global _BLAS_LIMITED
    if not _BLAS_LIMITED and not _leave_alone():
        import scipy.linalg  # noqa: F401 - load scipy's OpenBLAS before limiting it

        set_blas_threads(1)
        _BLAS_LIMITED = True


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with one thread per OpenBLAS (numpy's and scipy's, loaded first), then
    restore the previous counts (nothing changes where none is found, or where the user asked
    for more threads: :func:`user_blas_threads`)."""
    if _leave_alone():
        yield
        return
    import scipy.linalg  # noqa: F401 - load scipy's OpenBLAS too, so that both are limited

    prev = set_blas_threads(1)
    try:
        yield
    finally:
        for setter, n in prev:
            setter(n)
