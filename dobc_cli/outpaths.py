"""Output paths: checked before any compute, and run directories replaced in one step.

Two things live here:

- :func:`path_problem` and :func:`check_output_dir`: everything about a target path that can be
  known before simulating (empty, NUL bytes, a component longer than the file system allows,
  a file in the way, not writable) is refused first, as one line, so no compute is lost;
- :class:`RunDirectory`: ``dobc run`` writes every file into a fresh hidden sibling
  ``.dobc-run-<pid>-*`` of the target and, once all are written, swaps it with the target in one
  ``renameat2(RENAME_EXCHANGE)`` (or renames it into place when there is no target). A run
  killed at any moment leaves the previous directory wholly as it was; a stale sibling of a
  killed run is removed by the next run into the same parent.

A directory is replaced as a whole, so only an absent or empty directory, or one that holds
nothing but what a dobc run writes (:func:`replace_problem`), may be a run's target.

And the primitives every writer shares:

- :func:`target_problem`: a special file (FIFO, device, socket) or a dangling symbolic link
  where a file or directory is to be written is refused, never replaced by a regular file;
- :class:`StagedFiles`: several files written beside their targets under temporary names and
  renamed into place only once all of them are written (a failure leaves every previous file
  byte for byte);
and :mod:`dobc_cli.dirlock` the lock every directory writer takes (``dobc run``, ``dobc sweep``).
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path

from .errors import ConfigError

#: Component and path limits assumed when the file system cannot be asked (Linux's).
NAME_MAX, PATH_MAX = 255, 4095
#: What a run directory may hold: the files of a run (result.h5, metrics.json, config.yaml,
#: figures, exports) and hidden temporary files.
RUN_SUFFIXES = (".h5", ".json", ".yaml", ".png", ".svg", ".pdf", ".csv", ".mat", ".nc")
_STAGE_PREFIX = ".dobc-run-"


def path_problem(path: str | os.PathLike) -> str:
    """What makes ``path`` unusable as an output path whatever the disk holds (else empty)."""
    s = os.fspath(path)
    if s == "":
        return "must not be empty (use '.' for the working directory)"
    if "\x00" in s:
        return "contains a NUL byte"
    b = os.fsencode(s)
    if len(b) > PATH_MAX:
        return f"is {len(b)} bytes long; at most {PATH_MAX}"
    for part in s.split(os.sep):
        if len(os.fsencode(part)) > NAME_MAX:
            return (f"component '{part[:20]}...' is {len(os.fsencode(part))} bytes long; a file "
                    f"name is at most {NAME_MAX} bytes")
    return ""


def _nearest_existing(p: Path) -> Path:
    probe = p
    while not os.path.lexists(probe):
        probe = probe.parent
    return probe


def check_output_dir(out_dir: str | os.PathLike, *, for_path: Path | None = None) -> None:
    """Fail early (before simulating) if files cannot be written into ``out_dir``.

    Probes by creating (and removing) a file where the results will go; permission bits alone
    say nothing for root, and some file systems (``/proc``) refuse writes whatever they say.
    Nothing is left behind: directories created for the probe are removed again.

    ``for_path`` (a file or directory to be created in ``out_dir``) is the path the messages
    name.

    Raises
    ------
    ConfigError
        One line naming the directory and the problem.
    """
    p = Path(out_dir)
    named = _shown(for_path if for_path is not None else p)
    problem = path_problem(out_dir)
    if problem:
        raise ConfigError(f"output directory {named}: {problem}")
    special = target_problem(p, directory=True)
    if special and special != "exists and is not a directory":
        raise ConfigError(f"output directory {named}: {special}")
    if p.exists() and not p.is_dir():
        if for_path is not None:
            raise ConfigError(f"output directory {named}: {p} is not a directory (not writable)")
        raise ConfigError(f"output directory {named}: exists and is not a directory")
    probe = _nearest_existing(p)
    if not probe.is_dir():
        raise ConfigError(f"output directory {named}: {probe} is not a directory (not writable)")
    try:
        name_max = os.pathconf(probe, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = NAME_MAX
    for part in p.relative_to(probe).parts if probe != p else ():
        if len(os.fsencode(part)) > name_max:
            raise ConfigError(f"output directory {named}: component '{part[:20]}...' is "
                              f"{len(os.fsencode(part))} bytes long; this file system allows "
                              f"{name_max}")
    created = []
    q = p
    while q != probe:
        created.append(q)
        q = q.parent
    try:
        for d in reversed(created):
            d.mkdir()
        with tempfile.NamedTemporaryFile(dir=p, prefix=".dobc-probe-"):
            pass
    except OSError as e:
        raise ConfigError(f"output directory {named}: not writable ({e.strerror or e})"
                          ) from None
    finally:
        for d in created:
            try:
                d.rmdir()
            except OSError:
                pass


_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def target_problem(path: str | os.PathLike, *, directory: bool = False) -> str:
    """Why ``path`` may not be written as a file (``directory``: as a directory), else empty.

    A special file is never replaced by a regular one (``--out /dev/null`` as root would
    replace the device node) and a dangling symbolic link is not followed nor replaced.
    """
    try:
        st = os.lstat(path)
    except (OSError, ValueError):
        return ""
    if stat.S_ISLNK(st.st_mode):
        try:
            st = os.stat(path)
        except OSError:
            return (f"is a symbolic link to {os.readlink(path)!s}, which does not exist "
                    "(dobc neither follows nor replaces it)")
    for test, kind in _KINDS:
        if test(st.st_mode):
            return f"is {kind}, not a regular file; dobc writes only regular files"
    if directory and not stat.S_ISDIR(st.st_mode):
        return "exists and is not a directory"
    if not directory and stat.S_ISDIR(st.st_mode):
        return "exists and is not a regular file (it is a directory; give a file name)"
    return ""


def check_output_file(path: str | os.PathLike) -> None:
    """Fail early if the file ``path`` cannot be written atomically (before any compute).

    Raises
    ------
    ConfigError
        A bad path, a directory (or other non-file) where the file goes, or a parent that
        cannot be written.
    """
    p = Path(path)
    problem = path_problem(path)
    if problem:
        raise ConfigError(f"output file {_shown(p)}: {problem}")
    problem = target_problem(p)
    if problem:
        raise ConfigError(f"output file {_shown(p)}: {problem}")
    check_output_dir(p.parent, for_path=p)


def _shown(p: Path) -> str:
    s = str(p)
    return s if len(s) <= 80 else s[:77] + "..."


def replace_problem(target: Path) -> str:
    """Why an existing ``target`` may not be replaced by a run directory (else empty)."""
    if not target.exists():
        return ""
    if not target.is_dir():
        return "exists and is not a directory"
    if os.path.ismount(target):
        return "is a mount point; a run directory is replaced as a whole (choose a directory in it)"
    cwd = Path.cwd().resolve()
    real = target.resolve()
    if real == cwd or real in cwd.parents:
        return ("is the working directory or holds it; a run directory is replaced as a whole "
                "(choose e.g. --out results/NAME)")
    entries = sorted(target.iterdir())
    if not entries:
        return ""
    foreign = ""
    for e in entries:
        if e.name.startswith(".") and e.is_file() and not e.is_symlink():
            continue  # temporary files of an interrupted write
        if e.is_symlink() or not e.is_file():
            foreign = f"'{e.name}', which is not a regular file"
            break
        if e.suffix not in RUN_SUFFIXES:
            foreign = f"'{e.name}'"
            break
    if not foreign and not (target / "result.h5").is_file():
        foreign = "no result.h5"
    if foreign:
        return (f"holds {foreign}; dobc replaces a run directory as a whole, so it writes only "
                "into a new or empty directory or a previous run's (choose another --out)")
    return ""


def check_run_dir(target: str | os.PathLike) -> Path:
    """Everything about a run's target directory that can be checked before simulating.

    Returns
    -------
    Path
        The directory to replace (a symlink's target, so the link stays).

    Raises
    ------
    ConfigError
        A bad path, a parent that cannot be written, or a target that may not be replaced.
    """
    t = Path(target)
    problem = path_problem(target)
    if problem:
        raise ConfigError(f"output directory {_shown(t)}: {problem}")
    problem = target_problem(t, directory=True)
    if problem and problem != "exists and is not a directory":
        raise ConfigError(f"output directory {_shown(t)}: {problem}")
    if t.is_symlink() and t.is_dir():
        t = t.resolve()
    problem = replace_problem(t)
    if problem:
        raise ConfigError(f"output directory {t}: {problem}")
    check_output_dir(t.parent, for_path=t)
    # The new directory's name must fit too (the parent exists or is creatable by now).
    probe = _nearest_existing(t)
    try:
        name_max = os.pathconf(probe if probe.is_dir() else probe.parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = NAME_MAX
    if len(os.fsencode(t.name)) > name_max:
        raise ConfigError(f"output directory {_shown(t)}: name is {len(os.fsencode(t.name))} "
                          f"bytes long; this file system allows {name_max}")
    return t


#: The hidden list of the files a run wrote, in its directory (the next run replaces only
#: those and keeps the rest).
MANIFEST = ".dobc-run-files"
#: What a run directory without a manifest (an older dobc's) is taken to hold of the run's own.
_RUN_PRODUCTS = ("result.h5", "metrics.json", "config.yaml")


def run_products(directory: Path) -> set[str] | None:
    """The names of the files the run in ``directory`` wrote (None: unknown, an older run)."""
    try:
        text = (directory / MANIFEST).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    return {n for n in text.splitlines() if n}


def _keep_foreign(old: Path, new: Path, *, link: bool) -> None:
    """Carry the files of ``old`` its run did not write into ``new`` (hard links, or a move)."""
    if not old.is_dir():
        return
    products = run_products(old)
    for e in old.iterdir():
        if e.name.startswith(".") or e.is_symlink() or not e.is_file():
            continue
        ours = (e.name in products) if products is not None else (
            e.name in _RUN_PRODUCTS or e.suffix == ".png")
        if ours or os.path.lexists(new / e.name):
            continue
        if link:
            try:
                os.link(e, new / e.name)
            except OSError:
                shutil.copy2(e, new / e.name)
        else:
            os.rename(e, new / e.name)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale(parent: Path) -> None:
    """Remove staging directories left by killed runs (their pid is no longer alive)."""
    pat = re.compile(re.escape(_STAGE_PREFIX) + r"(\d+)-")
    try:
        entries = list(parent.iterdir())
    except OSError:
        return
    for e in entries:
        m = pat.match(e.name)
        if m and e.is_dir() and not e.is_symlink() and not _pid_alive(int(m.group(1))):
            shutil.rmtree(e, ignore_errors=True)


_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


def exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where the system cannot."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (38, 22, 95):  # ENOSYS, EINVAL, EOPNOTSUPP: not supported here
        return False
    raise OSError(err, os.strerror(err), str(b))


def fsync_dir(d: Path) -> None:
    """fsync a directory (its entries: a rename is durable after it); best effort."""
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class RunDirectory:
    """A run's files, staged beside ``target`` and swapped in by :meth:`commit`.

    Use as a context manager: leaving it without :meth:`commit` (an exception, Ctrl-C) removes
    the staging directory and leaves ``target`` untouched.
    """

    def __init__(self, target: Path) -> None:
        self.target = Path(target)
        self.path: Path | None = None

    def __enter__(self) -> Path:
        parent = self.target.parent
        parent.mkdir(parents=True, exist_ok=True)
        _remove_stale(parent)
        self.path = Path(tempfile.mkdtemp(prefix=f"{_STAGE_PREFIX}{os.getpid()}-", dir=parent))
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(self.path, 0o777 & ~mask)  # mkdtemp makes 0700; a result dir is ordinary
        return self.path

    def commit(self, products: Iterable[str] = ()) -> None:
        """Replace the target by the staged directory in one step, then drop the old one.

        ``products``: the names of the files this run wrote (recorded in ``MANIFEST`` in the
        new directory). Every file of the previous directory that its run did not write (an
        export, a user's note of an allowed kind) is hard-linked into the new directory before
        the swap, so it is kept; a file added during the swap is moved across after it.
        """
        assert self.path is not None
        # Checked again: what the target holds may have changed while the run computed.
        problem = replace_problem(self.target)
        if problem:
            raise ConfigError(f"output directory {self.target}: {problem} (it changed during "
                              "the run; nothing was replaced)")
        names = sorted(set(products))
        if names:
            (self.path / MANIFEST).write_text("".join(f"{n}\n" for n in [*names, MANIFEST]),
                                              encoding="utf-8")
        _keep_foreign(self.target, self.path, link=True)
        fsync_dir(self.path)
        staged, self.path = self.path, None
        try:
            if not os.path.lexists(self.target):
                os.rename(staged, self.target)
            elif exchange(staged, self.target):
                _keep_foreign(staged, self.target, link=False)  # staged now holds the old run
                shutil.rmtree(staged, ignore_errors=True)
            else:  # no atomic exchange here: two renames, the old one kept until the second
                old = Path(tempfile.mkdtemp(prefix=f"{_STAGE_PREFIX}{os.getpid()}-old-",
                                            dir=staged.parent))
                os.rename(self.target, old / "d")
                os.rename(staged, self.target)
                _keep_foreign(old / "d", self.target, link=False)
                shutil.rmtree(old, ignore_errors=True)
        except BaseException:
            if staged.exists() and staged != self.target:
                shutil.rmtree(staged, ignore_errors=True)
            raise
        fsync_dir(self.target.parent)

    def __exit__(self, *exc: object) -> None:
        if self.path is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            self.path = None


class StagedFiles:
    """Several output files written under temporary names beside their targets and renamed
    into place only when all are written.

    ``with StagedFiles(out_dir) as stage:`` then ``tmp = stage.path("compare.csv")`` for each
    file, write ``tmp``, and ``stage.commit()``; leaving the block without ``commit`` (an
    error, Ctrl-C) removes every temporary file and leaves the previous files byte for byte.
    The directory (and its parents) are created on entry only if absent and removed again
    on failure when they were created here, so a refused write leaves no empty directory.
    """

    def __init__(self, directory: str | os.PathLike) -> None:
        self.directory = Path(directory)
        self._tmp: dict[Path, Path] = {}
        self._created: list[Path] = []
        self._done = False

    def __enter__(self) -> StagedFiles:
        q = self.directory
        while not os.path.lexists(q):
            self._created.append(q)
            q = q.parent
        for d in reversed(self._created):
            d.mkdir()
        return self

    def path(self, name: str) -> Path:
        """A temporary path for the file ``name`` of the directory (its final name)."""
        target = self.directory / name
        problem = target_problem(target)
        if problem:
            raise ConfigError(f"output file {_shown(target)}: {problem}")
        # The suffix stays last (a figure writer infers the format from it).
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=f".tmp{Path(name).suffix}",
                                   dir=self.directory)
        os.close(fd)
        self._tmp[target] = Path(tmp)
        return Path(tmp)

    def commit(self) -> list[Path]:
        """Rename every staged file into place (each rename atomic); returns the targets."""
        mask = os.umask(0)
        os.umask(mask)
        for target, tmp in self._tmp.items():
            problem = target_problem(target)
            if problem:
                raise ConfigError(f"output file {_shown(target)}: {problem}")
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.chmod(tmp, 0o666 & ~mask)
        for target, tmp in self._tmp.items():
            os.replace(tmp, target)
        fsync_dir(self.directory)
        self._done = True
        return list(self._tmp)

    def __exit__(self, *exc: object) -> None:
        if self._done:
            return
        for tmp in self._tmp.values():
            try:
                tmp.unlink()
            except OSError:
                pass
        for d in self._created:
            try:
                d.rmdir()
            except OSError:
                break
