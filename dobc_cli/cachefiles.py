"""dobc's cache directory and the atomic, best-effort writing of one cache entry.

Every on-disk cache of dobc (the designs, the advisor's findings, the compiled core) lives
under :func:`cache_home` ``/ "dobc"``: ``$XDG_CACHE_HOME``, else ``~/.cache``. A cache only
saves time, so :func:`write_entry` never fails a run: an entry is written to a temporary file
beside it and moved into place (a reader sees the old entry or the new one, never half of
one); a disk that refuses (read-only, full) leaves no entry and no temporary file. Only the
standard library: the compiled core imports this.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def cache_home() -> Path:
    """``$XDG_CACHE_HOME`` (when set and not empty), else ``~/.cache``."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")


def write_entry(path: Path, write: Callable[[Path], object], *, suffix: str = ".tmp",
                errors: tuple[type[BaseException], ...] = (OSError,)) -> bool:
    """Write one cache entry at ``path`` atomically; False (and nothing left) on ``errors``.

    ``write(tmp)`` writes the whole entry to ``tmp`` (``.<stem>.<pid><suffix>`` beside
    ``path``, in a directory created on demand); it is then renamed onto ``path``. Any of
    ``errors`` (by default an OSError: a read-only or full disk) is swallowed and the temporary
    file removed: the caller only loses the time the entry would have saved.
    """
    tmp = path.with_name(f".{path.stem}.{os.getpid()}{suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, path)
    except errors:
        try:
            tmp.unlink()
        except OSError:
            pass
        return False
    return True
