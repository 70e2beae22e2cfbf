"""Where a result came from: package versions, the git commit, the host, the metric window.

Stored as root attributes of ``result.h5`` (and in ``metrics.json``) so a figure can be traced
to the software that made it. Gathering them imports nothing heavy: versions come from the
installed distributions' metadata.
"""

from __future__ import annotations

import platform
import socket
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path

#: Distributions whose versions are recorded (``<name>_version`` attributes).
PACKAGES = ("numpy", "scipy", "control", "numba", "h5py")


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


@lru_cache(maxsize=1)
def git_commit() -> str:
    """``git describe --always --dirty --abbrev=40`` of the checkout holding the package (the
    commit hash, ``-dirty`` with uncommitted changes), or ``""`` when it is not in a git
    work tree or git is unavailable."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty",
                              "--abbrev=40"], capture_output=True, text=True, timeout=5,
                             check=False)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def provenance(*, tail_start: float, convergence_band: float) -> dict[str, str | float]:
    """Root attributes of a result file.

    Parameters
    ----------
    tail_start : float
        Start of the tail window the metrics used [s].
    convergence_band : float
        The convergence band the metrics used [m].

    Returns
    -------
    dict
        ``python_version``, ``<package>_version`` for :data:`PACKAGES`, ``git_commit`` (may be
        empty), ``host``, ``tail_start``, ``convergence_band``.
    """
    out: dict[str, str | float] = {"python_version": platform.python_version()}
    for p in PACKAGES:
        out[f"{p}_version"] = _version(p)
    out["git_commit"] = git_commit()
    out["host"] = socket.gethostname()
    out["tail_start"] = float(tail_start)
    out["convergence_band"] = float(convergence_band)
    return out
