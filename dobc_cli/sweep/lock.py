"""The exclusive lock of a sweep directory (``sweep.lock``), and its release in forked workers."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import ConfigError

LOCK_NAME = "sweep.lock"
#: Descriptors of the locks this process holds (a forked worker closes its copies, so that a
#: killed sweep's lingering workers do not keep its directory locked).
_HELD: set[int] = set()


def close_inherited_locks() -> None:
    """In a forked worker: close the copies of the parent's lock descriptors (the lock stays
    with the parent's own descriptor)."""
    for fd in list(_HELD):
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD.clear()


class SweepLock:
    """An exclusive lock on a sweep directory (``sweep.lock``, ``flock``), holding the pid of
    the sweep that holds it.

    A second sweep on the directory is refused at once, having written nothing: it only opens
    the existing lock file. The kernel drops the lock with the process (and with its workers,
    which inherit the descriptor and exit within a second of a killed parent), so a SIGKILLed
    sweep leaves no stale lock; the file itself stays (unlinking it would race a newcomer).
    Where ``flock`` is not available, nothing is locked.
    """

    def __init__(self, directory: Path) -> None:
        self.path = Path(directory) / LOCK_NAME
        self._fd: int | None = None

    def acquire(self, *, create: bool) -> None:
        """Take the lock; with ``create`` false only if the lock file exists already.

        Raises
        ------
        ConfigError
            Another process holds the lock (the message names its pid).
        """
        try:
            import fcntl
        except ImportError:  # not POSIX
            return
        if self._fd is not None:
            return
        flags = os.O_RDWR | (os.O_CREAT if create else 0)
        try:
            fd = os.open(self.path, flags, 0o644)
        except FileNotFoundError:
            return
        except OSError as e:
            raise ConfigError(f"{self.path}: cannot open the sweep lock "
                              f"({e.strerror or e})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise ConfigError(f"{self.path.parent}: another dobc sweep (pid {holder}) is running "
                              "in this directory; wait for it to finish, or give --out another "
                              "directory") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        _HELD.add(fd)

    def release(self) -> None:
        """Drop the lock (the file stays)."""
        if self._fd is not None:
            _HELD.discard(self._fd)
            os.close(self._fd)
            self._fd = None
