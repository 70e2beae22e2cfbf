"""The lock of a directory writer: one ``dobc run`` or ``dobc sweep`` per directory.

:class:`DirectoryLock` is an exclusive ``flock`` on a lock file that names its holder's pid,
taken by ``dobc run`` (beside its target, :func:`run_lock`: the run directory itself is
swapped as a whole) and ``dobc sweep`` (``sweep.lock`` in its directory,
:class:`dobc_cli.sweep.lock.SweepLock`). A second writer is refused at once with one line.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import ConfigError

#: Descriptors of the locks this process holds (a forked worker closes its copies, so that a
#: killed parent's lingering workers do not keep its directory locked).
_HELD_LOCKS: set[int] = set()
#: Lock files this process holds (absolute paths), for :func:`holds_lock`.
_HELD_PATHS: set[str] = set()


def holds_lock(path: str | os.PathLike) -> bool:
    """True when this process holds the :class:`DirectoryLock` on the lock file ``path``."""
    return os.path.abspath(path) in _HELD_PATHS


def forget_inherited_locks() -> None:
    """In a forked child: close the copies of the parent's lock descriptors (the locks stay
    with the parent's own descriptors)."""
    for fd in list(_HELD_LOCKS):
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD_LOCKS.clear()
    _HELD_PATHS.clear()


class DirectoryLock:
    """An exclusive lock (``flock``) on the lock file ``path``, which holds the holder's pid.

    A second process is refused at once with one line naming the holder's pid; it has written
    nothing (with ``create`` false it only opens an existing lock file). The kernel drops the
    lock with the process, so a killed holder leaves no stale lock. The lock file is removed
    on :meth:`release` (``remove=True``) while still locked; a process that locked a file
    since unlinked sees its inode gone from the path and tries again, so removing it never
    lets two holders in. Re-entrant within a process. Where ``flock`` is not available
    nothing is locked.

    ``what`` names the holder in the refusal (``"dobc sweep"``) and ``where`` the directory.
    """

    def __init__(self, path: str | os.PathLike, *, what: str = "dobc",
                 where: str | os.PathLike | None = None) -> None:
        self.path = Path(path)
        self.what = what
        self.where = Path(where) if where is not None else self.path.parent
        self._mine = False
        self._created = False
        self._fd = -1

    @property
    def held(self) -> bool:
        """True while this object holds the lock."""
        return self._mine

    def _refused(self, fd: int) -> ConfigError:
        holder = ""
        try:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        except OSError:
            pass
        os.close(fd)
        return ConfigError(f"{self.where}: another {self.what} (pid {holder or 'unknown'}) is "
                           "running in this directory; wait for it to finish, or give --out "
                           "another directory")

    def acquire(self, *, create: bool = True) -> None:
        """Take the lock; with ``create`` false only if the lock file exists already.

        Raises
        ------
        ConfigError
            Another process holds the lock (the message names its pid), or the lock file
            cannot be opened.
        """
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return
        if self._mine:
            return
        flags = os.O_RDWR | (os.O_CREAT if create else 0) | getattr(os, "O_NOFOLLOW", 0)
        self._parents = []
        if create:  # the directories made for the lock file go again with a removed lock
            q = self.path.parent
            while not os.path.lexists(q):
                self._parents.append(q)
                q = q.parent
            try:
                for d in reversed(self._parents):
                    d.mkdir()
            except OSError as e:
                self._drop_parents()
                raise ConfigError(f"{self.path}: cannot create the lock file of {self.what} "
                                  f"({e.strerror or e})") from None
        for _ in range(100):
            existed = os.path.lexists(self.path)
            try:
                fd = os.open(self.path, flags, 0o644)
            except FileNotFoundError:
                return
            except OSError as e:
                self._drop_parents()
                raise ConfigError(f"{self.path}: cannot open the lock file of {self.what} "
                                  f"({e.strerror or e})") from None
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                os.close(fd)
                raise ConfigError(f"{self.path}: the lock file of {self.what} is not a "
                                  "regular file")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                self._drop_parents()
                raise self._refused(fd) from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except OSError:
                same = False
            if same:
                break
            os.close(fd)  # the holder removed the file as we opened it: try the new one
        else:  # pragma: no cover - a hundred removals in a row
            raise ConfigError(f"{self.path}: the lock file of {self.what} keeps changing")
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError:
            pass  # the lock holds without the pid (a full disk)
        self._created = not existed
        self._fd = fd
        _HELD_LOCKS.add(fd)
        _HELD_PATHS.add(os.path.abspath(self.path))
        self._mine = True

    def release(self, *, remove: bool = False) -> None:
        """Drop the lock; ``remove``: delete the lock file first (still holding the lock)."""
        if not self._mine:
            return
        self._mine = False
        fd, self._fd = self._fd, -1
        _HELD_LOCKS.discard(fd)
        _HELD_PATHS.discard(os.path.abspath(self.path))
        if remove:
            try:
                self.path.unlink()
            except OSError:
                pass
        os.close(fd)
        if remove:
            self._drop_parents()

    def _drop_parents(self) -> None:
        for d in getattr(self, "_parents", ()):
            try:
                d.rmdir()  # only if still empty
            except OSError:
                break
        self._parents = []

    @property
    def created(self) -> bool:
        """True when this process created the lock file (it did not exist before)."""
        return self._created

    def __enter__(self) -> DirectoryLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release(remove=True)


def run_lock(target: str | os.PathLike) -> DirectoryLock:
    """The lock of ``dobc run`` on its target directory: ``.<name>.dobc-lock`` beside it (a
    run directory is replaced as a whole, so a lock inside it would be swapped away)."""
    t = Path(target)
    return DirectoryLock(t.parent / f".{t.name}.dobc-lock", what="dobc run", where=t)
