"""Healing numba's on-disk cache: a damaged entry is removed (and recompiled), never fatal.

numba (0.68) unpickles a cache index without catching its errors: an empty or garbled
``*.nbi`` beside a module (a disk that filled up, a killed process, a copy gone wrong) makes
every later import of the kernels fail with EOFError or UnpicklingError until the user finds
and deletes it. :func:`heal` reads every index of dobc's modules as numba would (version, then
the pickled overloads) and removes an unreadable index and its data files, and empty data
files, before numba sees them; numba then compiles those functions once more and rewrites the
cache (a one-line note on stderr). Called once per process when :mod:`dobc_cli.core` is
imported, before any kernel is dispatched (it scans every module's cache: the compiled core's
``dobc-core-<key>`` directory of :mod:`.compiled`, dryden's, disturbance's); a few milliseconds
(the ~0.5 s a profile charges to it is numba's import, which the first index read triggers and
every kernel needs anyway).
"""

from __future__ import annotations

import os
import pickle
import sys
from pathlib import Path

_DONE: list[bool] = []


def _cache_dirs() -> list[Path]:
    root = Path(__file__).resolve().parents[1]  # the whole package: core, dryden, ...
    custom = os.environ.get("NUMBA_CACHE_DIR")
    dirs = [p for p in root.rglob("__pycache__") if p.is_dir()]
    if custom:
        dirs += [p for p in Path(custom).rglob("*") if p.is_dir() and "dobc_cli" in str(p)]
    # The compiled core's own directory (core.compiled: dobc-core-<key>, outside both).
    try:
        from .compiled import cache_dir

        core = cache_dir()
    except Exception:  # noqa: BLE001 - no core cache to heal
        return dirs
    if core.is_dir() and core not in dirs:
        dirs.append(core)
    return dirs


def _readable(index: Path) -> bool:
    try:
        with open(index, "rb") as f:
            pickle.load(f)  # the numba version
            pickle.loads(f.read())  # (source stamp, overloads)
    except FileNotFoundError:
        return True
    except (ImportError, AttributeError):
        # Whole, but naming what this environment lacks (another numba, a Python without
        # it): numba itself misses such an entry and writes its own; nothing to remove.
        return True
    except Exception:  # noqa: BLE001 - any damage: EOFError, UnpicklingError, ValueError ...
        return False
    return True


def heal() -> list[Path]:
    """Remove damaged numba cache files of dobc's modules (once per process); returns them."""
    if _DONE:
        return []
    _DONE.append(True)
    removed: list[Path] = []
    for d in _cache_dirs():
        try:
            indexes = list(d.glob("*.nbi"))
            data = list(d.glob("*.nbc"))
        except OSError:
            continue
        for idx in indexes:
            stem = idx.name[: -len(".nbi")]
            bad = not _readable(idx)
            empty = [c for c in data if c.name.startswith(stem + ".")
                     and _size(c) == 0]
            if bad or empty:
                for f in [idx, *(c for c in data if c.name.startswith(stem + "."))]:
                    try:
                        f.unlink()
                        removed.append(f)
                    except OSError:
                        pass
    if removed:
        sys.stderr.write(f"note: {len(removed)} damaged file(s) of the compiled-kernel cache "
                         "removed; those kernels are compiled again once\n")
    return removed


def _size(p: Path) -> int:
    try:
        return p.stat().st_size
    except OSError:
        return -1
