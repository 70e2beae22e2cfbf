"""The advisor's findings kept on disk, as the design is: a repeated run does not redo them.

The advisor is a few hundred small factorisations (the tilt search alone 75 matrix
exponentials): ~0.3 s of every ``dobc run``, the same for every run of a scenario. Its findings
are a function of the scenario, the design and the code, so they are stored under a key that
hashes all three: the whole validated scenario (``model_dump_json``), every array and value of
the design, the source of every module of the package and the versions of Python, numpy, scipy
and python-control -- a stale entry cannot be hit. Entries are pickles of the findings' fields
(floats, infinities and arrays round-trip exactly), in ``$XDG_CACHE_HOME/dobc/advice``
(default ``~/.cache/dobc/advice``); ``DOBC_DESIGN_CACHE=0`` turns this cache off with the
design's. A damaged entry is removed and the findings computed again (never fatal); a
read-only cache directory only costs the time.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pickle
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..cachefiles import cache_home, write_entry
from .finding import Finding

#: Bump when the entry layout changes.
_FORMAT = b"dobc-advice-1"


@lru_cache(maxsize=1)
def _code_digest() -> bytes:
    """Hash of every module of the package and of the numeric libraries' versions."""
    from importlib.metadata import version

    h = hashlib.sha256(_FORMAT)
    root = Path(__file__).resolve().parents[1]
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    h.update(repr(sys.version_info[:3]).encode())
    for pkg in ("numpy", "scipy", "control"):
        h.update(f"{pkg} {version(pkg)}".encode())
    return h.digest()


def _feed(h: object, v: object) -> None:
    """Hash a design's value: arrays by dtype, shape and bytes; dataclasses field by field."""
    if isinstance(v, np.ndarray):
        h.update(f"a{v.dtype.str}{v.shape}".encode())
        h.update(np.ascontiguousarray(v).tobytes())
    elif dataclasses.is_dataclass(v) and not isinstance(v, type):
        h.update(f"d{type(v).__qualname__}".encode())
        for f in dataclasses.fields(v):
            h.update(f.name.encode())
            _feed(h, getattr(v, f.name))
    elif isinstance(v, (tuple, list)):
        h.update(f"l{len(v)}".encode())
        for x in v:
            _feed(h, x)
    else:
        h.update(f"v{type(v).__name__}:{v!r}".encode())


def advice_file(scenario: object, design: object) -> Path | None:
    """Where the findings of ``(scenario, design)`` are kept, or None when the cache is off."""
    if os.environ.get("DOBC_DESIGN_CACHE", "1") == "0":
        return None
    try:
        h = hashlib.sha256(_code_digest())
    except Exception:  # noqa: BLE001 - e.g. a package without metadata: no cache
        return None
    h.update(scenario.model_dump_json().encode())
    _feed(h, design)
    return cache_home() / "dobc" / "advice" / f"{h.hexdigest()[:32]}.pkl"


def load(path: Path) -> tuple[Finding, ...] | None:
    """The findings kept at ``path``; None when absent or damaged (then removed)."""
    try:
        with open(path, "rb") as f:
            head, rows = pickle.load(f)
        if head != _FORMAT:
            raise ValueError("another format")
        return tuple(Finding(code, severity, message, predicted)
                     for code, severity, message, predicted in rows)
    except FileNotFoundError:
        return None
    except Exception:  # noqa: BLE001 - any damage: truncated, garbled, another layout
        try:
            path.unlink()
        except OSError:
            pass
        return None


def store(path: Path, findings: tuple[Finding, ...]) -> None:
    """Keep ``findings`` at ``path`` (atomically; nothing when the directory is read-only)."""
    rows = [(f.code, f.severity, f.message, dict(f.predicted)) for f in findings]

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            pickle.dump((_FORMAT, rows), f, protocol=pickle.HIGHEST_PROTOCOL)

    write_entry(path, write, errors=(OSError, pickle.PicklingError, TypeError))
