"""The exclusive lock of a sweep directory (``sweep.lock``), and its release in forked workers.

One mechanism for every command that writes a directory: :class:`dobc_cli.dirlock.DirectoryLock`
(``dobc run`` takes it beside its target, ``dobc sweep`` here, and a tuning study may too).
"""

from __future__ import annotations

from pathlib import Path

from ..dirlock import DirectoryLock, forget_inherited_locks

LOCK_NAME = "sweep.lock"


def close_inherited_locks() -> None:
    """In a forked worker: close the copies of the parent's lock descriptors (the lock stays
    with the parent's own descriptor)."""
    forget_inherited_locks()


class SweepLock(DirectoryLock):
    """An exclusive lock on a sweep directory (``sweep.lock``, ``flock``), holding the pid of
    the sweep that holds it.

    A second sweep on the directory is refused at once, having written nothing: it only opens
    the existing lock file. The kernel drops the lock with the process (and with its workers,
    which close their inherited copies), so a SIGKILLed sweep leaves no stale lock. A sweep
    refused before it wrote anything removes the lock file it created
    (``release(remove=True)``); otherwise the file stays.
    """

    def __init__(self, directory: Path) -> None:
        super().__init__(Path(directory) / LOCK_NAME, what="dobc sweep", where=directory)
